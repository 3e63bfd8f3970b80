"""The run's scalar logger: one of TorchRL's loggers (``torchrl.record.loggers``), chosen by ``logger=``
(``conf/logger/``), writing into the run folder.

The trainer calls the TorchRL ``Logger`` interface only (``log_scalar``, ``flush``, ``close``) and
:func:`log_final` at the end. Two things TorchRL's loggers do not do, added here:

* **Exact resume.** A run killed after its last checkpoint had logged scalars past it, which the resumed
  run logs again. TensorBoard's ``SummaryWriter`` drops them with ``purge_step``, which TorchRL's
  ``TensorboardLogger`` does not pass (hence :class:`_ResumableTensorboardLogger`); TorchRL's CSV files are
  cut to the rows before the resume step. W&B and MLflow keep what they were sent (a resumed W&B run is a
  new W&B run; MLflow gets the steps again).
* **The hparams view.** TensorBoard's hparams table shows the run's configuration beside its final score
  (``add_hparams`` with metrics, as before); TorchRL's ``log_hparams`` logs the configuration without
  metrics, which the other backends take as it is.
"""

from __future__ import annotations

from pathlib import Path

from torchrl.record.loggers import CSVLogger, Logger, TensorboardLogger

from ..errors import BoxpushError
from .logging import command
from .schema import LoggerConfig


class LoggerError(BoxpushError, RuntimeError):
    """The logger could not start (a tracker's own error: a bad URI, no login); the message says which."""


TENSORBOARD_DIR = "tb"  # <run>/tb, as before the logger group existed: `tensorboard --logdir <run>/tb`
CSV_DIR = "csv"  # <run>/csv/scalars/<tag>.csv


class _ResumableTensorboardLogger(TensorboardLogger):
    """TorchRL's TensorBoard logger, with the ``purge_step`` its ``SummaryWriter`` takes."""

    def __init__(self, exp_name: str, log_dir: str, purge_step: int | None) -> None:
        self._purge_step = purge_step  # read by _create_experiment, which the base __init__ calls
        super().__init__(exp_name=exp_name, log_dir=log_dir)

    def _create_experiment(self):
        from torch.utils.tensorboard import SummaryWriter

        return SummaryWriter(log_dir=str(Path(self.log_dir) / self.exp_name), purge_step=self._purge_step)


def _logged_at(row: str) -> int | None:
    step = row.split(",", 1)[0]
    return int(step) if step.isdigit() and row.endswith("\n") else None  # None: a row cut short by a kill


def _cut_csv(folder: Path, step: int) -> None:
    """Drop every row logged after ``step`` from TorchRL's CSV files under ``folder`` (rows: step,value), and
    a last row that a kill cut short."""
    for path in folder.rglob("*.csv"):
        rows = path.read_text().splitlines(keepends=True)
        path.write_text("".join(r for r in rows if (s := _logged_at(r)) is not None and s <= step))


def open_logger(cfg: LoggerConfig, run_dir: Path, name: str, resume_step: int | None) -> Logger:
    """The logger of a run in ``run_dir`` (``name``: the run's name, W&B's run name); ``resume_step``: the
    env step of the checkpoint a resumed run goes on from. What was logged after it is dropped where the
    backend allows; what was logged at it stays (the checkpoint was written after that step's scalars)."""
    run_dir = Path(run_dir)
    if cfg.backend == "tensorboard":  # (purge_step: the first step whose events are dropped)
        purge = None if resume_step is None else resume_step + 1
        return _ResumableTensorboardLogger(TENSORBOARD_DIR, str(run_dir), purge)
    if cfg.backend == "csv":
        if resume_step is not None:
            _cut_csv(run_dir / CSV_DIR, resume_step)
        return CSVLogger(CSV_DIR, log_dir=str(run_dir))
    try:  # a tracker's own failure (a bad URI, no login, a server away) ends the start in one line
        if cfg.backend == "wandb":
            from torchrl.record.loggers import WandbLogger

            return WandbLogger(name, offline=cfg.offline, save_dir=str(run_dir), project=cfg.project)
        if cfg.backend == "mlflow":
            from torchrl.record.loggers import MLFlowLogger

            return MLFlowLogger(cfg.project, tracking_uri=mlflow_uri(cfg, run_dir))
    except Exception as exc:
        raise LoggerError(f"logger={cfg.backend} could not start: {type(exc).__name__}: {str(exc)[:200]}") from exc
    raise ValueError(f"unknown logger backend {cfg.backend!r}")  # (the schema refuses it first)


def mlflow_uri(cfg: LoggerConfig, run_dir: Path) -> str:
    """MLflow's tracking URI: ``logger.tracking_uri``, else a SQLite store in the run folder (MLflow's file
    store, ``mlruns/``, is deprecated and refused by recent releases)."""
    return cfg.tracking_uri or f"sqlite:///{(Path(run_dir) / 'mlflow.db').resolve()}"


def where(cfg: LoggerConfig, run_dir: Path) -> str:
    """Where a user finds the scalars, for the run's last log line."""
    if cfg.backend == "tensorboard":
        return f"TensorBoard: {command('tensorboard')} --logdir {Path(run_dir) / TENSORBOARD_DIR}"
    if cfg.backend == "csv":
        return f"scalars: {Path(run_dir) / CSV_DIR / 'scalars'}"
    if cfg.backend == "wandb":
        return f"W&B: {Path(run_dir) / 'wandb'}" + (" (upload with `wandb sync`)" if cfg.offline else "")
    return f"MLflow: {mlflow_uri(cfg, run_dir)} (`mlflow ui --backend-store-uri {mlflow_uri(cfg, run_dir)}`)"


def log_final(logger: Logger, hparams: dict, metrics: dict[str, float], step: int) -> None:
    """The run's configuration ``hparams`` (flat) with its final ``metrics``: TensorBoard's hparams table,
    elsewhere the configuration and the metrics as scalars at ``step``."""
    if isinstance(logger, TensorboardLogger):
        logger.experiment.add_hparams(hparams, metrics, run_name="hparams")
    else:
        logger.log_hparams(hparams)
        for tag, value in metrics.items():
            logger.log_scalar(tag, value, step)
    logger.flush()
