"""A finished run's data, small enough to commit: its configuration, its result and the columns of its episode
records that the Fig. 4 report, the baselines' table and the training table read, LZMA-compressed.

    python -m boxpush.analysis.archive RUN_OR_SWEEP... --out DIR

writes, for every run given (or every run of a sweep folder; each must have finished), ``DIR/<run>/`` with
``run.json``, ``result.json`` and ``episodes.csv.xz``: the rows of ``episodes.csv``, values as the run wrote
them, in ``logging.ARCHIVED_COLUMNS``: a small fraction of the full file's 95 bytes per episode and replica.
``boxpush.studies.ablation``, ``boxpush.studies.baselines``, ``boxpush.analysis.training_table`` and
``plot.py curves`` read an archived run as they read the run itself. The columns left out read as NaN; so does
the box's angular speed in an archive written before it was archived (both parts of Fig. 4), whose mean
then reads as none.

Why: outputs/ lives on one machine, and a study longer than a session's time (Fig. 4 with 16 replicas per arm:
two parts of 67–96 min of both cores each) is trained in parts on different machines. Each part is
archived and committed when it finishes, and the report pools the archives. Networks and checkpoints are not
archived; a study that needs its networks publishes the kept ones (``boxpush.evaluation.kept``).
"""

from __future__ import annotations

import argparse
import csv
import lzma
import shutil
import sys
from pathlib import Path

from ..training.layout import ARCHIVED_EPISODES_FILE, EPISODES_FILE, RESULT_FILE, RUN_FILE
from .cli import expand_runs

ARCHIVE_FILES = frozenset({RUN_FILE, RESULT_FILE, ARCHIVED_EPISODES_FILE})


def check(run: Path, out: Path) -> None:
    """Refuse a run that cannot be archived into ``out`` (before anything is written)."""
    from ..training.logging import known_layout

    if not (run / EPISODES_FILE).exists() and (run / ARCHIVED_EPISODES_FILE).exists():
        raise ValueError(f"{run} is already an archive (no {EPISODES_FILE})")
    for name, what in (
        (RESULT_FILE, "has not finished"),
        (RUN_FILE, "is not a run folder of this version"),
        (EPISODES_FILE, "is not a run folder"),
    ):
        if not (run / name).exists():
            raise FileNotFoundError(f"{run} {what} (no {name})")
    with open(run / EPISODES_FILE, newline="") as f:
        if not known_layout(tuple(csv.DictReader(f).fieldnames or ())):
            raise ValueError(f"{run / EPISODES_FILE}: its header is not that of boxpush episode records")
    dest = out / run.name
    if dest.resolve() == run.resolve():
        raise ValueError(f"{run} would be archived onto itself: give another --out")
    if dest.exists() and not set(p.name for p in dest.iterdir()) <= ARCHIVE_FILES:
        raise ValueError(f"{dest} exists and is not an archive: it is left alone (give another --out)")


def archive_run(run: Path, out: Path) -> Path:
    """Archive one finished run folder into ``out / run.name`` (an earlier archive there is replaced only once
    the new one is complete); returns that folder."""
    from ..training.logging import ARCHIVED_COLUMNS

    run, out = Path(run), Path(out)
    check(run, out)
    with open(run / EPISODES_FILE, newline="") as f:
        # by replica, then episode: each column's neighbours are alike, which the compression finds
        rows = sorted(csv.DictReader(f), key=lambda r: (int(r["replica"]), int(r["episode"])))
    dest, partial = out / run.name, out / f".{run.name}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    for name in (RUN_FILE, RESULT_FILE):
        shutil.copyfile(run / name, partial / name)
    with lzma.open(partial / ARCHIVED_EPISODES_FILE, "wt", newline="", preset=9 | lzma.PRESET_EXTREME) as f:
        w = csv.writer(f)
        w.writerow(ARCHIVED_COLUMNS)
        w.writerows([r[c] for c in ARCHIVED_COLUMNS] for r in rows)
    shutil.rmtree(dest, ignore_errors=True)  # an earlier archive of this run (check() refused anything else)
    partial.rename(dest)
    return dest


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("runs", nargs="+", help="finished run folders, or sweep folders holding them")
    ap.add_argument("--out", type=Path, required=True, help="the folder the archived runs are written into")
    args = ap.parse_args(argv)
    try:
        runs = expand_runs(args.runs)
        for run in runs:  # every run checked before any is written: a refusal leaves nothing written
            check(run, args.out)
        for run in runs:
            dest = archive_run(run, args.out)
            size = (dest / ARCHIVED_EPISODES_FILE).stat().st_size
            print(f"{run} -> {dest} ({size / 1e6:.2f} MB of episode records)")
    except (FileNotFoundError, ValueError) as exc:
        print(f"archive: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
