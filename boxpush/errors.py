"""The configuration layer's error: every schema (env, reward, algo, train, transfer, run) raises it.

A leaf module, so that the run schema in ``boxpush/config.py`` can import every layer's schema while each of
those imports this.
"""


class ConfigError(ValueError):
    """A setting is out of range or inconsistent; the message names the key."""


def require(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)
