"""Real planar pushing logs (MIT push dataset, Omnipush) turned into trials (docs/design.md, the trial format;
docs/import.md).

Both datasets log a pusher and an object on a table as planar rows ``[t, x, y, yaw]`` (seconds since the
epoch, metres, radians) at their own rates. A trial needs 3-D poses on one clock at one rate, so each log is
resampled onto the times where *both* have data: positions linearly interpolated, rotations slerped. The
object lies on the table (world z = 0 is the table top), so its frame sits at the height that puts the mesh's
bottom on z = 0 — half the thickness for the dataset's centred prisms. The pusher is a vertical cylindrical
probe whose frame origin is on its axis at the object's mid-height (its length is the object's height), the
one height at which the whole probe–object contact is covered without the probe reaching below the table.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation, Slerp

from predictors.io import atomic_directory
from predictors.errors import BadInput
from predictors.io import read_json
from predictors.se3 import transform_from_rotation_translation
from predictors.formats.trial import FingerGeometry, load_mesh, write_trial_files

#: The MIT push dataset's objects are all 12.7 mm (1/2 inch) thick.
MITPUSH_THICKNESS = 0.0127
#: Radius of the MIT push dataset's vertical cylindrical probe, metres.
MITPUSH_PROBE_RADIUS = 0.004745
#: Stainless steel (the dataset's objects), kg/m^3: only to give meta.json a mass estimate.
STEEL_DENSITY = 8000.0
#: The shapes' outlines (object frame, metres), from the dataset's own get_shape.m.
#: Rectangles: extents (x, y), centred.
RECTANGLES = {"rect1": (0.09, 0.09), "rect2": (0.08991, 0.11258), "rect3": (0.13501, 0.08994)}
#: Right triangles: legs (x, y); the right-angle corner is at (TRIANGLE_CORNER, TRIANGLE_CORNER) and the
#: legs run towards -x and -y from it, so the frame's origin is not the centroid.
TRIANGLES = {"tri1": (0.12590, 0.12587), "tri2": (0.15100, 0.12587), "tri3": (0.1765, 0.12561)}
TRIANGLE_CORNER = 0.045
#: Ellipses: semi-axes (x, y), centred.
ELLIPSES = {"ellip1": (0.0525, 0.0525), "ellip2": (0.0525, 0.065445), "ellip3": (0.0525, 0.0785)}
#: Corners of the polygon that stands for an ellipse: it lies within a(1 - cos(pi/128)) = 0.016 mm of
#: the ellipse (a = 0.0525 m), well under Bullet's 0.1 mm collision margin and the logs' 0.5 mm noise.
ELLIPSE_CORNERS = 128
#: Hexagon circumradius, metres (0.121 across corners, 0.105 across flats); a corner on +x.
HEX_CIRCUMRADIUS = 0.0605
#: Shapes of the MIT push dataset whose outline we do not have: they need ``--mesh``.
MESH_ONLY_SHAPES = ("butter",)
SHAPES = (*RECTANGLES, *TRIANGLES, *ELLIPSES, "hex")

LOG_KEYS = ("object_pose", "tip_pose")


@dataclass
class PlanarPush:
    """One push log after cleaning: rows ``[t, x, y, yaw]`` sorted by time, no repeated time stamps.

    Attributes:
        object_pose: array, shape (N, 4).
        tip_pose: array, shape (M, 4).
        ft_wrench: array, shape (K, 4) ``[t, fx, fy, torque]``, or None when the log has none.
    """

    object_pose: np.ndarray
    tip_pose: np.ndarray
    ft_wrench: np.ndarray | None = None


def prism_from_outline(xy: np.ndarray, thickness: float) -> trimesh.Trimesh:
    """A watertight prism of a convex outline, centred on z = 0.

    Args:
        xy: array, shape (N, 2), the outline's corners (any order; the convex hull is taken).
        thickness: metres, along z.
    """
    xy = np.asarray(xy, dtype=float)
    corners = np.vstack([np.column_stack([xy, np.full(len(xy), -thickness / 2)]),
                         np.column_stack([xy, np.full(len(xy), thickness / 2)])])
    mesh = trimesh.convex.convex_hull(corners)
    assert mesh.is_watertight and mesh.volume > 0
    return mesh


def _unknown_shape(name: str) -> BadInput:
    if name in MESH_ONLY_SHAPES:
        return BadInput("shape", f"{name!r} has no built-in mesh; give its outline as a mesh file instead")
    return BadInput("shape", f"unknown shape {name!r}; built in: {', '.join(SHAPES)} "
                             f"(others as a mesh: {', '.join(MESH_ONLY_SHAPES)})")


def shape_outline(name: str) -> np.ndarray:
    """The footprint of one of the MIT push dataset's shapes: its corners counter-clockwise, in the frame
    its poses are logged in.

    Returns:
        array, shape (N, 2), metres.

    Raises:
        BadInput: an unknown shape, or one whose outline needs a mesh file.
    """
    if name in RECTANGLES:
        a, b = RECTANGLES[name]
        return np.array([[a / 2, -b / 2], [a / 2, b / 2], [-a / 2, b / 2], [-a / 2, -b / 2]])
    if name in TRIANGLES:
        lx, ly = TRIANGLES[name]
        d = TRIANGLE_CORNER
        return np.array([[d, d], [d - lx, d], [d, d - ly]])
    if name in ELLIPSES:
        a, b = ELLIPSES[name]
        angle = 2 * np.pi * np.arange(ELLIPSE_CORNERS) / ELLIPSE_CORNERS
        return np.column_stack([a * np.cos(angle), b * np.sin(angle)])
    if name == "hex":
        angle = np.arange(6) * np.pi / 3
        return HEX_CIRCUMRADIUS * np.column_stack([np.cos(angle), np.sin(angle)])
    raise _unknown_shape(name)


def shape_mesh(name: str) -> trimesh.Trimesh:
    """The built-in mesh of one of the MIT push dataset's shapes, in the frame its poses are logged in.

    The frame is the shape's origin (:func:`shape_outline`) at mid-thickness. The hexagon has a corner on
    +x (so its flats face ±y, ±60° from it): with this orientation the sample push's probe rests on a flat
    face, 0.0524 m + the probe radius from the centre, while it pushes.

    Raises:
        BadInput: an unknown shape, or one whose outline needs a mesh file.
    """
    if name in RECTANGLES:
        return trimesh.creation.box(extents=(*RECTANGLES[name], MITPUSH_THICKNESS))
    return prism_from_outline(shape_outline(name), MITPUSH_THICKNESS)


def outline_distance(xy: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance from points to a closed outline (negative inside) and the outward unit normal there.

    Args:
        xy: array, shape (N, 2), the outline's corners in order (a simple polygon).
        p: array, shape (M, 2), points in the same frame.

    Returns:
        distance: array, shape (M,). normal: array, shape (M, 2), pointing from the outline's nearest
        point outwards (away from the inside), whether the point is inside or out.
    """
    xy, p = np.asarray(xy, dtype=float), np.atleast_2d(np.asarray(p, dtype=float))
    a, ab = xy, np.roll(xy, -1, axis=0) - xy
    s = np.clip(np.einsum("mnk,nk->mn", p[:, None] - a, ab) / np.einsum("nk,nk->n", ab, ab), 0.0, 1.0)
    closest = a + s[..., None] * ab  # (M, N, 2)
    gap = np.linalg.norm(p[:, None] - closest, axis=-1)
    nearest = gap.argmin(axis=1)
    c = closest[np.arange(len(p)), nearest]
    # even-odd rule along +x: which side of the outline a point is on
    y0, y1 = a[:, 1], np.roll(a[:, 1], -1)
    crosses = (y0 > p[:, 1:2]) != (y1 > p[:, 1:2])
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[:, 0] + (p[:, 1:2] - y0) * ab[:, 0] / (y1 - y0)
    inside = (crosses & (x_cross > p[:, 0:1])).sum(axis=1) % 2 == 1
    distance = gap[np.arange(len(p)), nearest]
    away = p - c
    normal = np.where(inside[:, None], -away, away) / np.maximum(distance, 1e-15)[:, None]
    return np.where(inside, -distance, distance), normal


def _clean_rows(value: Any, where: str | os.PathLike, key: str) -> np.ndarray:
    """Validate one ``[t, ...]`` table; sort it by time and keep the first of repeated time stamps."""
    try:
        rows = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise BadInput(where, f"{key} is not a table of numbers") from None
    if rows.ndim != 2 or rows.shape[1] != 4:
        raise BadInput(where, f"{key} must have rows [t, x, y, yaw] (4 columns), got shape {rows.shape}")
    if not np.all(np.isfinite(rows)):
        raise BadInput(where, f"{key} holds NaN or infinite values")
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    rows = rows[np.concatenate([[True], np.diff(rows[:, 0]) > 0])]
    if len(rows) < 2:
        raise BadInput(where, f"{key} needs at least 2 rows with distinct time stamps, got {len(rows)}")
    return rows


def read_planar_push(path: str | os.PathLike) -> PlanarPush:
    """Read one push log: a JSON object or an HDF5 file with ``object_pose``, ``tip_pose`` and, optionally,
    ``ft_wrench`` (tables with rows ``[t, x, y, yaw]`` / ``[t, fx, fy, torque]``).

    Raises:
        BadInput: the file is missing, unreadable, lacks a key, or a table is malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInput(path, "no such file")
    suffix = path.suffix.lower()
    tables: dict[str, Any] = {}
    if suffix == ".json":
        data = read_json(path)
        if not isinstance(data, dict):
            raise BadInput(path, "must hold a JSON object with object_pose and tip_pose")
        tables = {key: data[key] for key in (*LOG_KEYS, "ft_wrench") if key in data}
    elif suffix in (".h5", ".hdf5"):
        import h5py

        try:
            with h5py.File(path, "r") as f:
                for key in (*LOG_KEYS, "ft_wrench"):
                    if key in f:
                        if not isinstance(f[key], h5py.Dataset):
                            raise BadInput(path, f"{key} is a group, not a table")
                        tables[key] = f[key][()]
        except OSError as exc:
            raise BadInput(path, f"not a readable HDF5 file: {exc}") from None
    else:
        raise BadInput(path, f"expected a .json or .h5 file, got {suffix or 'no suffix'!r}")
    for key in LOG_KEYS:
        if key not in tables:
            raise BadInput(path, f"has no {key!r} (a table of rows [t, x, y, yaw])")
    wrench = _clean_rows(tables["ft_wrench"], path, "ft_wrench") if "ft_wrench" in tables else None
    return PlanarPush(object_pose=_clean_rows(tables["object_pose"], path, "object_pose"),
                      tip_pose=_clean_rows(tables["tip_pose"], path, "tip_pose"), ft_wrench=wrench)


def common_times(push: PlanarPush, rate: float, *, where: str | os.PathLike) -> tuple[float, np.ndarray]:
    """Sample times at ``rate`` Hz from the start of the span where both logs have data.

    Returns:
        start: the span's start, in the logs' clock (seconds since the epoch).
        t: array, shape (T+1,), seconds from ``start``, T ≥ 1.

    Raises:
        BadInput: the logs do not overlap in time, or overlap for less than one step.
    """
    if not (np.isfinite(rate) and rate > 0):
        raise BadInput("rate", f"must be a positive number of Hz, got {rate}")
    start = max(push.object_pose[0, 0], push.tip_pose[0, 0])
    end = min(push.object_pose[-1, 0], push.tip_pose[-1, 0])
    if end <= start:
        raise BadInput(where, f"object_pose ({push.object_pose[0, 0]:.3f}..{push.object_pose[-1, 0]:.3f} s) and "
                              f"tip_pose ({push.tip_pose[0, 0]:.3f}..{push.tip_pose[-1, 0]:.3f} s) do not overlap in time")
    steps = int(np.floor((end - start) * rate + 1e-9))
    if steps < 1:
        raise BadInput(where, f"the logs overlap for {end - start:.4f} s, less than one step at {rate:g} Hz")
    return float(start), np.arange(steps + 1) / rate


def poses_from_planar(rows: np.ndarray, t: np.ndarray, *, z: float) -> np.ndarray:
    """Resample planar poses at times ``t`` as 3-D poses at height ``z`` with yaw about the world's z.

    Positions are interpolated linearly, rotations slerped (scipy's :class:`Slerp`), both between the
    two rows around each time.

    Args:
        rows: array, shape (N, 4), ``[t, x, y, yaw]`` sorted by strictly increasing t.
        t: array, shape (M,), within ``rows``' time span.
        z: metres.

    Returns:
        array, shape (M, 4, 4).
    """
    p = np.column_stack([np.interp(t, rows[:, 0], rows[:, 1]), np.interp(t, rows[:, 0], rows[:, 2]),
                         np.full(len(t), z)])
    R = Slerp(rows[:, 0], Rotation.from_euler("z", rows[:, 3:4]))(t).as_matrix()
    return transform_from_rotation_translation(R, p)


def import_push(push: PlanarPush, mesh: trimesh.Trimesh, out: str | os.PathLike, *, rate: float,
                dataset: str, object_name: str, source: str | os.PathLike,
                probe_radius: float = MITPUSH_PROBE_RADIUS, mass: float | None = None) -> Path:
    """Write one push log as a trial directory, atomically.

    Args:
        push: the cleaned log.
        mesh: the object's watertight mesh in the frame its poses are logged in (x, y) — its height above
            the table is chosen so that its lowest point rests on z = 0.
        out: the trial directory (replaced only once the new one is complete).
        rate: Hz.
        dataset: ``"mitpush"`` or ``"omnipush"``, recorded in meta.json.
        object_name: recorded in meta.json.
        source: the log file, recorded in meta.json.
        probe_radius: the probe's radius, metres.
        mass: kg; None estimates it for steel (the MIT push dataset's material) from the mesh's volume.

    Returns:
        The trial directory.
    """
    if not (np.isfinite(probe_radius) and probe_radius > 0):
        raise BadInput("probe_radius", f"must be a positive number of metres, got {probe_radius}")
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise BadInput("mass", f"must be a positive number of kg, got {mass}")
    where = Path(source)
    start, t = common_times(push, rate, where=where)
    z_min, z_max = float(mesh.bounds[0, 2]), float(mesh.bounds[1, 2])
    height = z_max - z_min
    z_object = -z_min  # the mesh's bottom on the table
    z_finger = z_object + (z_min + z_max) / 2  # the object's mid-height
    # on a clock starting at the trial's first sample: epoch seconds (~1.5e9) would cost precision
    shift = np.array([start, 0.0, 0.0, 0.0])
    T_world_object = poses_from_planar(push.object_pose - shift, t, z=z_object)
    T_world_finger = poses_from_planar(push.tip_pose - shift, t, z=z_finger)
    finger = FingerGeometry(shape="cylinder", radius=float(probe_radius), length=height)
    estimated = mass is None
    if estimated:
        mass = float(mesh.volume) * STEEL_DENSITY
    meta = {
        "dt": 1.0 / rate, "steps": len(t) - 1, "world": "imported",
        "object": {"name": object_name, "mesh": "object.obj", "mass": float(mass),
                   "mass_source": "volume x 8000 kg/m^3 (steel), an estimate" if estimated else "given"},
        "finger": finger.to_meta(),
        "source": {"dataset": dataset, "file": Path(source).name, "t0_epoch_s": start,
                   "rate_hz": float(rate),
                   "finger_frame": "on the probe's axis at the object's mid-height; the cylinder spans the "
                                   "object's height"},
    }
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInput(out, "exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not is_imported_trial(out):
        raise BadInput(out, "holds something other than a trial written by pushtrack import; refusing to replace"
                            " it (give a new directory)")
    try:
        with atomic_directory(out) as tmp:
            write_trial_files(tmp, meta=meta, t=t, T_world_finger=T_world_finger,
                              T_world_object=T_world_object, mesh=mesh)
    except OSError as exc:  # unwritable or missing parent, full disk: nothing is left behind either way
        raise BadInput(out, f"cannot write there: {exc.strerror or exc}") from None
    return out


def is_imported_trial(path: Path) -> bool:
    """Whether ``path`` is a trial that an import wrote (which a new import of it may replace)."""
    try:
        meta = json.loads((path / "meta.json").read_text())
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(meta, dict) and meta.get("world") == "imported"


def mesh_for(shape: str | None, mesh_path: str | os.PathLike | None) -> tuple[trimesh.Trimesh, str]:
    """The object's mesh and name from a built-in shape's name or a mesh file (exactly one of them)."""
    if (shape is None) == (mesh_path is None):
        raise BadInput("shape", "give exactly one of a built-in shape and a mesh")
    if shape is not None:
        return shape_mesh(shape), shape
    return load_mesh(mesh_path), Path(mesh_path).stem
