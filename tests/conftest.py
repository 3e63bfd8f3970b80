"""Suite-wide pytest hooks.

The suite runs on two xdist workers, one test file per worker at a time (``addopts`` in pyproject.toml:
``-n 2 --dist loadfile``; module-scoped fixtures, such as a trained run or the Slurm cluster, are then built
once). Files go out in the order below, the longest first, so that the Slurm tests' waits overlap with the
others instead of ending the run alone. ``pytest -n 0`` runs everything in one process, in file order (``-p no:xdist`` fails: the addopts name ``-n``).
"""

from __future__ import annotations

import pytest
import torch

# The longest files, longest first (docs/benchmarks.md, "The test suite"); every other file follows in name order.
LONGEST_FIRST = (
    "test_slurm.py",
    "test_train.py",
    "test_design.py",
    "test_joint.py",
    "test_transfer.py",
    "test_reliability.py",
    "test_sweeps.py",
    "test_figures.py",
    "test_benchmarks.py",
)


def pytest_collection_modifyitems(config, items):
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the order within a file stays


@pytest.fixture(autouse=True)
def ieee_floats_after_each_test():
    """A test that builds a Trainer without running it leaves subnormals flushed (the trainer restores the
    float mode when run() returns); the next test in that worker, e.g. Hypothesis's float strategies, must
    not inherit it."""
    yield
    torch.set_flush_denormal(False)
