# TorchRL's CSVLogger: one file per tag, <run>/csv/scalars/<tag>.csv (rows: step,value).
defaults:
  - tensorboard
  - _self_

backend: csv
