"""Zhou et al.'s evaluation logs of the real MIT push dataset (IJRR 2018) turned into a set of trials.

Each .mat file holds, for one (surface, shape), the pushes ``record_all``: the object's planar pose
``[x, y, yaw]`` at the start and at the end of a straight push, the probe's centre at both ends (it moved
on the straight line between them at ``vel`` mm/s), and the quadratic limit-surface model's prediction of
the final pose (``final_pose_sim``, made with the probe friction ``record_ls_training.mu_best`` fitted on
other pushes of the same file). Nothing in between is logged, so a trial knows the object's pose at its
first and last step only: meta.json's ``ground_truth_steps`` is ``[0, T]`` and object.txt holds those two
lines. The limit-surface prediction is kept in meta.json as ``baselines.limit_surface``: ``final_pose``
``[x, y, z, qx, qy, qz, qw]`` at step ``step`` (= T) and the log's own row ``final_pose_xyyaw``
(docs/import.md).

About half of the pushes start with the probe 0.5-2 mm *inside* the object's outline (motion capture and
calibration error; no rigid probe can be there). The importer moves such a probe's whole path out along the
outline's normal at the nearest point until it just touches (``penetration="shift"``): the contact point
on the outline, the path's direction and its length are kept, the logged poses are untouched. A probe that
starts outside is left where it is. ``penetration="keep"`` writes the logged path as it is.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from predictors.datasets import (MITPUSH_THICKNESS, SHAPES, STEEL_DENSITY, is_imported_trial, outline_distance,
                                 shape_mesh, shape_outline)
from predictors.errors import BadInput
from predictors.formats.trial import FingerGeometry, write_trial_files
from predictors.io import atomic_directory
from predictors.se3 import pq_from_transform, transform_from_rotation_translation

#: The probe's radius under which ``final_pose_sim`` re-simulates to 0.06 mm (the MIT dataset's 4.745 mm
#: rounded as the logs' model used it).
ZHOU_PROBE_RADIUS = 0.00475
KEYS = ("record_all", "record_ls_training", "shape_id", "surface_type", "vel")
PUSH_FIELDS = ("init_pose_gt", "final_pose_gt", "final_pose_sim", "init_tip_pt", "final_tip_pt")
PENETRATION = ("shift", "keep")


@dataclass
class ZhouLog:
    """One evaluation log, checked.

    Attributes:
        path: the .mat file.
        shape: the MIT push dataset's shape name (rect1, tri1, ellip1, hex, ...).
        surface: ``abs``, ``plywood``, ...
        speed: the probe's speed, m/s.
        mu: the log's nominal probe-object friction.
        mu_best: the probe-object friction the limit-surface prediction used (fitted on training pushes
            that are not in ``record_all``).
        ls_type: the limit surface's kind (``quadratic``).
        init_pose, final_pose, final_pose_sim: arrays, shape (N, 3), ``[x, y, yaw]``, m and rad.
        init_tip, final_tip: arrays, shape (N, 2), the probe's centre, m.
        summary: the log's own means (``avg_diff_disp`` etc.), when it has them.
    """

    path: Path
    shape: str
    surface: str
    speed: float
    mu: float | None
    mu_best: float
    ls_type: str
    init_pose: np.ndarray
    final_pose: np.ndarray
    final_pose_sim: np.ndarray
    init_tip: np.ndarray
    final_tip: np.ndarray
    summary: dict[str, float]

    def __len__(self) -> int:
        return len(self.init_pose)


def _string(value: Any, where: Path, key: str) -> str:
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.item()
    if not isinstance(value, str):
        raise BadInput(where, f"{key} must be a string, got {type(value).__name__}")
    return value.strip()


def _number(value: Any, where: Path, key: str) -> float:
    try:
        number = float(np.asarray(value, dtype=float).item())
    except (TypeError, ValueError):
        raise BadInput(where, f"{key} must be one number") from None
    if not math.isfinite(number):
        raise BadInput(where, f"{key} is NaN or infinite")
    return number


def _records(value: Any) -> list:
    """``record_all`` as a list of structs (scipy squeezes a one-push array to the struct itself)."""
    if isinstance(value, np.ndarray):
        return list(value.ravel())
    return [value]


def read_zhou_log(path: str | os.PathLike) -> ZhouLog:
    """Read one of Zhou et al.'s evaluation logs (``scipy.io.loadmat``; never pickles).

    Raises:
        BadInput: the file is missing, is not a MATLAB file scipy reads (v7.3/HDF5 ones are not), lacks a key
            or a push's field, names a shape without a built-in outline, or holds malformed numbers.
    """
    import scipy.io

    path = Path(path)
    if not path.is_file():
        raise BadInput(path, "no such file")
    try:
        data = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except NotImplementedError:
        raise BadInput(path, "a MATLAB v7.3 (HDF5) file; save it with -v7 to import it") from None
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError ... for what is not a .mat
        raise BadInput(path, f"not a MATLAB .mat file scipy can read ({type(exc).__name__})") from None
    for key in KEYS:
        if key not in data:
            raise BadInput(path, f"has no {key!r} (not one of Zhou et al.'s evaluation logs?)")
    shape = _string(data["shape_id"], path, "shape_id")
    if shape not in SHAPES:
        raise BadInput(path, f"shape_id {shape!r} has no built-in outline; known: {', '.join(SHAPES)}")
    speed = _number(data["vel"], path, "vel") / 1000.0
    if speed <= 0:
        raise BadInput(path, f"vel must be a positive speed in mm/s, got {speed * 1000:g}")
    training = data["record_ls_training"]
    if not hasattr(training, "mu_best"):
        raise BadInput(path, "record_ls_training has no 'mu_best' (the limit surface's probe friction)")
    mu_best = _number(training.mu_best, path, "record_ls_training.mu_best")
    records = _records(data["record_all"])
    if not records:
        raise BadInput(path, "record_all holds no pushes")
    columns: dict[str, list[np.ndarray]] = {name: [] for name in PUSH_FIELDS}
    for i, record in enumerate(records):
        for name in PUSH_FIELDS:
            if not hasattr(record, name):
                raise BadInput(path, f"record_all[{i}] has no {name!r}")
            size = 2 if name.endswith("tip_pt") else 3
            try:
                value = np.asarray(getattr(record, name), dtype=float).ravel()
            except (TypeError, ValueError):
                raise BadInput(path, f"record_all[{i}].{name} is not numbers") from None
            if value.shape != (size,) or not np.all(np.isfinite(value)):
                raise BadInput(path, f"record_all[{i}].{name} must be {size} finite numbers, got {value.tolist()}")
            columns[name].append(value)
    arrays = {name: np.array(rows) for name, rows in columns.items()}
    length = np.linalg.norm(arrays["final_tip_pt"] - arrays["init_tip_pt"], axis=1)
    if np.any(length <= 0):
        raise BadInput(path, f"record_all[{int(np.argmin(length))}]: the probe does not move")
    summary = {key: _number(data[key], path, key) for key in
               ("avg_diff_disp", "avg_diff_angle", "avg_disp_change_norm_gt", "avg_angle_change_gt") if key in data}
    mu = _number(data["mu"], path, "mu") if "mu" in data else None
    ls_type = _string(data["ls_type"], path, "ls_type") if "ls_type" in data else "unknown"
    return ZhouLog(path=path, shape=shape, surface=_string(data["surface_type"], path, "surface_type"), speed=speed,
                   mu=mu, mu_best=mu_best, ls_type=ls_type, init_pose=arrays["init_pose_gt"],
                   final_pose=arrays["final_pose_gt"], final_pose_sim=arrays["final_pose_sim"],
                   init_tip=arrays["init_tip_pt"], final_tip=arrays["final_tip_pt"], summary=summary)


def planar_pose(xyyaw: np.ndarray, *, z: float) -> np.ndarray:
    """``[x, y, yaw]`` rows as 3-D poses at height ``z``, yaw counter-clockwise about +z.

    Args:
        xyyaw: array, shape (..., 3).

    Returns:
        array, shape (..., 4, 4).
    """
    xyyaw = np.asarray(xyyaw, dtype=float)
    c, s = np.cos(xyyaw[..., 2]), np.sin(xyyaw[..., 2])
    R = np.zeros((*xyyaw.shape[:-1], 3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    p = np.concatenate([xyyaw[..., :2], np.full((*xyyaw.shape[:-1], 1), z)], axis=-1)
    return transform_from_rotation_translation(R, p)


def initial_gap(log: ZhouLog, *, probe_radius: float = ZHOU_PROBE_RADIUS) -> tuple[np.ndarray, np.ndarray]:
    """How far each push's probe starts from the object's outline, and the outline's normal there.

    Returns:
        gap: array, shape (N,), metres from the probe's surface to the outline, negative when it starts inside.
        normal: array, shape (N, 2), the outward normal at the outline's nearest point, in the world frame.
    """
    x, y, yaw = log.init_pose.T
    c, s = np.cos(yaw), np.sin(yaw)
    d = log.init_tip - log.init_pose[:, :2]
    p_object = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    distance, n_object = outline_distance(shape_outline(log.shape), p_object)
    normal = np.column_stack([c * n_object[:, 0] - s * n_object[:, 1], s * n_object[:, 0] + c * n_object[:, 1]])
    return distance - probe_radius, normal


def push_times(length: float, speed: float, rate: float) -> np.ndarray:
    """Sample times of a push of ``length`` m at ``speed`` m/s: every 1/rate s until the probe has arrived.

    The last sample is the first at or after the arrival (the probe rests there for the rest of that step),
    so the trial's last pose is the logged final one and dt stays 1/rate.

    Returns:
        array, shape (T+1,), seconds from 0, T ≥ 1.
    """
    steps = max(1, math.ceil(length / speed * rate - 1e-9))
    return np.arange(steps + 1) / rate


def import_zhou(log: ZhouLog, out: str | os.PathLike, *, rate: float = 15.0, penetration: str = "shift",
                probe_radius: float = ZHOU_PROBE_RADIUS) -> list[Path]:
    """Write every push of a log as a trial of one set, ``out/push_0000`` ..., atomically (the whole set).

    Args:
        log: the log.
        out: the set's directory (replaced only once the new one is complete).
        rate: Hz; dt = 1/rate.
        penetration: ``shift`` moves a probe that starts inside the outline out along its normal until it
            just touches; ``keep`` writes the logged path.
        probe_radius: metres.

    Returns:
        The trial directories, in the order of ``record_all``.
    """
    if not (math.isfinite(rate) and rate > 0):
        raise BadInput("rate", f"must be a positive number of Hz, got {rate}")
    if penetration not in PENETRATION:
        raise BadInput("penetration", f"must be one of {', '.join(PENETRATION)}, got {penetration!r}")
    mesh = shape_mesh(log.shape)
    z = MITPUSH_THICKNESS / 2  # the mesh is centred on its mid-plane: this rests it on the table
    finger = FingerGeometry(shape="cylinder", radius=float(probe_radius), length=MITPUSH_THICKNESS)
    mass = float(mesh.volume) * STEEL_DENSITY
    gap, normal = initial_gap(log, probe_radius=probe_radius)
    shift = np.where((gap < 0)[:, None] & (penetration == "shift"), -gap[:, None] * normal, 0.0)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInput(out, "exists and is not a directory")
    if out.is_dir() and not all(p.name.startswith(".") or is_imported_trial(p) for p in out.iterdir()):
        raise BadInput(out, "holds something other than trials written by pushtrack import; refusing to replace it"
                            " (give a new directory)")
    names = [f"push_{i:04d}" for i in range(len(log))]
    try:
        with atomic_directory(out) as tmp:
            for i, name in enumerate(names):
                start, end = log.init_tip[i] + shift[i], log.final_tip[i] + shift[i]
                length = float(np.linalg.norm(end - start))
                t = push_times(length, log.speed, rate)
                travelled = np.minimum(t * log.speed, length) / length
                p_finger = np.column_stack([start + travelled[:, None] * (end - start), np.full(len(t), z)])
                T_world_finger = np.repeat(np.eye(4)[None], len(t), axis=0)
                T_world_finger[:, :3, 3] = p_finger
                T_world_object = planar_pose(np.array([log.init_pose[i], log.final_pose[i]]), z=z)
                steps = len(t) - 1
                T_sim = planar_pose(log.final_pose_sim[i], z=z)
                meta = {
                    "dt": 1.0 / rate, "steps": steps, "world": "imported",
                    "object": {"name": log.shape, "mesh": "object.obj", "mass": mass,
                               "mass_source": "volume x 8000 kg/m^3 (steel), an estimate"},
                    "finger": finger.to_meta(),
                    "ground_truth_steps": [0, steps],
                    "friction": {"probe": log.mu_best,
                                 "probe_source": "the log's record_ls_training.mu_best (fitted on training pushes"
                                                 " not in this set), as the limit-surface prediction used"},
                    "baselines": {"limit_surface": {
                        "model": f"Zhou et al. 2018, {log.ls_type} limit surface (the log's final_pose_sim)",
                        "step": steps, "final_pose_xyyaw": log.final_pose_sim[i].tolist(),
                        "final_pose": [float(v) for v in np.concatenate(pq_from_transform(T_sim))]}},
                    "source": {"dataset": "zhou", "file": log.path.name, "push": i, "surface": log.surface,
                               "shape": log.shape, "probe_speed_m_s": log.speed, "push_length_m": length,
                               "push_seconds": length / log.speed, "mu": log.mu, "mu_best": log.mu_best,
                               "init_tip_pt": log.init_tip[i].tolist(), "final_tip_pt": log.final_tip[i].tolist(),
                               "initial_gap_m": float(gap[i]), "penetration": penetration,
                               "probe_shift_m": shift[i].tolist(),
                               "finger_frame": "on the probe's axis at the object's mid-height; the cylinder"
                                               " spans the object's height"},
                }
                directory = tmp / name
                directory.mkdir()
                write_trial_files(directory, meta=meta, t=t, T_world_finger=T_world_finger,
                                  T_world_object=T_world_object, t_object=t[[0, -1]], mesh=mesh)
    except OSError as exc:
        raise BadInput(out, f"cannot write there: {exc.strerror or exc}") from None
    return [out / name for name in names]
