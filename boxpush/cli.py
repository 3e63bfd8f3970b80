"""What both entry points share: a configuration the user got wrong ends in one line and exit 2, whether
boxpush's schemas found it or Hydra did while composing (a misspelt key or group option, a bad value).

Hydra prints its own composition errors over several lines and exits 1 (``hydra/_internal/utils.py``,
``run_and_report``), with no hook to change that; with ``HYDRA_FULL_ERROR=1`` it raises them instead, which
lets :func:`run` turn them into boxpush's one line. A user who sets ``HYDRA_FULL_ERROR=1`` gets Hydra's
full traceback, as Hydra documents.
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import sys

USAGE_ERROR = 2  # the exit code of every configuration error (argparse's convention)


def error(message: str) -> str:
    return f"boxpush: error: {message}"


def _unknown_key(cause) -> str | None:
    """``unknown key: env.n_agnts (did you mean env.n_agents?)`` for omegaconf's "Key ... not in ..." error."""
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError

    if not isinstance(cause, (ConfigKeyError, ConfigAttributeError)) or not getattr(cause, "full_key", None):
        return None
    full_key, kind = str(cause.full_key), getattr(cause, "object_type", None)
    message = f"unknown key: {full_key}"
    if dataclasses.is_dataclass(kind):
        prefix, _, key = full_key.rpartition(".")
        close = difflib.get_close_matches(key, [f.name for f in dataclasses.fields(kind)], 1)
        if close:
            message += f" (did you mean {prefix + '.' if prefix else ''}{close[0]}?)"
    return message


def hydra_message(exc: BaseException) -> str:
    """One line for a Hydra composition error: what was wrong and, where Hydra knows them, the choices."""
    from hydra.errors import MissingConfigException, OverrideParseException

    if isinstance(exc, OverrideParseException) and getattr(exc, "override", None):
        return f"cannot parse the override {exc.override!r}: {str(exc).strip().splitlines()[0]}"
    unknown = _unknown_key(exc.__cause__)
    if unknown:
        return unknown
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if isinstance(exc, MissingConfigException) and getattr(exc, "options", None):
        options = [o for o in exc.options if not o.endswith("_schema")]  # schemas are not choices
        return f"{first.rstrip('.')} (choose one of: {', '.join(options)})"
    cause = exc.__cause__
    if cause is not None and str(cause).strip():
        detail = str(cause).strip().splitlines()[0]
        if detail not in first:
            return f"{first.rstrip('.')}: {detail}"
    return first


def run(main) -> None:
    """Call a ``@hydra.main`` function; a composition error exits 2 with one line on stderr."""
    from hydra.errors import CompactHydraException

    if os.environ.get("HYDRA_FULL_ERROR") == "1":  # the user asked for Hydra's full traceback
        main()
        return
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra then raises what it would print (see the module's docstring)
    try:
        main()
    except CompactHydraException as exc:  # overrides, composition, missing config groups or options
        print(error(hydra_message(exc)), file=sys.stderr)
        sys.exit(USAGE_ERROR)
