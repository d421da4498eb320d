"""The library's own exceptions: each message is one line that names the problem and the
argument to change, in the caller's terms (a keyword in Python, a flag on the command line).

Each also derives from the built-in exception a caller would catch for that kind of
problem (``ValueError``, ``TypeError``, ``FileExistsError``, ``FileNotFoundError``), so
code written against those keeps working.
"""

from __future__ import annotations

import math
from typing import Any


class MarlmpcError(Exception):
    """Base class of every error marlmpc raises on purpose."""


class InvalidArgument(MarlmpcError, ValueError):
    """An argument out of its range, of a name that is not known, or of the wrong type."""


class UnknownName(InvalidArgument, KeyError):
    """A name (env, preset, config field) that is not known; the message lists the known."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class RunExists(MarlmpcError, FileExistsError):
    """A run directory that would be overwritten."""


class NotFound(MarlmpcError, FileNotFoundError):
    """A run directory, shipped policy, checkpoint or file that does not exist."""


def integer(value: Any, name: str, minimum: int | None = None) -> int:
    """``value`` as an int (bools refused) at least ``minimum``; ``name`` is how the caller
    spells the argument (``episodes`` or ``--episodes``)."""
    if isinstance(value, bool) or not isinstance(value, int):
        got = f"{value!r} ({type(value).__name__})"
        raise InvalidArgument(f"{name} must be an integer, got {got}")
    if minimum is not None and value < minimum:
        raise InvalidArgument(f"{name} must be at least {minimum}, got {value}")
    return int(value)


def number(value: Any, name: str, positive: bool = False, minimum: float | None = None) -> float:
    """``value`` as a finite float, > 0 when ``positive``, >= ``minimum`` if given."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        got = f"{value!r} ({type(value).__name__})"
        raise InvalidArgument(f"{name} must be a number, got {got}")
    value = float(value)
    if not math.isfinite(value):
        raise InvalidArgument(f"{name} must be finite, got {value}")
    if positive and value <= 0:
        raise InvalidArgument(f"{name} must be positive, got {value:g}")
    if minimum is not None and value < minimum:
        raise InvalidArgument(f"{name} must be at least {minimum:g}, got {value:g}")
    return value


def flag(value: Any, name: str) -> bool:
    """``value`` as a bool (only True or False)."""
    if not isinstance(value, bool):
        raise InvalidArgument(f"{name} must be True or False, got {value!r}")
    return value
