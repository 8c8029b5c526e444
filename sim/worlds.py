"""World profiles (configs/worlds/*.yaml): the physical parameters of the "real" and "virtual" worlds."""

from __future__ import annotations

import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from predictors.io import config_path
from predictors.errors import BadInput
from predictors.io import read_yaml_mapping

_NUMBERS = ("physics_hz", "gravity", "ground_friction", "finger_friction", "restitution", "rolling_friction",
            "spinning_friction", "mass_scale", "com_offset_radius")


@dataclass(frozen=True)
class WorldProfile:
    """The physics of one world.

    Attributes:
        name: "real", "virtual", or the profile file's name.
        physics_hz: physics steps per second.
        gravity: m/s², positive, pointing down.
        ground_friction: Coulomb friction between an object and the table.
        finger_friction: Coulomb friction between an object and the finger.
        restitution: between an object and the table or the finger.
        rolling_friction, spinning_friction: on the object (metres, Bullet's units).
        mass_scale: the world's object masses are the nominal ones times this.
        com_offsets: per object name, array, shape (3,), the centre of mass minus the geometric centre,
            in the object frame.
        com_seed: seed for offsets of objects not listed, or None for no offset.
        com_offset_radius: the largest offset drawn for an unlisted object.
    """

    name: str
    physics_hz: float
    gravity: float
    ground_friction: float
    finger_friction: float
    restitution: float
    rolling_friction: float
    spinning_friction: float
    mass_scale: float
    com_offsets: dict[str, np.ndarray] = field(default_factory=dict)
    com_seed: int | None = None
    com_offset_radius: float = 0.0

    def com_offset(self, object_name: str) -> np.ndarray:
        """The centre-of-mass offset of an object in this world, array, shape (3,)."""
        if object_name in self.com_offsets:
            return self.com_offsets[object_name].copy()
        if self.com_seed is None or self.com_offset_radius <= 0:
            return np.zeros(3)
        rng = np.random.default_rng([self.com_seed, zlib.crc32(object_name.encode())])
        d = rng.normal(size=3)
        return np.round(d / np.linalg.norm(d) * self.com_offset_radius * rng.uniform() ** (1 / 3), 4)


def world_path(name_or_path: str | os.PathLike) -> Path:
    """configs/worlds/NAME.yaml for a built-in name, else the path itself."""
    builtin = config_path("worlds", f"{os.fspath(name_or_path)}.yaml")
    return builtin if builtin.is_file() else Path(name_or_path)


def load_world(name_or_path: str | os.PathLike) -> WorldProfile:
    """Load and validate a world profile.

    Args:
        name_or_path: "real", "virtual" or a YAML file.

    Raises:
        BadInput: missing file, malformed YAML, missing or invalid keys.
    """
    path = world_path(name_or_path)
    if not path.is_file():
        raise BadInput(path, "no such world profile (built-in worlds: real, virtual)")
    cfg = read_yaml_mapping(path, what="world profile")
    values = {}
    for key in _NUMBERS:
        value = cfg.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
            raise BadInput(path, f"{key} must be a non-negative number, got {value!r}")
        values[key] = float(value)
    if values["physics_hz"] < 240:
        raise BadInput(path, f"physics_hz must be at least 240, got {values['physics_hz']}")
    if values["mass_scale"] <= 0:
        raise BadInput(path, "mass_scale must be positive")
    offsets = cfg.get("com_offsets") or {}
    if not isinstance(offsets, dict):
        raise BadInput(path, "com_offsets must map object names to [x, y, z]")
    com = {}
    for name, value in offsets.items():
        arr = np.asarray(value, dtype=float) if isinstance(value, list) else None
        if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise BadInput(path, f"com_offsets.{name} must be [x, y, z], got {value!r}")
        com[str(name)] = arr
    seed = cfg.get("com_seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise BadInput(path, f"com_seed must be an integer or null, got {seed!r}")
    return WorldProfile(name=str(cfg.get("name", path.stem)), com_offsets=com, com_seed=seed, **values)
