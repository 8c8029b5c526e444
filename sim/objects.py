"""Pushable objects, defined as data in configs/objects/ or given as a watertight mesh file."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from predictors.io import config_path
from predictors.errors import BadInput
from predictors.formats.trial import load_mesh
from predictors.io import read_yaml_mapping

DEFAULT_COLOR = (0.9, 0.45, 0.05)


@dataclass(frozen=True)
class CollisionBox:
    """A box collision primitive in the object frame."""

    size: tuple[float, float, float]
    center: tuple[float, float, float]


@dataclass
class ObjectSpec:
    """An object: its mesh in its own frame, mass, colour and the collision shapes pybullet uses.

    Attributes:
        name: the object's name.
        mesh: watertight mesh in the object frame (metres); its origin is the recorded frame.
        mass: kg.
        color: RGB in [0, 1].
        primitive: "box", "cylinder", "boxes" (a compound of boxes) or "mesh" (convex hull).
        boxes: the boxes of a "boxes" or "box" object.
        radius, height: of a "cylinder" (about the object's z axis).
        source: where the spec came from.
    """

    name: str
    mesh: trimesh.Trimesh
    mass: float
    color: tuple[float, float, float]
    primitive: str
    boxes: tuple[CollisionBox, ...] = ()
    radius: float = 0.0
    height: float = 0.0
    source: str = ""

    @property
    def geometric_center(self) -> np.ndarray:
        """The volume centroid, array, shape (3,): the centre of mass of a uniform object."""
        return np.asarray(self.mesh.center_mass, dtype=float)

    @property
    def rest_height(self) -> float:
        """Height of the object frame's origin above the table when the object rests upright."""
        return float(-self.mesh.vertices[:, 2].min())


def _positive(cfg: dict, key: str, where: Path, count: int | None = None) -> float | tuple[float, ...]:
    value = cfg.get(key)
    values = value if count is not None else [value]
    if count is not None and (not isinstance(value, list) or len(value) != count):
        raise BadInput(where, f"{key} must be a list of {count} positive numbers, got {value!r}")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
            raise BadInput(where, f"{key} must be positive, got {value!r}")
    return tuple(float(v) for v in values) if count is not None else float(value)


def _polyflap_mesh(length: float, width: float, thickness: float) -> trimesh.Trimesh:
    """An L-shaped prism: the profile in the x–z plane, extruded along y."""
    profile = np.array([(0, 0), (length, 0), (length, thickness), (thickness, thickness),
                        (thickness, length), (0, length)])
    n = len(profile)
    vertices = np.array([(x, y, z) for y in (-width / 2, width / 2) for x, z in profile])
    fan = [(0, i, i + 1) for i in range(1, n - 1)]  # vertex 0 is the outer corner: the fan stays inside
    faces = [(a, c, b) for a, b, c in fan] + [(a + n, b + n, c + n) for a, b, c in fan]
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, j + n), (i, j + n, i + n)]
    mesh = trimesh.Trimesh(vertices, np.array(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def _source(path: Path) -> str:
    """What meta.json records as an object's source: a shipped spec by its place in the repository
    (``configs/objects/box.yaml``), not this checkout's absolute path, so that two clones write the same
    trials; a file of the user's as it was given."""
    try:
        return "configs/" + Path(path).resolve().relative_to(config_path().resolve()).as_posix()
    except ValueError:
        return str(path)


def _builtin(cfg: dict, where: Path) -> ObjectSpec:
    shape = cfg.get("shape")
    mass = _positive(cfg, "mass", where)
    color = tuple(float(c) for c in cfg.get("color", DEFAULT_COLOR))
    name = str(cfg.get("name", where.stem))
    source = _source(where)
    if shape == "box":
        size = _positive(cfg, "size", where, 3)
        mesh = trimesh.creation.box(extents=size)
        return ObjectSpec(name, mesh, mass, color, "box", boxes=(CollisionBox(size, (0.0, 0.0, 0.0)),),
                          source=source)
    if shape == "cylinder":
        radius, height = _positive(cfg, "radius", where), _positive(cfg, "height", where)
        mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=48)
        return ObjectSpec(name, mesh, mass, color, "cylinder", radius=radius, height=height, source=source)
    if shape == "polyflap":
        length, width, thickness = _positive(cfg, "plate", where, 3)
        mesh = _polyflap_mesh(length, width, thickness)
        centroid = np.asarray(mesh.center_mass)
        mesh.apply_translation(-centroid)
        flat = CollisionBox((length, width, thickness), tuple(np.array([length / 2, 0, thickness / 2]) - centroid))
        upright = CollisionBox((thickness, width, length), tuple(np.array([thickness / 2, 0, length / 2]) - centroid))
        return ObjectSpec(name, mesh, mass, color, "boxes", boxes=(flat, upright), source=source)
    raise BadInput(where, f"shape must be box, cylinder or polyflap, got {shape!r}")


def builtin_object_names() -> list[str]:
    """Names of the objects in configs/objects/."""
    return sorted(p.stem for p in config_path("objects").glob("*.yaml"))


def load_object(name_or_path: str | os.PathLike, *, mass: float | None = None,
                color: tuple[float, float, float] | None = None) -> ObjectSpec:
    """An object by built-in name (configs/objects/NAME.yaml), a YAML spec, or a mesh file (OBJ/STL).

    Args:
        name_or_path: ``box``, ``cylinder``, ``polyflap``, ``tallbox``, a ``.yaml`` file, or a mesh file.
        mass: kg; required for a mesh file, overrides the spec otherwise.
        color: RGB in [0, 1]; overrides the spec.

    Raises:
        BadInput: unknown name, missing/malformed spec, missing or non-watertight mesh, no mass.
    """
    text = os.fspath(name_or_path)
    builtin = config_path("objects", f"{text}.yaml")
    path = builtin if builtin.is_file() else Path(text)
    if path.suffix.lower() in (".yaml", ".yml"):
        spec = _builtin(read_yaml_mapping(path, what="object spec"), path)
    elif os.sep in text or "." in Path(text).name:
        mesh = load_mesh(path)
        if mass is None:
            raise BadInput(path, "a mesh object needs a mass (kg)")
        spec = ObjectSpec(path.stem, mesh, 1.0, DEFAULT_COLOR, "mesh", source=_source(path))
    else:
        raise BadInput(text, f"unknown object; built-in objects are {', '.join(builtin_object_names())},"
                             " or give a mesh file (OBJ/STL) and its mass")
    if mass is not None:
        if not np.isfinite(mass) or mass <= 0:
            raise BadInput("mass", f"must be positive, got {mass}")
        spec.mass = float(mass)
    if color is not None:
        spec.color = tuple(float(c) for c in color)
    return spec


def object_for_trial(trial) -> ObjectSpec:
    """The simulator's object for a trial (``predictors.formats.trial.Trial``): the built-in spec (its collision
    primitives) when the name is one and the mesh is the built-in one, else the trial's mesh (as its convex
    hull); either with the mass from meta.json.

    Raises:
        BadInput: meta.json's object.mass is not a positive number.
    """
    obj = trial.meta["object"]
    mass = obj.get("mass")
    if not isinstance(mass, (int, float)) or not np.isfinite(mass) or mass <= 0:
        raise BadInput(trial.path / "meta.json", f"object.mass must be a positive number to simulate it, got {mass!r}")
    name = obj.get("name")
    if name in builtin_object_names():
        spec = load_object(name, mass=float(mass))
        same = spec.mesh.vertices.shape == trial.mesh.vertices.shape
        if same and np.allclose(spec.mesh.vertices, trial.mesh.vertices):
            return spec
    return ObjectSpec(str(name or "object"), trial.mesh, float(mass), (0.9, 0.45, 0.05), "mesh", source=str(trial.path))
