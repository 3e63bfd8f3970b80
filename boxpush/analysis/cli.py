"""The ``plot.py`` command line: figures of runs and sweeps (see plot.py's docstring)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def expand_runs(paths: list[str]) -> list[Path]:
    """Run folders, and the job folders of any sweep folder given (those holding episodes.csv)."""
    runs = []
    for p in map(Path, paths):
        if (p / "episodes.csv").exists():
            runs.append(p)
        elif p.is_dir() and (found := sorted(q.parent for q in p.glob("*/episodes.csv"))):
            runs += found
        else:
            raise FileNotFoundError(f"{p} is neither a run folder (with episodes.csv) nor a sweep folder of runs")
    return runs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="plot.py", description=__doc__)
    sub = ap.add_subparsers(dest="what", required=True)
    for name in ("all", "curves", "trajectory", "video"):
        p = sub.add_parser(name)
        p.add_argument("runs", nargs="+" if name == "curves" else 1)
        p.add_argument("--out", type=Path, default=None, help="output file (default: <run>/figures/<name>.png)")
        p.add_argument("--pdf", action="store_true", help="write PDF instead of PNG")
        if name in ("all", "curves"):
            p.add_argument("--window", type=int, default=100, help="moving-average window in episodes")
            p.add_argument("--ci", choices=("se", "bootstrap"), default="se")
        if name in ("all", "trajectory", "video"):
            p.add_argument("--replica", type=int, default=None, help="replica to show (default: best final score)")
        if name in ("all", "trajectory"):
            p.add_argument("--every", type=int, default=3, help="draw the box every this many steps")
        if name in ("all", "video"):
            p.add_argument("--fps", type=int, default=4)
    args = ap.parse_args(argv)
    from .curves import learning_curves
    from .episode import VideoError, trajectory_figure, video

    from ..training.checkpoint import CheckpointError

    ext = ".pdf" if args.pdf else ".png"
    folder, made = None, False
    try:
        for flag in ("fps", "every", "window"):
            if getattr(args, flag, 1) < 1:
                raise ValueError(f"--{flag} must be >= 1, got {getattr(args, flag)}")
        runs = expand_runs(args.runs)
        home = Path(args.runs[0])
        folder = home / "figures"
        made = not folder.exists()
        folder.mkdir(parents=True, exist_ok=True)
        written = []
        if args.what in ("all", "curves"):
            out = args.out if args.what == "curves" and args.out else folder / f"learning_curves{ext}"
            written.append(learning_curves(runs, out, args.window, args.ci))
        if args.what in ("all", "trajectory"):
            out = args.out if args.what == "trajectory" and args.out else folder / f"trajectory{ext}"
            written.append(trajectory_figure(runs[0], out, args.replica, args.every))
        if args.what in ("all", "video"):
            out = args.out if args.what == "video" and args.out else folder / "episode.gif"
            written += video(runs[0], out, args.replica, args.fps)
    except (FileNotFoundError, ValueError, CheckpointError, OSError, VideoError) as exc:
        if made and folder is not None and folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()  # a failed command leaves no empty figures/ behind
        print(f"boxpush: error: {exc}", file=sys.stderr)
        return 2
    for w in written:
        print(w)
    return 0
