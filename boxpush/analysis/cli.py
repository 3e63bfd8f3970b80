"""The ``plot.py`` command line: figures of runs and sweeps (see plot.py's docstring)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..training.layout import ARCHIVED_EPISODES_FILE, EPISODES_FILE


def expand_runs(paths: list[str]) -> list[Path]:
    """Run folders, and the job folders of any sweep folder given (those holding episodes.csv, or an archived
    run's episodes.csv.xz)."""
    records = lambda run: any((run / name).exists() for name in (EPISODES_FILE, ARCHIVED_EPISODES_FILE))  # noqa: E731
    runs = []
    for p in map(Path, paths):
        if records(p):
            runs.append(p)
        elif p.is_dir() and (found := sorted(q for q in p.iterdir() if q.is_dir() and records(q))):
            runs += found
        else:
            raise FileNotFoundError(
                f"{p} is neither a run folder (with episodes.csv, or an archived one) nor a sweep folder of runs"
            )
    return runs


# name: (what it draws, an example); the help of each subcommand and the list in ``plot.py --help``
COMMANDS = {
    "all": (
        "Fig. 4 curves, the Fig. 3 trajectory and the episode video of one run, into RUN/figures/",
        "plot.py all outputs/runs/<run>",
    ),
    "curves": (
        "Fig. 4: learning curves, the mean over replicas with a band, one row of panels per team size "
        "(runs trained without R_rot fill panel d)",
        "plot.py curves <run with R_rot> <run without R_rot> --window 100",
    ),
    "trajectory": (
        "Fig. 3: one greedy episode of one replica, the box drawn every few steps",
        "plot.py trajectory <run> --replica 3",
    ),
    "video": ("one greedy episode of one replica as episode.gif and episode.mp4", "plot.py video <run> --fps 4"),
    "task": (
        "a task's layout: bodies, start pose and jitter, goal pose, goal quality (no run needed)",
        "plot.py task t_obstacles --out t_obstacles.png",
    ),
}


def parser() -> argparse.ArgumentParser:
    examples = "\n".join(f"  {example}" for _, example in COMMANDS.values())
    ap = argparse.ArgumentParser(
        prog="plot.py",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Figures and videos of trained runs and sweeps (a run folder holds episodes.csv and\n"
        "final_networks.pt). The transfer heatmaps and Fig. 5 are written by evaluate.py.",
        epilog=f"examples:\n{examples}\n\n'plot.py COMMAND --help' lists a command's options; "
        "README.md, 'Figures and videos', describes the figures.",
    )
    sub = ap.add_subparsers(dest="what", required=True, title="commands", metavar="COMMAND")
    for name, (what, example) in COMMANDS.items():
        p = sub.add_parser(name, help=what, description=f"{what}.", epilog=f"example: {example}")
        if name == "task":
            p.add_argument("task", metavar="TASK", help="a task name (conf/task/<name>.yaml) or a task YAML file")
            p.add_argument("--out", type=Path, default=None, help="output file (default: task_<name>.png here)")
            p.add_argument("--pdf", action="store_true", help="write PDF instead of PNG")
            continue
        if name == "curves":
            p.add_argument(
                "runs", nargs="+", metavar="RUN", help="run folders, or sweep folders (each of their jobs is one run)"
            )
        else:
            first = "curves of all its jobs, the rest of its first" if name == "all" else "its first job"
            p.add_argument("runs", nargs=1, metavar="RUN", help=f"a run folder (a sweep folder: {first})")
        if name != "all":  # all writes several files under their default names
            default = {"curves": "learning_curves.png", "trajectory": "trajectory.png", "video": "episode.gif"}[name]
            also = "; the MP4 goes beside it" if name == "video" else ", .pdf with --pdf"
            p.add_argument(
                "--out", type=Path, default=None, help=f"output file (default: the first RUN's figures/{default}{also})"
            )
        if name != "video":
            p.add_argument("--pdf", action="store_true", help="write PDF instead of PNG")
        if name in ("all", "curves"):
            p.add_argument("--window", type=int, default=100, help="moving-average window in episodes (default: 100)")
            p.add_argument(
                "--ci",
                choices=("se", "bootstrap"),
                default="se",
                help="band: standard error over replicas, or a 95%% bootstrap interval (default: se)",
            )
        if name in ("all", "trajectory", "video"):
            p.add_argument("--replica", type=int, default=None, help="replica to show (default: best final score)")
        if name in ("all", "trajectory"):
            p.add_argument("--every", type=int, default=3, help="draw the box every this many steps (default: 3)")
        if name in ("all", "video"):
            p.add_argument("--fps", type=int, default=4, help="video frames (env steps) per second (default: 4)")
    return ap


def task_command(args, ext: str) -> int:
    from ..errors import ConfigError
    from .task_layout import task_figure

    try:
        from ..env.schema import EnvConfig
        from ..env.task import check_in_arena, task_preset

        task = task_preset(args.task)
        check_in_arena(
            task, EnvConfig().arena_size
        )  # the checks a run makes: a figure of a task that cannot run misleads
        out = args.out if args.out else Path(f"task_{task.name}{ext}")
        print(task_figure(task, out))
    except (ConfigError, OSError) as exc:
        print(f"boxpush: error: {exc}", file=sys.stderr)
        return 2
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    from ..training.checkpoint import CheckpointError
    from .curves import learning_curves
    from .episode import VideoError, trajectory_figure, video

    ext = ".pdf" if getattr(args, "pdf", False) else ".png"
    if args.what == "task":
        return task_command(args, ext)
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
