# MLflow (pip install mlflow): <run>/mlflow.db (SQLite) unless logger.tracking_uri names a server.
defaults:
  - tensorboard
  - _self_

backend: mlflow
