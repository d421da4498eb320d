"""Experiment presets: small YAML files in ``configs/`` naming what differs from defaults.

A preset is a nested mapping of ``TrainConfig`` fields, e.g. ``{env: rover_landing,
actor: {kind: mpc}}``; the run's name defaults to the preset's file name.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from marlmpc.mappo.config import TrainConfig, override

PRESET_DIR = Path(__file__).resolve().parents[2] / "configs"


def preset_names(directory: Path = PRESET_DIR) -> tuple[str, ...]:
    """Names of the presets in ``directory``, sorted."""
    return tuple(sorted(p.stem for p in Path(directory).glob("*.yaml")))


def preset_overrides(name: str, directory: Path = PRESET_DIR) -> dict[str, Any]:
    """The raw mapping of preset ``name``; raises KeyError listing the known presets."""
    path = Path(directory) / f"{name}.yaml"
    if not path.exists():
        known = ", ".join(preset_names(directory)) or "(none)"
        raise KeyError(f"unknown preset {name!r}; known presets: {known}")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise TypeError(f"preset {path} must be a mapping of config fields")
    return data


def load_preset(
    name: str, changes: dict[str, Any] | None = None, directory: Path = PRESET_DIR
) -> TrainConfig:
    """TrainConfig of preset ``name`` with optional further nested ``changes``."""
    data = {"name": name, **preset_overrides(name, directory)}
    config = override(TrainConfig(), data, where=f"preset {name!r}")
    return override(config, changes or {}, where="override") if changes else config
