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

import numpy as np
import trimesh

from predictors.errors import BadInput
from predictors.formats.trial import FingerGeometry
from predictors.physics.config import PhysicsConfig, load_physics_config
from predictors.physics.energy import (acceleration_energy, finger_depth, finger_friction_energy,
                                       finger_penetration, friction_energy, gravity_energy, ground_penetration)
from predictors.physics.finger_contact import FingerContact, finger_contact_energy
from predictors.physics.particles import sample_surface, sample_volume
from predictors.se3 import motion_about_centre, rotation_from_rotvec


_CHUNK_ELEMENTS = 2_000_000  # candidates x particles per energy call in log_density (memory bound)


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
