"""Filters for third-party messages that say nothing to a marlmpc user.

``install()`` (called when ``marlmpc`` is imported, so library use and the command line see
the same output) drops exactly two things and nothing else:

- ``mujoco.mjx.warp`` print()s ``Failed to import warp: ...`` on import when the optional
  NVIDIA warp is not installed;
- crazyflow attaches its drone model with an empty prefix, which MuJoCo reports as a
  warning (through its C handler: stderr and MUJOCO_LOG.TXT) and as a Python UserWarning.

Every other line, warning and MuJoCo message still shows. Heavy modules load lazily, so
the MuJoCo part waits, as an import hook, until ``mujoco`` is imported. This module imports
only the standard library.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import io
import re
import sys
import warnings
from typing import Any

WARP_IMPORT = re.compile(r"^Failed to import (warp|mujoco_warp): .*$")
EMPTY_PREFIX = "Attaching a spec with an empty prefix"


class _QuietImport(importlib.abc.MetaPathFinder):
    """Imports ``mujoco.mjx.warp`` without its warp messages and gives ``mujoco``, once
    imported, a warning handler without the empty-prefix message."""

    def find_spec(self, name: str, path: Any, target: Any = None) -> Any:
        if name not in ("mujoco", "mujoco.mjx.warp"):
            return None
        for finder in sys.meta_path:
            find = None if finder is self else getattr(finder, "find_spec", None)
            spec = None if find is None else find(name, path, target)
            if spec is not None and spec.loader is not None:
                spec.loader = _QuietLoader(spec.loader)
                return spec
        return None


class _QuietLoader(importlib.abc.Loader):
    """A module loader whose ``exec_module`` drops ``WARP_IMPORT`` lines from stdout."""

    def __init__(self, loader: Any):
        self.loader = loader

    def __getattr__(self, name: str) -> Any:  # resource readers etc. of the real loader
        return getattr(self.loader, name)

    def create_module(self, spec: Any) -> Any:
        return self.loader.create_module(spec)

    def exec_module(self, module: Any) -> None:
        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                self.loader.exec_module(module)
        finally:
            kept = [ln for ln in out.getvalue().splitlines() if not WARP_IMPORT.match(ln)]
            if kept:
                print("\n".join(kept))
        if module.__name__ == "mujoco":
            _filter_mujoco_warnings(module)


def _filter_mujoco_warnings(mujoco: Any) -> None:
    """MuJoCo warnings go to stderr as ``MuJoCo warning: ...``, the empty-prefix one not."""

    def warning(message: str) -> None:
        if not message.startswith(EMPTY_PREFIX):
            print(f"MuJoCo warning: {message}", file=sys.stderr)

    mujoco.set_mju_user_warning(warning)


def install() -> None:
    """Filter the messages above for the rest of the process (idempotent)."""
    warnings.filterwarnings("ignore", message=re.escape(EMPTY_PREFIX), category=UserWarning)
    if not any(isinstance(f, _QuietImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _QuietImport())
        if "mujoco" in sys.modules:
            _filter_mujoco_warnings(sys.modules["mujoco"])
