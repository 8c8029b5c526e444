"""pushtrack's data: world profiles, objects, the scene, predictor constants, experiments (YAML)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent


def config_path(*parts: str) -> Path:
    """The path of a configuration file shipped with pushtrack, e.g. ``config_path("worlds", "real.yaml")``."""
    return ROOT.joinpath(*parts)
