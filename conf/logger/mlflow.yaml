# MLflow (pip install mlflow): <run>/mlruns unless logger.tracking_uri names a server.
defaults:
  - tensorboard
  - _self_

backend: mlflow
