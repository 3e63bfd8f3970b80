# Where the training scalars go (train/*, eval/*, time/*, final/*), through TorchRL's loggers
# (torchrl.record.loggers). episodes.csv, run.json and result.json are written whatever the logger.
# A resumed run drops what the logger wrote after its checkpoint (TensorBoard's purge_step; the CSV files
# are cut), so its scalars are those of an uninterrupted run; W&B and MLflow keep what they were sent.
backend: tensorboard   # tensorboard (<run>/tb) | csv (<run>/csv/scalars/<tag>.csv) | wandb | mlflow: the presets of conf/logger/
project: boxpush       # wandb: the project; mlflow: the experiment (tensorboard and csv do not use it)
offline: true          # wandb: write the run into <run>/wandb and upload it later with `wandb sync`; false: online (needs `wandb login`)
tracking_uri: null     # mlflow: a tracking server or store URI (null: sqlite:///<run>/mlflow.db, for `mlflow ui --backend-store-uri`)
