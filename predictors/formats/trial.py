"""The trial format (docs/design.md, the trial format): the one reader and validator for every part of pushtrack.

A trial is a directory with meta.json, object.obj, finger.txt, object.txt and optionally joints.txt and
video.mp4. A predictor may read the meta, the mesh, the finger and only the *initial* object pose;
:meth:`Trial.ground_truth` reads the rest of object.txt and is for evaluation only. A real log may know the
object's pose at a few steps only (Zhou et al.'s logs: the start and the end): meta.json's
``ground_truth_steps`` lists them, object.txt holds those lines alone, and :meth:`Trial.known_ground_truth`
reads them (docs/import.md).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from predictors.io import atomic_write_json, atomic_write_text
from predictors.errors import BadInput, InputWarning
from predictors.io import read_json
from predictors.se3 import transform_from_pq
from predictors.formats.tum import format_tum, read_tum

FORMAT = "pushtrack-trial/1"
# time stamps that differ by less agree (TUM files hold 9 significant digits: 1e-8 s at 10 s)
TIME_TOLERANCE = 1e-6
# a mesh larger than this (m) along any axis is taken for one in other units (millimetres)
MAX_MESH_EXTENT = 2.0
# an initial pose this far (m) below the table top or into the finger is reported
START_TOLERANCE = 0.002
FINGER_SHAPES = ("sphere_rod", "cylinder")


@dataclass(frozen=True)
class FingerGeometry:
    """The pushing finger, in its own frame (origin at the tip's centre, z along the finger's axis).

    ``sphere_rod``: a sphere of ``tip_radius`` at the origin and a rod of ``rod_radius`` from the origin
    along +z for ``rod_length`` (the Katana finger). ``cylinder``: a cylinder of ``radius`` about z,
    from z = -length/2 to +length/2 (the MIT push dataset's vertical probe).
    """

    shape: str
    tip_radius: float = 0.0
    rod_radius: float = 0.0
    rod_length: float = 0.0
    radius: float = 0.0
    length: float = 0.0

    @classmethod
    def from_meta(cls, finger: dict[str, Any], where: str | os.PathLike) -> "FingerGeometry":
        shape = finger.get("shape")
        if shape not in FINGER_SHAPES:
            raise BadInput(where, f"finger.shape must be one of {', '.join(FINGER_SHAPES)}, got {shape!r}")
        keys = ("tip_radius", "rod_radius", "rod_length") if shape == "sphere_rod" else ("radius", "length")
        values = {}
        for key in keys:
            value = finger.get(key)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise BadInput(where, f"finger.{key} must be a positive number, got {value!r}")
            values[key] = float(value)
        return cls(shape=shape, **values)

    def to_meta(self) -> dict[str, Any]:
        if self.shape == "sphere_rod":
            return {"shape": self.shape, "tip_radius": self.tip_radius, "rod_radius": self.rod_radius,
                    "rod_length": self.rod_length}
        return {"shape": self.shape, "radius": self.radius, "length": self.length}


@dataclass(frozen=True)
class Camera:
    """A pinhole camera in the OpenCV convention (x right, y down, z forward)."""

    width: int
    height: int
    K: np.ndarray  # array, shape (3, 3)
    T_world_camera: np.ndarray  # array, shape (4, 4)

    @classmethod
    def from_meta(cls, camera: dict[str, Any], where: str | os.PathLike) -> "Camera":
        try:
            width, height = int(camera["width"]), int(camera["height"])
            K = np.asarray(camera["K"], dtype=float)
            T = np.asarray(camera["T_world_camera"], dtype=float)
        except KeyError as exc:
            raise BadInput(where, f"camera has no {exc.args[0]!r}") from None
        except (TypeError, ValueError):
            raise BadInput(where, "camera K / T_world_camera are not numeric matrices") from None
        if K.shape != (3, 3) or T.shape != (4, 4):
            raise BadInput(where, f"camera K must be 3x3 and T_world_camera 4x4, got {K.shape} and {T.shape}")
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(T))):
            raise BadInput(where, "camera holds NaN or infinite values")
        if width <= 0 or height <= 0 or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise BadInput(where, "camera size and focal lengths must be positive")
        if not np.allclose(K[[1, 2, 2], [0, 0, 1]], 0.0) or not np.isclose(K[2, 2], 1.0):
            raise BadInput(where, "camera K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
        R = T[:3, :3]
        if (not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
                or np.linalg.det(R) < 0):
            raise BadInput(where, "camera T_world_camera is not a rigid transform (a rotation and a translation,"
                                  " last row 0 0 0 1)")
        return cls(width=width, height=height, K=K, T_world_camera=T)

    def to_meta(self) -> dict[str, Any]:
        return {"width": self.width, "height": self.height, "K": self.K.tolist(),
                "T_world_camera": self.T_world_camera.tolist()}


@dataclass
class Trial:
    """One push trial, as much of it as a predictor or tracker may see.

    Attributes:
        path: the trial directory.
        meta: meta.json as a dict.
        t: array, shape (T+1,), seconds.
        T_world_finger: array, shape (T+1, 4, 4), the fingertip poses.
        T_world_object_initial: array, shape (4, 4), the object's pose at step 0.
        mesh: the object's mesh in its own frame.
        finger: the finger geometry.
        camera: the camera, or None when the trial has no video.
        video: the video file, or None.
        joints: array, shape (T+1, J), or None.
    """

    path: Path
    meta: dict[str, Any]
    t: np.ndarray
    T_world_finger: np.ndarray
    T_world_object_initial: np.ndarray
    mesh: trimesh.Trimesh
    finger: FingerGeometry
    camera: Camera | None = None
    video: Path | None = None
    joints: np.ndarray | None = None
    _ground_truth: np.ndarray | None = field(default=None, repr=False)

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def steps(self) -> int:
        return int(self.meta["steps"])

    @property
    def dt(self) -> float:
        return float(self.meta["dt"])

    @property
    def has_ground_truth(self) -> bool:
        return (self.path / "object.txt").exists()

    @property
    def ground_truth_steps(self) -> np.ndarray:
        """The steps whose object pose object.txt holds: every step, unless meta.json's ``ground_truth_steps``
        lists fewer (a real log that knows the pose at the start and the end only), array, shape (K,)."""
        known = self.meta.get("ground_truth_steps")
        return np.arange(self.steps + 1) if known is None else np.asarray(known, dtype=int)

    @property
    def ground_truth_complete(self) -> bool:
        """Whether object.txt holds the pose at every step."""
        return len(self.ground_truth_steps) == self.steps + 1

    def known_ground_truth(self) -> tuple[np.ndarray, np.ndarray]:
        """The object poses object.txt holds, at the steps it holds them, for evaluation only.

        Returns:
            steps: array, shape (K,), increasing, steps[0] = 0. T_world_object: array, shape (K, 4, 4).
        """
        if self._ground_truth is None:
            path = self.path / "object.txt"
            t, T = read_tum(path)
            steps = self.ground_truth_steps
            if len(T) != len(steps):
                what = "steps + 1" if self.ground_truth_complete else "meta.json's ground_truth_steps"
                raise BadInput(path, f"expected {len(steps)} poses ({what}), got {len(T)}")
            if not self.ground_truth_complete and not np.allclose(t, steps * self.dt, rtol=0, atol=1e-6):
                raise BadInput(path, "time stamps are not those of meta.json's ground_truth_steps (step x dt)")
            if self.ground_truth_complete and not np.allclose(t, self.t, rtol=0.0, atol=TIME_TOLERANCE):
                k = int(np.argmax(np.abs(t - self.t) > TIME_TOLERANCE))
                raise BadInput(path, f"pose {k}: time stamp {t[k]:.9g} s, but finger.txt's is {self.t[k]:.9g} s")
            self._ground_truth = T
        return self.ground_truth_steps, self._ground_truth

    def ground_truth(self) -> np.ndarray:
        """The whole recorded object trajectory, for evaluation only.

        Returns:
            array, shape (T+1, 4, 4).

        Raises:
            BadInput: object.txt does not hold every step (see :meth:`known_ground_truth`).
        """
        if not self.ground_truth_complete:
            known = self.ground_truth_steps
            raise BadInput(self.path / "object.txt",
                           f"holds the object's pose at {len(known)} of {self.steps + 1} steps only (meta.json"
                           f" ground_truth_steps: {', '.join(map(str, known[:4]))}{', ...' if len(known) > 4 else ''});"
                           " this needs every step")
        return self.known_ground_truth()[1]


def _read_meta(path: Path) -> dict[str, Any]:
    meta = read_json(path)
    if not isinstance(meta, dict):
        raise BadInput(path, "must hold a JSON object")
    if meta.get("format") != FORMAT:
        raise BadInput(path, f"format must be {FORMAT!r}, got {meta.get('format')!r}")
    for key in ("dt", "steps", "object", "finger"):
        if key not in meta:
            raise BadInput(path, f"missing key {key!r}")
    dt, steps = meta["dt"], meta["steps"]
    if not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise BadInput(path, f"dt must be a positive number, got {dt!r}")
    if not isinstance(steps, int) or steps < 1:
        raise BadInput(path, f"steps must be a positive integer, got {steps!r}")
    if not isinstance(meta["object"], dict) or "mesh" not in meta["object"]:
        raise BadInput(path, "object must be an object with a 'mesh' file name")
    known = meta.get("ground_truth_steps")
    if known is not None:
        if (not isinstance(known, list) or not known or not all(isinstance(k, int) and not isinstance(k, bool)
                                                                for k in known)):
            raise BadInput(path, f"ground_truth_steps must be a list of step numbers, got {known!r}")
        if known[0] != 0 or any(b <= a for a, b in zip(known, known[1:])) or known[-1] > steps:
            raise BadInput(path, f"ground_truth_steps must start at 0 and increase up to steps ({steps}),"
                                 f" got {known!r}")
    mesh = meta["object"]["mesh"]
    if not isinstance(mesh, str) or not mesh or Path(mesh).name != mesh:
        raise BadInput(path, f"object.mesh must be the name of a file in the trial directory, got {mesh!r}")
    return meta


def load_mesh(path: str | os.PathLike, *, require_watertight: bool = True) -> trimesh.Trimesh:
    """Load a triangle mesh (OBJ, STL, ...) in metres.

    Args:
        path: the mesh file.
        require_watertight: refuse meshes with holes (their volume and inside are undefined).

    Raises:
        BadInput: the file is missing, unreadable, empty, or not watertight.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInput(path, "no such mesh file")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many types for malformed files
        raise BadInput(path, f"cannot read mesh: {exc}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise BadInput(path, "holds no triangles")
    if not np.all(np.isfinite(mesh.vertices)):
        raise BadInput(path, "mesh has NaN or infinite vertices")
    extents = mesh.extents
    if extents.max() > MAX_MESH_EXTENT:
        raise BadInput(path, f"mesh is {' x '.join(f'{e:g}' for e in extents)} units across; meshes are read in"
                             f" metres and an object larger than {MAX_MESH_EXTENT:g} m is not pushed: is it in"
                             " millimetres? (scale it by 0.001)")
    if require_watertight and not mesh.is_watertight:
        raise BadInput(path, "mesh is not watertight (it has holes or open edges)")
    if require_watertight and mesh.volume <= 0:
        mesh.invert()
    return mesh


def _read_initial_pose(path: Path) -> np.ndarray:
    """The first pose of object.txt, and nothing after it (the predictor contract)."""
    try:
        with path.open() as f:
            for line in f:
                line = line.split("#", 1)[0].strip()
                if line:
                    break
            else:
                raise BadInput(path, "no poses")
    except FileNotFoundError:
        raise BadInput(path, "no such file (the initial object pose is needed)") from None
    except UnicodeDecodeError:
        raise BadInput(path, "cannot read: not a text file") from None
    except OSError as exc:
        raise BadInput(path, f"cannot read: {exc.strerror or exc}") from None
    fields = line.split()
    try:
        values = np.array([float(v) for v in fields])
    except ValueError:
        raise BadInput(path, "line 1: not a number") from None
    if len(values) != 8:
        raise BadInput(path, f"line 1: expected 8 numbers, got {len(values)}")
    if not np.all(np.isfinite(values)) or np.linalg.norm(values[4:]) < 1e-9:
        raise BadInput(path, "line 1: NaN, infinite value or zero quaternion")
    return transform_from_pq(values[1:4], values[4:] / np.linalg.norm(values[4:]))


def read_joints(path: Path, n: int) -> np.ndarray:
    """joints.txt: ``t q1 ... qJ`` per line."""
    try:
        data = np.loadtxt(path, comments="#", ndmin=2)
    except ValueError as exc:
        raise BadInput(path, f"not a table of numbers: {exc}") from None
    if data.shape[0] != n:
        raise BadInput(path, f"expected {n} lines (steps + 1), got {data.shape[0]}")
    if not np.all(np.isfinite(data)):
        raise BadInput(path, "NaN or infinite value")
    return data[:, 1:]


def load_trial(path: str | os.PathLike) -> Trial:
    """Read and validate a trial directory.

    Args:
        path: the trial directory.

    Returns:
        The trial, without its ground truth beyond the initial pose.

    Raises:
        BadInput: anything missing or malformed, naming the file.
    """
    path = Path(path)
    if not path.is_dir():
        raise BadInput(path, "no such trial directory")
    meta = _read_meta(path / "meta.json")
    where = path / "meta.json"
    n = meta["steps"] + 1
    t, T_world_finger = read_tum(path / "finger.txt")
    if len(T_world_finger) != n:
        raise BadInput(path / "finger.txt", f"expected {n} poses (steps + 1), got {len(T_world_finger)}")
    if np.any(np.diff(t) <= 0):
        raise BadInput(path / "finger.txt", "time stamps must increase")
    steps_dt = np.diff(t)
    if np.any(np.abs(steps_dt - meta["dt"]) > TIME_TOLERANCE):
        k = int(np.argmax(np.abs(steps_dt - meta["dt"]) > TIME_TOLERANCE))
        raise BadInput(path / "finger.txt", f"time stamps {k} and {k + 1} are {steps_dt[k]:.9g} s apart, but"
                                            f" meta.json's dt is {meta['dt']:.9g} s")
    finger = FingerGeometry.from_meta(meta["finger"], where) if isinstance(meta["finger"], dict) else None
    if finger is None:
        raise BadInput(where, "finger must be an object")
    mesh = load_mesh(path / meta["object"]["mesh"])
    camera = video = None
    if "video" in meta:
        video = path / meta["video"]
        if not video.is_file():
            raise BadInput(video, "no such video file (named in meta.json)")
        if "camera" not in meta:
            raise BadInput(where, "a trial with video needs a camera")
    if "camera" in meta:
        if not isinstance(meta["camera"], dict):
            raise BadInput(where, "camera must be an object")
        camera = Camera.from_meta(meta["camera"], where)
    joints = read_joints(path / "joints.txt", n) if (path / "joints.txt").exists() else None
    T_world_object = _read_initial_pose(path / "object.txt")
    _warn_start(path / "object.txt", mesh, T_world_object, T_world_finger[0], finger)
    return Trial(path=path, meta=meta, t=t, T_world_finger=T_world_finger,
                 T_world_object_initial=T_world_object, mesh=mesh, finger=finger,
                 camera=camera, video=video, joints=joints)


def _warn_start(where: Path, mesh: trimesh.Trimesh, T_world_object: np.ndarray, T_world_finger: np.ndarray,
                finger: FingerGeometry) -> None:
    """Warn (:class:`~predictors.errors.InputWarning`) when the initial object pose is physically odd: the
    object starts well below the table top (z = 0) or with the finger's centre inside it."""
    p_world = mesh.vertices @ T_world_object[:3, :3].T + T_world_object[:3, 3]
    depth = -float(p_world[:, 2].min())
    if depth > START_TOLERANCE:
        warnings.warn(f"{where}: line 1: the object starts {1000 * depth:.1f} mm below the table top (z = 0)",
                      InputWarning, stacklevel=3)
    p_object = np.linalg.solve(T_world_object, T_world_finger[:, 3])[:3]
    inside = float(trimesh.proximity.signed_distance(mesh, p_object[None])[0])
    if inside > START_TOLERANCE:
        warnings.warn(f"{where}: line 1: the finger's centre starts {1000 * inside:.1f} mm inside the object",
                      InputWarning, stacklevel=3)


def trial_dirs(set_path: str | os.PathLike) -> list[Path]:
    """The trial directories of a set (or the trial itself when given one), sorted by name.

    Raises:
        BadInput: no such directory, or no trials in it.
    """
    set_path = Path(set_path)
    if not set_path.is_dir():
        raise BadInput(set_path, "no such directory")
    if (set_path / "meta.json").exists():
        return [set_path]
    found = sorted(p for p in set_path.iterdir() if p.is_dir() and not p.name.startswith(".")
                   and (p / "meta.json").exists())
    if not found:
        raise BadInput(set_path, "holds no trials (no subdirectory with a meta.json)")
    return found


def write_trial_files(directory: str | os.PathLike, *, meta: dict[str, Any], t: np.ndarray,
                      T_world_finger: np.ndarray, T_world_object: np.ndarray | None,
                      mesh: trimesh.Trimesh, joints: np.ndarray | None = None,
                      t_object: np.ndarray | None = None) -> None:
    """Write a trial's files into ``directory`` (which the caller renames into place when complete).

    Args:
        directory: an existing, empty directory.
        meta: meta.json; ``format`` is filled in.
        t: array, shape (T+1,).
        T_world_finger: array, shape (T+1, 4, 4).
        T_world_object: array, shape (T+1, 4, 4), or (K, 4, 4) at the times ``t_object`` of the steps
            meta's ``ground_truth_steps`` lists; None when there is no ground truth.
        mesh: the object's mesh in its own frame.
        joints: array, shape (T+1, J), or None.
        t_object: array, shape (K,), the times of ``T_world_object``; None: ``t``.
    """
    directory = Path(directory)
    meta = {"format": FORMAT, **meta}
    meta.setdefault("object", {})["mesh"] = meta["object"].get("mesh", "object.obj")
    mesh.export(directory / meta["object"]["mesh"])
    atomic_write_text(directory / "finger.txt", format_tum(t, T_world_finger, header="t x y z qx qy qz qw"))
    if T_world_object is not None:
        atomic_write_text(directory / "object.txt", format_tum(t if t_object is None else t_object, T_world_object,
                                                               header="t x y z qx qy qz qw"))
    if joints is not None:
        rows = np.column_stack([t, joints])
        body = "\n".join(" ".join(f"{v:.9g}" for v in row) for row in rows)
        atomic_write_text(directory / "joints.txt", "# t " + " ".join(f"q{i + 1}" for i in range(joints.shape[1]))
                          + "\n" + body + "\n")
    atomic_write_json(directory / "meta.json", meta)

