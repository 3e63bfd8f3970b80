"""``python -m boxpush.design report|confirm <storage>``: a design study's tables and figures, or its best design
confirmed on fresh replicas (docs/design_search.md). <storage>: outputs/design/<study>.db, a .journal file or
a database URL."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..cli import USAGE_ERROR, error
from ..errors import ConfigError


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m boxpush.design", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    rep = sub.add_parser("report", help="trials.csv, summary.json and PNG figures of a study")
    con = sub.add_parser("confirm", help="train the best design and the base design on fresh replicas, compare them")
    for p in (rep, con):
        p.add_argument("storage", help="outputs/design/<study>.db, <study>.journal, or a database URL")
        p.add_argument("--study", default=None, help="the study's name (needed where the storage holds several)")
    rep.add_argument("--out", type=Path, default=None, help="output folder (default outputs/design/<study>/report)")
    con.add_argument("--replicas", type=int, default=10, help="replicas of each design (default 10)")
    con.add_argument("--seed", type=int, default=1_000_000, help="held-out seed of both runs (default 1000000)")
    con.add_argument("--trial", type=int, default=None, help="confirm this trial instead of the best")
    con.add_argument("--jobs", type=int, default=2, help="runs at once (default 2: one per core here)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        if args.command == "report":
            from .report import report

            report(args.storage, args.study, args.out)
        else:
            from .confirm import confirm

            if args.replicas < 2:
                raise ConfigError(f"--replicas must be >= 2 (an interval needs two), got {args.replicas}")
            confirm(args.storage, args.study, args.replicas, args.seed, args.trial, args.jobs)
    except ConfigError as exc:
        print(error(str(exc)), file=sys.stderr)
        return USAGE_ERROR
    return 0


if __name__ == "__main__":
    sys.exit(main())
