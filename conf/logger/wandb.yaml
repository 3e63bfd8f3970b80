# Weights & Biases (pip install wandb), offline by default: <run>/wandb, `wandb sync` to upload.
defaults:
  - tensorboard
  - _self_

backend: wandb
