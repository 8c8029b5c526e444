"""The minimum-energy (Boltzmann) expert of section III: eq. 12-19.

The object is a set of N particles drawn once in its own frame and rigidly attached to it. A candidate
motion ``q`` (array, shape (6,): translation, rotation vector) is a rigid motion in the inertial (world)
frame about the particles' current centroid c: a particle v moves to ``q v = R(q) (v - c) + c + t(q)``.
Its work is E(q) = E_a + E_g + E_f + E_r (eq. 13) and its density is p(q) ∝ exp(−E(q)/kT) (eq. 18).

Normalisation (see configs/predictors/physics.yaml): E_a and E_g are averaged over the N particles, as the
authors' early code did; E_f is averaged over the particles in contact with the table; E_r is a plain sum
over the penetrating particles (a constraint should not weaken as N grows). So, against the paper's sums:
divide eq. 14 and 15 by N and eq. 16 by |V_f|.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from configs import config_path
from predictors.errors import BadInput
from predictors.finger_contact import FingerContact, finger_contact_energy
from predictors.geometry import inside_mesh, points_on_surface
from predictors.trial import FingerGeometry
from predictors.yamlfile import dataclass_from_mapping, read_yaml_mapping


# -- configuration -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DEConfig:
    """Differential evolution settings (eq. 12)."""

    population: int = 24
    generations: int = 20
    F: float = 0.6
    CR: float = 0.9
    tol: float = 1e-7
    translation_window: float = 0.004
    rotation_window: float = 0.06
    polish: int = 0


@dataclass(frozen=True)
class SamplingConfig:
    """Importance resampling of motions around the minimum (``--samples K``)."""

    proposals: int = 48
    translation_sigma: float = 0.0015
    rotation_sigma: float = 0.02


@dataclass(frozen=True)
class PhysicsConfig:
    """The expert's constants; see configs/predictors/physics.yaml for units and how they were set."""

    n_particles: int = 256
    surface_fraction: float = 0.5
    gravity: float = 9.81
    C_a: float = 1.0
    C_g: float = 1.0
    C_f: float = 4.0
    C_r: float = 1000.0
    kT: float = 0.01
    finger_margin: float = 0.003
    ground_contact: float = 0.002
    ground_margin: float = 0.0
    friction_tangential: bool = True
    C_ff: float = 1.0
    finger_contact: float = 0.002
    acceleration: str = "rms"
    finger_model: str = "particles"
    de: DEConfig = field(default_factory=DEConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)

    def replace(self, **changes: Any) -> "PhysicsConfig":
        """A copy with some top-level fields changed."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return PhysicsConfig(**values)


def load_physics_config(path: str | os.PathLike | None = None, *, overrides: dict[str, Any] | None = None,
                        overrides_from: str | os.PathLike | None = None) -> PhysicsConfig:
    """Read the expert's constants.

    Args:
        path: a YAML file; configs/predictors/physics.yaml when None.
        overrides: keys that replace the file's (``de`` and ``sampling`` merge key by key), e.g. the
            tracker's ``physics:`` section.
        overrides_from: the file the overrides came from, for error messages.

    Raises:
        BadInput: missing file, malformed YAML, unknown keys or invalid values.
    """
    where = Path(path) if path is not None else config_path("predictors", "physics.yaml")
    raw = dict(read_yaml_mapping(where, what="physics configuration"))
    if overrides:
        where = Path(overrides_from) if overrides_from is not None else where
        for key, value in overrides.items():
            if key in ("de", "sampling") and isinstance(value, dict) and isinstance(raw.get(key), dict):
                raw[key] = {**raw[key], **value}
            else:
                raw[key] = value
    de = dataclass_from_mapping(DEConfig, raw.pop("de", None), where, prefix="de.")
    sampling = dataclass_from_mapping(SamplingConfig, raw.pop("sampling", None), where, prefix="sampling.")
    config = dataclass_from_mapping(PhysicsConfig, raw, where)
    if config.kT <= 0:
        raise BadInput(where, "kT must be positive")
    if config.acceleration not in ("sum", "rms"):
        raise BadInput(where, f"acceleration must be 'sum' (eq. 14) or 'rms', got {config.acceleration!r}")
    if config.finger_model not in ("particles", "surface"):
        raise BadInput(where, f"finger_model must be 'particles' (eq. 17 over the particles) or 'surface', "
                              f"got {config.finger_model!r}")
    if not 0.0 <= config.surface_fraction <= 1.0:
        raise BadInput(where, f"surface_fraction must be in [0, 1], got {config.surface_fraction}")
    return config.replace(de=de, sampling=sampling)


# -- particles -----------------------------------------------------------------------------------------


_CHUNK_ELEMENTS = 2_000_000  # candidates x particles per energy call in log_density (memory bound)


def sample_volume(mesh: trimesh.Trimesh, n: int, *, rng: np.random.Generator) -> np.ndarray:
    """Points drawn uniformly inside a watertight mesh (rejection sampling in its bounding box).

    The inside test is the winding number (predictors.geometry), not trimesh's ray-cast ``contains``, whose
    answers near edges change from call to call: the same generator must give the same points.

    Args:
        mesh: the mesh.
        n: how many.
        rng: the random generator.

    Returns:
        array, shape (n, 3).
    """
    lo, hi = mesh.bounds
    fill = max(float(mesh.volume) / float(np.prod(hi - lo)), 1e-3)
    found: list[np.ndarray] = []
    have = 0
    for _ in range(100):
        batch = int(1.5 * (n - have) / fill) + 16
        p = rng.uniform(lo, hi, size=(batch, 3))
        inside = p[inside_mesh(mesh, p)]
        found.append(inside)
        have += len(inside)
        if have >= n:
            return np.concatenate(found)[:n]
    raise BadInput("object mesh", "could not draw points inside it (is it a closed volume?)")


def sample_surface(mesh: trimesh.Trimesh, n: int, *, rng: np.random.Generator) -> np.ndarray:
    """Points drawn uniformly (by area) on a mesh's surface, array, shape (n, 3)."""
    return points_on_surface(mesh, n, rng=rng)[0]


# -- rigid motions about a centre ----------------------------------------------------------------------


def rotation_from_rotvec(r: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, vectorised and exact near zero.

    Args:
        r: array, shape (..., 3), rotation vectors.

    Returns:
        array, shape (..., 3, 3).
    """
    r = np.asarray(r, dtype=float)
    theta2 = np.einsum("...i,...i->...", r, r)
    theta = np.sqrt(theta2)
    small = theta2 < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / np.where(small, 1.0, theta2))
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    K = np.zeros(r.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -z, y, -x
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = z, -y, x
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def motion_about_centre(q: np.ndarray, p_world_centre: np.ndarray) -> np.ndarray:
    """The inertial-frame transform of a candidate motion about a centre: x ↦ R (x − c) + c + t.

    Args:
        q: array, shape (..., 6), translation and rotation vector.
        p_world_centre: array, shape (..., 3), broadcastable against q's leading dims.

    Returns:
        array, shape (..., 4, 4).
    """
    q = np.asarray(q, dtype=float)
    c = np.asarray(p_world_centre, dtype=float)
    R = rotation_from_rotvec(q[..., 3:])
    shape = np.broadcast_shapes(q.shape[:-1], c.shape[:-1])
    M = np.zeros(shape + (4, 4))
    M[..., :3, :3] = R
    M[..., :3, 3] = c + q[..., :3] - np.einsum("...ij,...j->...i", R, c)
    M[..., 3, 3] = 1.0
    return M


# -- the energy terms (eq. 14-17) ----------------------------------------------------------------------


def acceleration_energy(p_world_next: np.ndarray, p_world: np.ndarray, p_world_prev: np.ndarray, *,
                        C_a: float) -> np.ndarray:
    """E_a (eq. 14) divided by N: ``C_a · |mean_i (q v_i − 2 v_i + v_i,prev)|``.

    Only the particles' mean enters, so any set with the same centroids (e.g. the centroids alone,
    shape (..., 1, 3)) gives the same value.

    Args:
        p_world_next: array, shape (..., N, 3), the particles after the candidate motion.
        p_world: array, shape (..., N, 3), now.
        p_world_prev: array, shape (..., N, 3), one step ago.

    Returns:
        array, shape (...).
    """
    a = p_world_next.mean(axis=-2) - 2.0 * p_world.mean(axis=-2) + p_world_prev.mean(axis=-2)
    return C_a * np.sqrt(np.einsum("...i,...i->...", a, a))


def gravity_energy(p_world_next: np.ndarray, p_world: np.ndarray, *, C_g: float, gravity: float) -> np.ndarray:
    """E_g (eq. 15) divided by N: ``−C_g · mean_i G·(q v_i − v_i)`` with G = (0, 0, −gravity).

    Args:
        p_world_next: array, shape (..., N, 3).
        p_world: array, shape (..., N, 3).

    Returns:
        array, shape (...): lower for downward motions.
    """
    dz = (p_world_next[..., 2] - p_world[..., 2]).mean(axis=-1)
    return C_g * gravity * dz


def friction_energy(p_world_next: np.ndarray, p_world: np.ndarray, *, C_f: float, contact_distance: float,
                    tangential: bool = True) -> np.ndarray:
    """E_f (eq. 16) averaged over V_f: the sliding of the particles in contact with the table (z = 0).

    V_f holds the particles within ``contact_distance`` of the table now *or* after the motion (so a motion
    cannot escape friction by lifting and sliding in one step).

    Args:
        p_world_next: array, shape (..., N, 3).
        p_world: array, shape (..., N, 3).
        C_f: the constant.
        contact_distance: metres.
        tangential: count only the horizontal part of each displacement (Coulomb friction).

    Returns:
        array, shape (...); 0 when no particle touches the table.
    """
    d = p_world_next - p_world
    if tangential:
        d = d[..., :2]
    slide = np.sqrt(np.einsum("...i,...i->...", d, d))
    contact = (p_world_next[..., 2] < contact_distance) | (p_world[..., 2] < contact_distance)
    n = contact.sum(axis=-1)
    return C_f * np.where(contact, slide, 0.0).sum(axis=-1) / np.maximum(n, 1)


def finger_depth(p_world: np.ndarray, T_world_finger: np.ndarray, finger: FingerGeometry, *,
                 margin: float = 0.0, normals: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed depth of each particle inside the finger (inflated by ``margin``): positive inside, metres.

    ``sphere_rod``: the union of the tip sphere and the rod (a capsule of the rod's radius from the tip's
    centre along +z); the depth is the larger of the two. ``cylinder``: a vertical probe; the depth is the
    smaller of the radial and the axial depth.

    Args:
        p_world: array, shape (..., N, 3).
        T_world_finger: array, shape (..., 4, 4), broadcastable against p_world's leading dims.
        finger: the geometry.
        margin: metres added to every radius (and half-length).
        normals: also return the outward unit normals of the nearest finger surface, in the world.

    Returns:
        depth: array, shape (..., N). normal: array, shape (..., N, 3), or None.
    """
    T = np.asarray(T_world_finger, dtype=float)
    R = T[..., :3, :3]
    # world → finger frame: R^T (x − o), written as a row-vector product
    p = np.matmul(p_world - T[..., None, :3, 3], R)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    rho2 = x * x + y * y
    n = None
    if finger.shape == "sphere_rod":
        r_sphere = np.sqrt(rho2 + z * z)
        a = np.clip(z, 0.0, finger.rod_length)
        r_rod = np.sqrt(rho2 + (z - a) ** 2)
        sphere = finger.tip_radius + margin - r_sphere
        rod = finger.rod_radius + margin - r_rod
        depth = np.maximum(sphere, rod)
        if normals:
            n = p.copy()
            n[..., 2] = np.where(rod > sphere, z - a, z)
    elif finger.shape == "cylinder":
        radial = finger.radius + margin - np.sqrt(rho2)
        axial = finger.length / 2.0 + margin - np.abs(z)
        depth = np.minimum(radial, axial)
        if normals:
            n = p * np.array([1.0, 1.0, 0.0])
    else:
        raise BadInput("finger", f"unknown finger shape {finger.shape!r}")
    if n is not None:
        n = n / np.maximum(np.sqrt(np.einsum("...i,...i->...", n, n))[..., None], 1e-12)
        n = np.matmul(n, np.swapaxes(R, -1, -2))
    return depth, n


def finger_penetration(p_world: np.ndarray, T_world_finger: np.ndarray, finger: FingerGeometry, *,
                       margin: float = 0.0) -> np.ndarray:
    """How deep each particle lies inside the finger (inflated by ``margin``), metres, 0 outside.

    Args:
        p_world: array, shape (..., N, 3).
        T_world_finger: array, shape (..., 4, 4), broadcastable against p_world's leading dims.
        finger: the geometry.
        margin: metres added to every radius (and half-length).

    Returns:
        array, shape (..., N).
    """
    return np.maximum(finger_depth(p_world, T_world_finger, finger, margin=margin)[0], 0.0)


def ground_penetration(p_world: np.ndarray, *, margin: float = 0.0) -> np.ndarray:
    """How deep each particle lies below the table top (z = margin), metres, array, shape (..., N)."""
    return np.maximum(margin - p_world[..., 2], 0.0)


def finger_friction_energy(p_world_next: np.ndarray, p_world: np.ndarray, T_world_finger_next: np.ndarray,
                           T_world_finger: np.ndarray, finger: FingerGeometry, *, C_ff: float,
                           contact_distance: float, margin: float = 0.0,
                           depth_normal: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Friction with the finger (the "two objects in contact moving in tangential direction" of section
    III-A, which eq. 16 writes for the table only): the mean tangential slide, relative to the finger's
    translation, of the particles within ``contact_distance`` of the (inflated) finger after the motion.

    Args:
        p_world_next: array, shape (..., N, 3).
        p_world: array, shape (..., N, 3).
        T_world_finger_next: array, shape (..., 4, 4), the finger at t+1.
        T_world_finger: array, shape (..., 4, 4), the finger at t.
        finger: its geometry.
        depth_normal: :func:`finger_depth` of ``p_world_next`` with normals, if already computed.

    Returns:
        array, shape (...); 0 when no particle touches the finger.
    """
    Tn = np.asarray(T_world_finger_next, dtype=float)
    To = np.asarray(T_world_finger, dtype=float)
    depth, n = depth_normal if depth_normal is not None else finger_depth(p_world_next, Tn, finger, margin=margin,
                                                                          normals=True)
    contact = depth > -contact_distance
    rel = (p_world_next - p_world) - (Tn[..., None, :3, 3] - To[..., None, :3, 3])
    tangential = rel - np.einsum("...i,...i->...", rel, n)[..., None] * n
    slide = np.sqrt(np.einsum("...i,...i->...", tangential, tangential))
    count = contact.sum(axis=-1)
    return C_ff * np.where(contact, slide, 0.0).sum(axis=-1) / np.maximum(count, 1)


def penetration_energy(p_world_next: np.ndarray, T_world_finger_next: np.ndarray, finger: FingerGeometry, *,
                       C_r: float, finger_margin: float = 0.0, ground_margin: float = 0.0,
                       finger_depth_next: np.ndarray | None = None) -> np.ndarray:
    """E_r (eq. 17): ``C_r · Σ_{i∈V_r} d_i`` over penetration into the finger and into the table.

    Args:
        p_world_next: array, shape (..., N, 3), the particles after the motion.
        T_world_finger_next: array, shape (..., 4, 4), the finger at t+1.
        finger: its geometry.
        finger_depth_next: :func:`finger_depth` of ``p_world_next``, if already computed.

    Returns:
        array, shape (...).
    """
    if finger_depth_next is None:
        d = finger_penetration(p_world_next, T_world_finger_next, finger, margin=finger_margin)
    else:
        d = np.maximum(finger_depth_next, 0.0)
    d = d + ground_penetration(p_world_next, margin=ground_margin)
    return C_r * d.sum(axis=-1)


# -- the expert ----------------------------------------------------------------------------------------


class PhysicsExpert:
    """The minimum-energy expert for one object and one finger.

    Args:
        mesh: the object's watertight mesh in its own frame.
        finger: the finger's geometry.
        config: the constants; configs/predictors/physics.yaml when None.
        rng: draws the particles (once).
        n_particles: overrides ``config.n_particles``.
        p_object_particles: array, shape (N, 3): use these particles (object frame) instead of drawing them.

    Attributes:
        p_object_particles: array, shape (N, 3), the particles in the object frame.
        p_object_centroid: array, shape (3,), their mean: the centre of every candidate motion.
    """

    def __init__(self, mesh: trimesh.Trimesh, finger: FingerGeometry, *, config: PhysicsConfig | None = None,
                 rng: np.random.Generator, n_particles: int | None = None,
                 p_object_particles: np.ndarray | None = None) -> None:
        self.config = config if config is not None else load_physics_config()
        self.finger = finger
        self.mesh = mesh
        if p_object_particles is not None:
            self.p_object_particles = np.array(p_object_particles, dtype=float).reshape(-1, 3)
        else:
            n = int(n_particles if n_particles is not None else self.config.n_particles)
            if n < 1:
                raise BadInput("--particles", f"must be at least 1, got {n}")
            n_surface = int(round(self.config.surface_fraction * n))
            # Surface particles: with 256 particles inside a box the nearest lies ~5 mm inside each face, so
            # the finger and the table would sink into the object by that much; a share on the surface fixes
            # the contact geometry while the rest keeps the mass spread through the volume.
            parts = [sample_volume(mesh, n - n_surface, rng=rng)] if n > n_surface else []
            if n_surface:
                parts.append(sample_surface(mesh, n_surface, rng=rng))
            self.p_object_particles = np.concatenate(parts)
        self.p_object_centroid = self.p_object_particles.mean(axis=0)
        self._p_object_offsets = self.p_object_particles - self.p_object_centroid
        self.radius = float(np.linalg.norm(self._p_object_offsets, axis=1).max())
        self._second_moment = self._p_object_offsets.T @ self._p_object_offsets / len(self._p_object_offsets)
        self.surface_contact = FingerContact(mesh, finger) if self.config.finger_model == "surface" else None

    @property
    def n_particles(self) -> int:
        return len(self.p_object_particles)

    # -- geometry --------------------------------------------------------------------------------------

    def centroid(self, T_world_object: np.ndarray) -> np.ndarray:
        """The particles' centroid in the world, array, shape (..., 3)."""
        T = np.asarray(T_world_object, dtype=float)
        return T[..., :3, :3] @ self.p_object_centroid + T[..., :3, 3]

    def particles(self, T_world_object: np.ndarray) -> np.ndarray:
        """The particles in the world at a pose, array, shape (..., N, 3)."""
        T = np.asarray(T_world_object, dtype=float)
        return np.matmul(self.p_object_particles, np.swapaxes(T[..., :3, :3], -1, -2)) + T[..., None, :3, 3]

    def apply_motion(self, T_world_object: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Apply candidate motions about the particles' centroid.

        Args:
            T_world_object: array, shape (..., 4, 4).
            q: array, shape (..., 6), broadcastable against the poses' leading dims.

        Returns:
            array, shape (..., 4, 4): ``M(q, c) · T_world_object``.
        """
        T = np.asarray(T_world_object, dtype=float)
        return motion_about_centre(q, self.centroid(T)) @ T

    def motion_from_poses(self, T_world_object: np.ndarray, T_world_object_next: np.ndarray) -> np.ndarray:
        """The candidate motion q that takes one pose to the next (inverse of :meth:`apply_motion`).

        Args:
            T_world_object, T_world_object_next: array, shape (..., 4, 4).

        Returns:
            array, shape (..., 6).
        """
        from scipy.spatial.transform import Rotation

        T0 = np.asarray(T_world_object, dtype=float)
        T1 = np.asarray(T_world_object_next, dtype=float)
        R = T1[..., :3, :3] @ np.swapaxes(T0[..., :3, :3], -1, -2)
        rv = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-2] + (3,))
        t = self.centroid(T1) - self.centroid(T0)
        return np.concatenate([t, rv], axis=-1)

    # -- the energy and the density --------------------------------------------------------------------

    def energy(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray, T_world_finger_next: np.ndarray,
               q: np.ndarray, *, subset: np.ndarray | None = None,
               T_world_finger: np.ndarray | None = None) -> np.ndarray:
        """E(q) (eq. 13) of candidate motions.

        Args:
            T_world_object: array, shape (..., 4, 4), the object now (t).
            T_world_object_prev: array, shape (..., 4, 4), at t−1 (gives v_{t−2} of eq. 14).
            T_world_finger_next: array, shape (4, 4) or (..., 4, 4), the finger at t+1.
            q: array, shape (..., S, 6), candidate motions about the particles' current centroid.
            subset: indices of the particles that can touch the finger or the table (a speed-up for one
                pose; the centroid terms do not depend on it), or a pair (near the table, near the finger).
                All particles when None.
            T_world_finger: array, shape (4, 4) or (..., 4, 4), the finger at t: needed for friction with
                the finger (``C_ff``); that term is left out when None.

        Returns:
            array, shape (..., S).
        """
        cfg = self.config
        T = np.asarray(T_world_object, dtype=float)
        T_prev = np.asarray(T_world_object_prev, dtype=float)
        q = np.asarray(q, dtype=float)
        Tf = np.asarray(T_world_finger_next, dtype=float)
        c = self.centroid(T)[..., None, None, :]  # (..., 1, 1, 3)
        c_prev = self.centroid(T_prev)[..., None, None, :]
        t = q[..., :, None, :3]  # (..., S, 1, 3)
        c_next = c + t
        if cfg.acceleration == "rms":
            E = self._rms_acceleration_energy(T, T_prev, q)
        else:
            E = acceleration_energy(c_next, c, c_prev, C_a=cfg.C_a)
        E = E + gravity_energy(c_next, c, C_g=cfg.C_g, gravity=cfg.gravity)
        if subset is None or not isinstance(subset, tuple):
            ground_idx = finger_idx = subset
        else:
            ground_idx, finger_idx = subset
        R = rotation_from_rotvec(q[..., 3:])  # (..., S, 3, 3)
        Rt = np.swapaxes(R, -1, -2)
        R_now_t = np.swapaxes(T[..., :3, :3], -1, -2)

        def moved(index: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
            offsets = self._p_object_offsets if index is None else self._p_object_offsets[index]
            if len(offsets) == 0:
                return None
            D = np.matmul(offsets, R_now_t)[..., None, :, :]  # (..., 1, n, 3), world orientation
            return D + c, np.matmul(D, Rt) + c_next  # now (..., 1, n, 3), next (..., S, n, 3)

        ground = moved(ground_idx)
        if ground is not None:
            p_now, p_next = ground
            E = E + friction_energy(p_next, p_now, C_f=cfg.C_f, contact_distance=cfg.ground_contact,
                                    tangential=cfg.friction_tangential)
            E = E + cfg.C_r * ground_penetration(p_next, margin=cfg.ground_margin).sum(axis=-1)  # eq. 17, table
        if self.surface_contact is not None:  # configs: finger_model surface (predictors/finger_contact.py)
            T_next = motion_about_centre(q, c[..., 0, :]) @ T[..., None, :, :]  # (..., S, 4, 4)
            return E + finger_contact_energy(self.surface_contact, T, T_next, T_world_finger, Tf, C_r=cfg.C_r,
                                             C_ff=cfg.C_ff, contact_distance=cfg.finger_contact)
        near = ground if finger_idx is ground_idx else moved(finger_idx)
        if near is not None:
            p_now, p_next = near
            with_friction = T_world_finger is not None and cfg.C_ff > 0
            depth, normal = finger_depth(p_next, Tf[..., None, :, :], self.finger, margin=cfg.finger_margin,
                                         normals=with_friction)
            if with_friction:
                To = np.asarray(T_world_finger, dtype=float)
                E = E + finger_friction_energy(p_next, p_now, Tf[..., None, :, :], To[..., None, :, :],
                                               self.finger, C_ff=cfg.C_ff, contact_distance=cfg.finger_contact,
                                               margin=cfg.finger_margin, depth_normal=(depth, normal))
            E = E + cfg.C_r * np.maximum(depth, 0.0).sum(axis=-1)  # eq. 17, finger
        return E

    def _rms_acceleration_energy(self, T: np.ndarray, T_prev: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``C_a · sqrt(mean_i |q v_i − 2 v_i + v_i,prev|²)``: eq. 14 per particle, so that a change of
        spin costs too (with the paper's |Σ ·| only the centroid's acceleration does). Exact from the
        particles' second moment: with a_i = B D_i + e and mean D_i = 0, mean |a_i|² = tr(B Σ Bᵀ) + |e|²."""
        R_now = T[..., :3, :3]
        A = T_prev[..., :3, :3] @ np.swapaxes(R_now, -1, -2)  # orientation now → one step ago
        Sigma = R_now @ self._second_moment @ np.swapaxes(R_now, -1, -2)
        B = rotation_from_rotvec(q[..., 3:]) - 2.0 * np.eye(3) + A[..., None, :, :]
        e = q[..., :3] - (self.centroid(T) - self.centroid(T_prev))[..., None, :]
        tr = np.einsum("...ij,...jk,...ik->...", B, Sigma[..., None, :, :], B)
        return self.config.C_a * np.sqrt(np.maximum(tr + np.einsum("...i,...i->...", e, e), 0.0))

    def log_density(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                    T_world_finger_next: np.ndarray, q: np.ndarray, *,
                    T_world_finger: np.ndarray | None = None) -> np.ndarray:
        """The unnormalised log Boltzmann density −E(q)/kT (eq. 18; Z of eq. 19 is left out).

        Args:
            T_world_object: array, shape (..., 4, 4), the object now.
            T_world_object_prev: array, shape (..., 4, 4), one step ago.
            T_world_finger_next: array, shape (4, 4) or (..., 4, 4), the finger at t+1.
            q: array, shape (..., S, 6), candidate motions in the world frame about the particles' centroid.
            T_world_finger: array, shape (4, 4) or (..., 4, 4), the finger at t (optional): adds friction
                with the finger when ``C_ff`` > 0.

        Returns:
            array, shape (..., S).
        """
        T = np.asarray(T_world_object, dtype=float)
        T_prev = np.asarray(T_world_object_prev, dtype=float)
        Tf = np.asarray(T_world_finger_next, dtype=float)
        q = np.asarray(q, dtype=float)
        To = None if T_world_finger is None else np.asarray(T_world_finger, dtype=float)
        lead = np.broadcast_shapes(T.shape[:-2], T_prev.shape[:-2], Tf.shape[:-2], q.shape[:-2],
                                   () if To is None else To.shape[:-2])
        n_lead = int(np.prod(lead)) if lead else 1
        per_pose = q.shape[-2] * self.n_particles
        if n_lead <= 1 or n_lead * per_pose <= _CHUNK_ELEMENTS:
            return -self.energy(T, T_prev, Tf, q, T_world_finger=To) / self.config.kT
        # many poses at once (a particle filter): bound the (poses, S, N, 3) temporaries by chunking the poses
        def flat(a: np.ndarray, tail: tuple[int, ...]) -> np.ndarray:
            return np.broadcast_to(a, lead + tail).reshape((n_lead,) + tail)

        T, T_prev, Tf = flat(T, (4, 4)), flat(T_prev, (4, 4)), flat(Tf, (4, 4))
        q = flat(q, q.shape[-2:])
        To = None if To is None else flat(To, (4, 4))
        step = max(1, _CHUNK_ELEMENTS // per_pose)
        out = np.empty((n_lead, q.shape[-2]))
        for i in range(0, n_lead, step):
            j = slice(i, i + step)
            out[j] = self.energy(T[j], T_prev[j], Tf[j], q[j], T_world_finger=None if To is None else To[j])
        return (-out / self.config.kT).reshape(lead + (q.shape[-2],))

    def relevant_particles(self, T_world_object: np.ndarray, T_world_finger_next: np.ndarray, *,
                           reach: float) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the particles that a motion moving no particle farther than ``reach`` could bring
        into contact with the table or the finger (for one pose).

        Args:
            T_world_object: array, shape (4, 4).
            T_world_finger_next: array, shape (4, 4).
            reach: metres.

        Returns:
            Indices near the table and indices near the finger (none with the surface contact): arrays of int.
        """
        cfg = self.config
        p = self.particles(T_world_object)
        near_ground = p[:, 2] < max(cfg.ground_contact, cfg.ground_margin) + reach
        if self.surface_contact is not None:  # the finger's terms do not use the particles
            return np.flatnonzero(near_ground), np.zeros(0, dtype=np.intp)
        near_finger = finger_penetration(p, T_world_finger_next, self.finger,
                                         margin=cfg.finger_margin + cfg.finger_contact + reach) > 0
        return np.flatnonzero(near_ground), np.flatnonzero(near_finger)

    # -- the most likely motion (eq. 12) --------------------------------------------------------------

    def search_window(self, T_world_finger: np.ndarray | None, T_world_finger_next: np.ndarray | None
                      ) -> np.ndarray:
        """Half-widths of the DE search box about the previous motion, array, shape (6,)."""
        de = self.config.de
        step = 0.0
        if T_world_finger is not None and T_world_finger_next is not None:
            step = float(np.linalg.norm(np.asarray(T_world_finger_next)[:3, 3] - np.asarray(T_world_finger)[:3, 3]))
        return np.array([de.translation_window + 2.0 * step] * 3 + [de.rotation_window] * 3)

    def most_likely_motion(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                           T_world_finger_next: np.ndarray, *, rng: np.random.Generator,
                           q_start: np.ndarray | None = None, T_world_finger: np.ndarray | None = None,
                           window_scale: float = 1.0) -> np.ndarray:
        """Minimise E(q) by differential evolution (eq. 12), vectorised over the population.

        The search box is centred on ``q_start`` (default: the previous motion, which warm-starts the
        population); zero motion and ``q_start`` are always in the first population, and the answer is
        never worse than either.

        Args:
            T_world_object: array, shape (4, 4).
            T_world_object_prev: array, shape (4, 4).
            T_world_finger_next: array, shape (4, 4).
            rng: the random generator.
            q_start: array, shape (6,), where to centre the search.
            T_world_finger: array, shape (4, 4), the finger now (widens the window by its step).
            window_scale: widens the search box by this factor.

        Returns:
            array, shape (6,).
        """
        q, _ = self._minimise(np.asarray(T_world_object, float), np.asarray(T_world_object_prev, float),
                              np.asarray(T_world_finger_next, float), rng=rng, q_start=q_start,
                              T_world_finger=T_world_finger, window_scale=window_scale)
        return q

    def _minimise(self, T: np.ndarray, T_prev: np.ndarray, Tf_next: np.ndarray, *, rng: np.random.Generator,
                  q_start: np.ndarray | None, T_world_finger: np.ndarray | None, window_scale: float = 1.0
                  ) -> tuple[np.ndarray, float]:
        de = self.config.de
        if q_start is None:
            q_start = self.motion_from_poses(T_prev, T)
        q_start = np.asarray(q_start, dtype=float)
        half = self.search_window(T_world_finger, Tf_next) * window_scale
        lo, hi = q_start - half, q_start + half
        reach = float(np.linalg.norm(np.abs(q_start[:3]) + half[:3])
                      + (np.linalg.norm(np.abs(q_start[3:]) + half[3:])) * self.radius)
        subset = self.relevant_particles(T, Tf_next, reach=reach)

        def f(X: np.ndarray) -> np.ndarray:
            return self.energy(T, T_prev, Tf_next, X, subset=subset, T_world_finger=T_world_finger)

        P = de.population
        X = rng.uniform(lo, hi, size=(P, 6))
        X[0] = 0.0
        X[1] = q_start
        # half of the rest near the warm start: the motion rarely changes much in 1/15 s
        k = P // 2
        X[2:k] = q_start + rng.normal(scale=0.15, size=(k - 2, 6)) * half
        X = np.clip(X, lo, hi)
        X[0] = 0.0  # zero motion may lie outside the box; it is a candidate all the same
        fx = f(X)
        rows = np.arange(P)
        for _ in range(de.generations):
            best = X[np.argmin(fx)]
            # two distinct partners per member, both different from it
            r1 = (rows + rng.integers(1, P, size=P)) % P
            r2 = (r1 + rng.integers(1, P - 1, size=P)) % P
            r2 = np.where(r2 == rows, (r2 + 1) % P, r2)
            r2 = np.where(r2 == r1, (r2 + 1) % P, r2)
            V = X + de.F * (best - X) + de.F * (X[r1] - X[r2])
            cross = rng.uniform(size=(P, 6)) < de.CR
            cross[rows, rng.integers(0, 6, size=P)] = True
            U = np.clip(np.where(cross, V, X), lo, hi)
            fu = f(U)
            better = fu <= fx
            X[better], fx[better] = U[better], fu[better]
            if fx.max() - fx.min() < de.tol:
                break
        i = int(np.argmin(fx))
        x, best = X[i].copy(), float(fx[i])
        for _ in range(de.polish):
            x, best = _polish_axes(f, x, best, lo, hi)
        return x, best


def _polish_axes(f, x: np.ndarray, fx: float, lo: np.ndarray, hi: np.ndarray, *, points: int = 11
                 ) -> tuple[np.ndarray, float]:
    """One round of coordinate line searches from the DE's best (as scipy's DE polishes its answer).

    Along each of the six axes in turn, a coarse grid over a quarter of the search box, then a fine one
    around its best; each grid is one batched energy call. The energy is flat along some directions (the
    spin of a sliding object changes the work by ~1e-3 per degree) where the population alone leaves the
    answer off by the population's spread.

    Args:
        f: energies of candidates, array (S, 6) -> (S,).
        x: array, shape (6,), the start.
        fx: its energy.
        lo, hi: array, shape (6,), the search box.

    Returns:
        The polished motion (array, shape (6,)) and its energy; never worse than the start.
    """
    x = x.copy()
    for axis in range(6):
        width = (hi[axis] - lo[axis]) / 8.0
        for _ in range(2):
            X = np.repeat(x[None], points, axis=0)
            X[:, axis] = np.clip(x[axis] + np.linspace(-width, width, points), lo[axis], hi[axis])
            fX = f(X)
            j = int(np.argmin(fX))
            if fX[j] < fx:
                x, fx = X[j].copy(), float(fX[j])
            width *= 2.0 / (points - 1)
    return x, fx
