"""Experiment presets: small YAML files in ``configs/`` naming what differs from defaults.

A preset is a nested mapping of ``TrainConfig`` fields, e.g. ``{env: landing,
actor: {kind: mpc}}``; the run's name defaults to the preset's file name. The shipped
presets are found through ``marlmpc.resources`` (a checkout's ``configs/`` or the installed
package's copy); ``load_preset_file`` reads one's own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from marlmpc.mappo.config import TrainConfig, override
from marlmpc.resources import preset_dir


def preset_names(directory: Path | None = None) -> tuple[str, ...]:
    """Names of the presets in ``directory`` (default: the shipped ones), sorted."""
    return tuple(sorted(p.stem for p in Path(directory or preset_dir()).glob("*.yaml")))


def preset_overrides(name: str, directory: Path | None = None) -> dict[str, Any]:
    """The raw mapping of preset ``name``; raises KeyError listing the known presets."""
    directory = Path(directory or preset_dir())
    path = directory / f"{name}.yaml"
    if not path.exists():
        known = ", ".join(preset_names(directory)) or "(none)"
        raise KeyError(f"unknown preset {name!r}; known presets: {known}")
    return _read_mapping(path)


def _read_mapping(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"preset {path} is not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise TypeError(f"preset {path} must be a mapping of config fields")
    return data


def load_preset(
    name: str, changes: dict[str, Any] | None = None, directory: Path | None = None
) -> TrainConfig:
    """TrainConfig of preset ``name`` with optional further nested ``changes``."""
    data = {"name": name, **preset_overrides(name, directory)}
    config = override(TrainConfig(), data, where=f"preset {name!r}")
    return override(config, changes or {}, where="override") if changes else config


def load_preset_file(path: Path, changes: dict[str, Any] | None = None) -> TrainConfig:
    """TrainConfig of one's own preset file (named after the file unless it sets ``name``).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not valid YAML.
        TypeError: not a YAML mapping.
        KeyError: an unknown field (the message names it).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"preset file {path} does not exist")
    data = {"name": path.stem, **_read_mapping(path)}
    config = override(TrainConfig(), data, where=f"preset file {path}")
    return override(config, changes or {}, where="override") if changes else config
