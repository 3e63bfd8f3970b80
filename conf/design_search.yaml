# boxpush design.py: one worker of a design search. The search (study, space, objective, storage) is the
# `design` group (conf/design/*.yaml, every key documented there); `python design.py --cfg job` prints it.
defaults:
  - design_search_schema   # typed schema (boxpush/design/schema.py): an unknown key or a wrong type fails at start-up
  - design: reward         # the search: reward (reward weights at n = 8 on the T) | joint (QMIX's learner settings)
  - override hydra/help: design         # design.py --help (conf/hydra/help/design.yaml)
  - override hydra/job_logging: stdout  # the worker prints; its trials log into their own folders
  - override hydra/launcher: local      # `-m worker=0,1` runs its workers side by side (joblib); Hydra's basic launcher ran them one after the other
  - _self_

worker: 0   # this worker's number: `-m worker=0,1` starts two workers on one study (each draws its own samples)

hydra:
  job:
    chdir: false
  output_subdir: null  # no .hydra/ for the worker itself: the study (its storage) and the trial folders are the record
  run:
    dir: .             # a single worker writes nothing of Hydra's: only the study and its trial folders
  sweep:
    # workers of one multirun (their launcher's logs, e.g. Slurm's .submitit/, go here)
    dir: outputs/design/${design.study}/workers/${now:%Y-%m-%d_%H-%M-%S}_${boxpush_token:}
    subdir: w${worker}
  callbacks:
    validate:  # a multirun validates the search once, before any worker starts or any folder is written
      _target_: boxpush.design.entry.ValidateSearch
