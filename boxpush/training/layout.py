"""The names of a run folder's own files, defined once: the trainer writes them; resume, sweeps and the analysis
commands read them. No imports, so that the analysis layer reads run folders without torch. (The checkpoint
and network files' names live with their format in ``checkpoint.py``.)"""

RUN_FILE = "run.json"  # the run's own configuration (Hydra's .hydra/ is rewritten by every start, also a refused one)
RESULT_FILE = "result.json"  # the final greedy score, per replica, and where the networks are
FAILED_FILE = "error.txt"  # a multirun job's one-line reason for failing, read by the sweep summary
EPISODES_FILE = "episodes.csv"  # one row per training episode and replica (``logging.COLUMNS``)
# a finished run's episode records kept small enough to commit (``analysis.archive``): the columns the reports
# read, LZMA-compressed; the analysis reads it where a folder has no EPISODES_FILE
ARCHIVED_EPISODES_FILE = "episodes.csv.xz"
