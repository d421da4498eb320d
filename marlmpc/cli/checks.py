"""Range checks of the commands' numeric options, made before anything loads or compiles."""

from __future__ import annotations

import sys


def at_least(command: str, **values: tuple[float | None, float]) -> None:
    """Exit naming the first option below its minimum ({name: (value, minimum)}; a None
    value passes), before anything loads or compiles."""
    for name, (value, minimum) in values.items():
        if value is not None and value < minimum:
            flag = "--" + name.replace("_", "-")
            sys.exit(f"marlmpc {command}: {flag} must be at least {minimum:g}, got {value:g}")
