# evaluate.py: the transfer matrix. Keys are documented in conf/evaluate/default.yaml.
defaults:
  - transfer_schema   # typed schema (boxpush/evaluation/schema.py): unknown keys and bad values fail at start-up
  - evaluate: default
  - override hydra/help: evaluate   # evaluate.py --help (conf/hydra/help/evaluate.yaml)
  - _self_

hydra:
  job:
    chdir: false
  run:
    dir: outputs/transfer/${now:%Y-%m-%d}/${now:%H-%M-%S}_${boxpush_token:}
