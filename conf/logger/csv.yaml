# TorchRL's CSVLogger: one file per tag, <run>/scalars/<tag>.csv (rows: step,value).
defaults:
  - tensorboard
  - _self_

backend: csv
