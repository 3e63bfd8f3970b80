"""boxpush's errors: :class:`BoxpushError`, the one base of every error a user can cause or meet (a bad
setting, a refused run folder, a damaged checkpoint or record, a full machine, a diverged loss, a refused
evaluation); entry points catch it and print one line. :class:`ConfigError` is the configuration layer's:
every schema (env, reward, algo, train, transfer, run) raises it; each other layer defines its own subclass
beside the code that raises it (``CheckpointError``, ``RecordsError``, ``ResourceError``, ``NumericalError``,
``EvaluationError``, ``VideoError``).

A leaf module, so that the run schema in ``boxpush/config.py`` can import every layer's schema while each of
those imports this.
"""


class BoxpushError(Exception):
    """An error with a message meant for the user: the entry points print it as one line (a bug is not one)."""


class ConfigError(BoxpushError, ValueError):
    """A setting is out of range or inconsistent; the message names the key."""


def require(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)
