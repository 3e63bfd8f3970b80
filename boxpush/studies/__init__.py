"""This repository's own studies: each module turns finished runs (and transfer matrices) into the numbers and
verdicts of one document (docs/reproduction.md: ``report``, ``ablation``, ``fig5_claims``, ``sensitivity``;
docs/baselines.md: ``baselines``; docs/tasks.md: ``tasks``; docs/rewards.md: ``rewards``), with that study's
claims, groups and margins written into it. What a study of one's own reuses lives in ``boxpush.analysis``."""
