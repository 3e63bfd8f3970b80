"""Where a design search is kept, and which of its trials are still alive.

Storage (``design.storage``): ``sqlite`` is ``outputs/design/<study>.db`` (one machine, a few workers);
``journal`` is Optuna's journal file ``outputs/design/<study>.journal`` (many workers on a shared file system,
where SQLite's locking is not safe); ``journal:<file>`` a journal elsewhere; anything else is a database URL for
Optuna's RDBStorage (``sqlite:///…``, ``postgresql://…``, ``mysql://…``).

Liveness: a worker killed outright (SIGKILL, a lost node) leaves its trial RUNNING. Optuna's own heartbeat is
a feature of RDBStorage only (Optuna 5.0's JournalStorage has none), and the cluster case needs the journal,
so the search keeps one mechanism for both: the worker running a trial writes a ``heartbeat`` user attribute
every ``design.heartbeat_s`` from a thread; a RUNNING trial whose heartbeat is older than
``design.stale_after_s``, or whose worker process on this host is gone, is marked FAIL by the next worker that
looks, and re-queued with the same parameters (Optuna's ``RetryHeartbeatStaleTrialCallback``, keeping its intermediate values), so that its retry
resumes the trial's run folder from its last checkpoint.
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from ..errors import ConfigError

DESIGN_DIR = Path("outputs/design")  # relative to the working directory, like outputs/runs


def study_dir(study: str) -> Path:
    """The folder of a study's trials (``<study_dir>/trials/<number>``) and of its report."""
    return DESIGN_DIR / study


def storage_location(spec: str, study: str) -> tuple[str, str]:
    """(kind, where): ``("rdb", url)`` or ``("journal", path)`` of a ``design.storage`` value."""
    if spec == "sqlite":
        return "rdb", f"sqlite:///{DESIGN_DIR / f'{study}.db'}"
    if spec == "journal":
        return "journal", str(DESIGN_DIR / f"{study}.journal")
    if spec.startswith("journal:"):
        return "journal", spec.removeprefix("journal:")
    if "://" not in spec:
        raise ConfigError(
            f"design.storage={spec!r}: give sqlite, journal, journal:<file> or a database URL (sqlite:///<file>, "
            "postgresql://…)"
        )
    return "rdb", spec


def _sqlite_file(url: str) -> Path | None:
    return Path(url.removeprefix("sqlite:///")) if url.startswith("sqlite:///") else None


def check_location(spec: str, study: str) -> None:
    """Refuse a storage whose folder does not exist, before anything is written (the default folder,
    outputs/design/, is created when the search starts)."""
    kind, where = storage_location(spec, study)
    path = Path(where) if kind == "journal" else _sqlite_file(where)
    default = spec in ("sqlite", "journal")
    if path is not None and not default and not path.parent.is_dir():
        raise ConfigError(f"design.storage={spec!r}: the folder {path.parent} does not exist")


def open_storage(spec: str, study: str, create: bool = True):
    """The Optuna storage of ``design.storage``; raises ConfigError with one line where it cannot be opened."""
    import optuna

    kind, where = storage_location(spec, study)
    check_location(spec, study)
    path = Path(where) if kind == "journal" else _sqlite_file(where)
    if path is not None and not create and not path.exists():
        raise ConfigError(f"no study storage at {path}")
    if create and spec in ("sqlite", "journal"):
        DESIGN_DIR.mkdir(parents=True, exist_ok=True)
    for attempt in range(4):
        try:
            if kind == "journal":
                from optuna.storages.journal import JournalFileBackend

                return optuna.storages.JournalStorage(JournalFileBackend(where))
            # a long SQLite lock timeout: two workers on one file wait for each other's short writes
            engine = {"connect_args": {"timeout": 120}} if where.startswith("sqlite") else None
            return optuna.storages.RDBStorage(where, engine_kwargs=engine)
        except Exception as exc:  # a driver missing, a host unreachable, a bad URL: the library's first line
            # two workers creating one new SQLite file at once: the second's schema write fails; it waits, retries
            if "IntegrityError" in type(exc).__name__ + str(exc) and attempt < 3:
                time.sleep(1 + attempt)
                continue
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ConfigError(f"cannot open the study storage {where}: {first}") from None


# ------------------------------------------------------------------ liveness
def worker_id() -> str:
    """``host:pid:start`` of this process; the start time (from /proc) tells a reused pid apart."""
    return f"{socket.gethostname()}:{os.getpid()}:{_start_time(os.getpid())}"


def _start_time(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return "?"


def worker_here(worker: str | None) -> bool:
    """Whether ``worker`` (a :func:`worker_id`) ran on this host."""
    return bool(worker) and worker.split(":")[0] == socket.gethostname()


def worker_gone(worker: str | None) -> bool:
    """Whether ``worker`` (a :func:`worker_id`) ran on this host and its process no longer exists."""
    if not worker:
        return False
    host, pid, start = (worker.split(":") + ["", "", ""])[:3]
    if host != socket.gethostname() or not pid.isdigit():
        return False  # another host's worker: only its heartbeat tells
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        pass
    return start != "?" and _start_time(int(pid)) != start


class Heartbeat:
    """Writes the trial's ``heartbeat`` user attribute every ``interval`` seconds while the trial runs."""

    def __init__(self, study, trial_id: int, interval: float):
        self.storage, self.trial_id, self.interval = study._storage, trial_id, interval
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name="design-heartbeat", daemon=True)

    def __enter__(self):
        self.storage.set_trial_user_attr(self.trial_id, "heartbeat", time.time())
        self._thread.start()
        return self

    def _beat(self) -> None:
        from optuna.exceptions import UpdateFinishedTrialError

        while not self._stop.wait(self.interval):
            try:
                self.storage.set_trial_user_attr(self.trial_id, "heartbeat", time.time())
            except UpdateFinishedTrialError:  # the trial was finished meanwhile (by this worker or another)
                return
            except Exception:  # a lock timeout, a file-system hiccup: beat again at the next interval
                continue

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


# the first word of the reason of a trial failed for a stop signal, or found stale: such a trial is queued again
INTERRUPTED, STALE = "interrupted", "stale"
REQUEUED_REASONS = (INTERRUPTED, STALE)
# a trial's own liveness and failure: not carried over to its retry, which another worker runs
NOT_INHERITED = ("worker", "heartbeat", "reason")


@contextmanager
def signals_held():
    """SIGTERM, SIGINT and SIGUSR2 ignored for a few storage writes (in the main thread; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = (signal.SIGTERM, signal.SIGINT, signal.SIGUSR2)
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in held}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def requeue(study, frozen, max_retries: int) -> bool:
    """Queue a failed trial again with its parameters and reports (its retry resumes its run folder, so the
    reports before the checkpoint stay true), unless it was retried ``max_retries`` times; whether it is
    queued now (or was already). The retry is recorded as Optuna's ``RetryHeartbeatStaleTrialCallback``
    records it (``failed_trial``, ``retry_history``, read by its ``retry_history``), but written here: that
    callback copies every user attribute, and a copied ``worker`` would make the retry look like the dead
    worker's trial the moment another worker takes it."""
    import optuna
    from optuna.storages import RetryHeartbeatStaleTrialCallback

    history = [*frozen.system_attrs.get("retry_history", []), frozen.number]
    trials = study.get_trials(deepcopy=False)
    if any(frozen.number in RetryHeartbeatStaleTrialCallback.retry_history(t) for t in trials):
        return True  # queued already (by its own worker before it was killed, or by another worker)
    if len(history) > max_retries:
        return False
    system = {**frozen.system_attrs, "failed_trial": history[0], "retry_history": history}
    study.add_trial(
        optuna.create_trial(
            state=optuna.trial.TrialState.WAITING,
            params=frozen.params,
            distributions=frozen.distributions,
            user_attrs={k: v for k, v in frozen.user_attrs.items() if k not in NOT_INHERITED},
            system_attrs=system,
            intermediate_values=frozen.intermediate_values,
        )
    )
    return True


def fail_stale_trials(study, stale_after_s: float, max_retries: int, log=print) -> list[int]:
    """Mark FAIL every RUNNING trial whose worker is gone or whose heartbeat is older than ``stale_after_s``
    (never one whose worker runs on this host and is alive), after queuing it again (same parameters) unless
    it was retried ``max_retries`` times; returns their numbers. Also queues a trial that was failed for a
    stop or as stale whose worker was killed before it queued the retry. Queuing is idempotent, so two workers
    looking at once queue a trial once (on SQLite, where a transaction does not lock the row, almost always)."""
    import optuna
    from optuna.trial import TrialState

    now, failed = time.time(), []
    for t in study.get_trials(deepcopy=False, states=(TrialState.FAIL,)):
        # failed for a stop or as stale by a worker killed before it queued the retry (loky terminates a
        # multirun's other workers when one exits): queue it now (requeue skips a trial already queued)
        if str(t.user_attrs.get("reason") or "").startswith(REQUEUED_REASONS):
            requeue(study, t, max_retries)
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        beat, worker = t.user_attrs.get("heartbeat"), t.user_attrs.get("worker")
        gone = worker_gone(worker)
        if not gone and worker_here(worker):
            continue  # alive on this host: slow storage writes, not a lost worker
        if not gone and beat is not None and now - float(beat) < stale_after_s:
            continue
        if not gone and beat is None and t.datetime_start is not None:  # before its first beat: by its start
            if now - t.datetime_start.timestamp() < stale_after_s:
                continue
        why = "its worker process is gone" if gone else f"no heartbeat for {stale_after_s:.0f} s"
        with signals_held():
            try:
                study._storage.set_trial_user_attr(t._trial_id, "reason", f"{STALE}: {why}")
                queued = requeue(study, study._storage.get_trial(t._trial_id), max_retries)  # first: see fail()
                if not study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL):
                    continue
            except (optuna.exceptions.UpdateFinishedTrialError, RuntimeError):  # another worker was first
                continue
        again = "queued again" if queued else f"not queued again (retried {max_retries} times)"
        log(f"design: trial {t.number} was left running ({why}): marked failed, {again}")
        failed.append(t.number)
    return failed
