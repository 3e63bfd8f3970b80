"""Figures and videos from trained runs and sweeps.

    python plot.py all RUN                     # Fig. 4 curves, Fig. 3 trajectory, a GIF and an MP4 into RUN/figures/
    python plot.py curves RUN_OR_SWEEP ... [--window 100] [--ci se|bootstrap]
    python plot.py trajectory RUN [--replica R] [--every 3]
    python plot.py video RUN [--replica R] [--fps 4]
    python plot.py task TASK [--out PATH]      # a task's layout (conf/task/TASK.yaml, or a YAML file)

Add --pdf for PDF instead of PNG (figures), --out PATH to choose the file (not with all). Transfer heatmaps
and Fig. 5 are written by evaluate.py. ``python plot.py --help`` lists the commands.
"""

import sys

from boxpush.analysis.cli import main

if __name__ == "__main__":
    sys.exit(main())
