"""Typed errors and the input checks that raise them.

The CLI prints a :class:`GelbotsInputError` message on one line and exits with code 2.
"""

import difflib
from collections.abc import Iterable


class GelbotsInputError(ValueError):
    """Bad user input: the message names the offending parameter and the allowed range."""


class RunDirectoryNotEmpty(GelbotsInputError):
    """A new run was asked to write into a directory that holds files (a previous run).

    Attributes
    ----------
    path : pathlib.Path
        The directory.
    """

    def __init__(self, path) -> None:
        super().__init__(
            f"run directory {path} exists and is not empty; choose another directory or "
            "overwrite the previous run"
        )
        self.path = path


class SimulationError(RuntimeError):
    """A numerical failure during a run (NaN, inverted element, phi >= 0.99, ...)."""


def require(ok: bool, name: str, value, rule: str) -> None:
    """Raise ``GelbotsInputError("<name> = <value> <rule>")`` unless ``ok``."""
    if not ok:
        raise GelbotsInputError(f"{name} = {value!r} {rule}")


def require_choice(name: str, value, allowed) -> None:
    """Raise GelbotsInputError unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise GelbotsInputError(f"{name} = {value!r} is not one of {', '.join(allowed)}")


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """``" (did you mean X?)"`` for the choice closest to ``name`` (difflib), or ``""``."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""
