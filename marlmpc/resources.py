"""Where the presets (``configs/``) and the shipped policies (``pretrained/``) are.

In a source checkout (an editable install) they are the checkout's top-level folders; an
installed package carries them as ``marlmpc._configs`` and ``marlmpc._pretrained``
(pyproject.toml). Shipped policies are read-only package data: commands that evaluate
one write to the working folder (``output_dir``), never into the package.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parents[1]


def _folder(checkout_name: str, package: str) -> Path:
    local = _CHECKOUT / checkout_name
    if local.is_dir() and (_CHECKOUT / "pyproject.toml").is_file():
        return local
    # Data-only folders install as namespace packages: their one search location.
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(f"marlmpc is installed without its {checkout_name}/ ({package})")
    return Path(next(iter(spec.submodule_search_locations)))


def preset_dir() -> Path:
    """The folder of the presets (``<name>.yaml``)."""
    return _folder("configs", "marlmpc._configs")


def pretrained_dir() -> Path:
    """The folder of the shipped policies (one run directory each)."""
    return _folder("pretrained", "marlmpc._pretrained")


def shipped_policies() -> tuple[str, ...]:
    """Names of the shipped policies, sorted."""
    root = pretrained_dir()
    return tuple(sorted(p.name for p in root.iterdir() if (p / "config.yaml").is_file()))


def is_shipped(run_dir: Path) -> bool:
    """Whether ``run_dir`` is one of the shipped policies' folders."""
    try:
        return Path(run_dir).resolve().parent == pretrained_dir().resolve()
    except OSError:
        return False


def resolve_run(run: str | Path) -> Path:
    """A run directory as given, or else the shipped policy of that name.

    Raises:
        FileNotFoundError: neither exists (the message lists the shipped policies).
    """
    path = Path(run)
    if path.exists():
        return path
    shipped = pretrained_dir() / str(run)
    if len(path.parts) == 1 and (shipped / "config.yaml").is_file():
        return shipped
    names = ", ".join(shipped_policies())
    raise FileNotFoundError(
        f"{run} is neither a run directory nor a shipped policy (shipped: {names})"
    )


def output_dir(run_dir: Path) -> Path:
    """Default folder of a run's evaluation outputs: ``RUN/eval``, or for a shipped policy
    ``./eval/<name>`` in the working folder (the package stays as installed)."""
    run_dir = Path(run_dir)
    if is_shipped(run_dir):
        return Path.cwd() / "eval" / run_dir.name
    return run_dir / "eval"
