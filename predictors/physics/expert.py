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

from predictors.de import SpreadBelow, initial_population, minimise, polish_axes, search_window
from predictors.errors import BadInput
from predictors.formats.trial import FingerGeometry
from predictors.physics.config import PhysicsConfig, load_physics_config
from predictors.physics.energy import (acceleration_energy, finger_depth, finger_friction_energy,
                                       finger_penetration, friction_energy, gravity_energy, penetration_energy,
                                       support_weights)
from predictors.physics.finger_contact import FingerContact, finger_contact_energy
from predictors.physics.particles import object_particles
from predictors.se3 import apply_motion_about_centre, motion_about_centre, motion_from_poses, rotation_from_rotvec


_CHUNK_ELEMENTS = 2_000_000  # candidates x particles per energy call in log_density (memory bound)


class PhysicsExpert:
    """The minimum-energy expert for one object and one finger.

    Args:
        mesh: the object's watertight mesh in its own frame.
        finger: the finger's geometry.
        config: the constants; configs/predictors/physics.yaml when None.
        rng: draws the particles with ``particle_placement: random`` (the default placement draws nothing).
        n_particles: overrides ``config.n_particles``.
        p_object_particles: array, shape (N, 3): use these particles (object frame) instead of drawing them.

    Attributes:
        p_object_particles: array, shape (N, 3), the particles in the object frame.
        p_object_centroid: array, shape (3,), their mean: the centre of every candidate motion.
    """

    def __init__(self, mesh: trimesh.Trimesh, finger: FingerGeometry, *, config: PhysicsConfig | None = None,
                 rng: np.random.Generator | None = None, n_particles: int | None = None,
                 p_object_particles: np.ndarray | None = None) -> None:
        self.config = config if config is not None else load_physics_config()
        self.finger = finger
        self.mesh = mesh
        if p_object_particles is not None:
            self.p_object_particles = np.array(p_object_particles, dtype=float).reshape(-1, 3)
        else:
            n = int(n_particles if n_particles is not None else self.config.n_particles)
            if n < 1:
                raise BadInput("n_particles", f"must be at least 1, got {n}")
            self.p_object_particles = object_particles(mesh, n, surface_fraction=self.config.surface_fraction,
                                                       placement=self.config.particle_placement, rng=rng)
        self.p_object_centroid = self.p_object_particles.mean(axis=0)
        self._p_object_offsets = self.p_object_particles - self.p_object_centroid
        self.radius = float(np.linalg.norm(self._p_object_offsets, axis=1).max())
        self._second_moment = self._p_object_offsets.T @ self._p_object_offsets / len(self._p_object_offsets)
        # the centre of mass off the particles' centroid (``com_offset``; None: at the centroid, eq. 15 / N)
        self.p_object_com = None if self.config.com_offset is None else (
            np.asarray(mesh.center_mass, dtype=float) + np.asarray(self.config.com_offset, dtype=float))
        self.uniform_support = self.p_object_com is None and self.config.support_rim == 0.0
        self.surface_contact = FingerContact(mesh, finger) if self.config.finger_model == "surface" else None
        self._local = None  # the deterministic solver (predictors/physics/solver.py), made on first use
        self._surface_constants = None  # the compiled surface energy's constants (predictors/physics/surface_kernels.py)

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
        return apply_motion_about_centre(T_world_object, q, self.p_object_centroid)

    def motion_from_poses(self, T_world_object: np.ndarray, T_world_object_next: np.ndarray) -> np.ndarray:
        """The candidate motion q that takes one pose to the next (inverse of :meth:`apply_motion`).

        Args:
            T_world_object, T_world_object_next: array, shape (..., 4, 4).

        Returns:
            array, shape (..., 6).
        """
        return motion_from_poses(T_world_object, T_world_object_next, self.p_object_centroid)

    # -- the energy and the density --------------------------------------------------------------------

    def energy(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray, T_world_finger_next: np.ndarray,
               q: np.ndarray, *, subset: np.ndarray | None = None,
               T_world_finger: np.ndarray | None = None, compiled: bool = True) -> np.ndarray:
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
            compiled: with ``finger_model: surface`` and one finger pose, evaluate in the compiled kernel
                (predictors/physics/surface_kernels.py); False: in numpy, the reference the tests compare it to.

        Returns:
            array, shape (..., S).
        """
        cfg = self.config
        T = np.asarray(T_world_object, dtype=float)
        T_prev = np.asarray(T_world_object_prev, dtype=float)
        q = np.asarray(q, dtype=float)
        Tf = np.asarray(T_world_finger_next, dtype=float)
        # the compiled kernel knows neither the centre of mass's offset, the support pressure nor the friction's
        # power mean: numpy for those
        if compiled and self.surface_contact is not None and self.uniform_support and cfg.friction_norm == 1.0:
            Tf_one, To_one = _one_pose(Tf), None if T_world_finger is None else _one_pose(T_world_finger)
            if Tf_one is not None and (T_world_finger is None or To_one is not None):
                return self._surface_energy(T, T_prev, Tf_one, q, subset, To_one)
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
        m_com = None
        if self.p_object_com is not None:  # eq. 15 at the centre of mass: it rises by (R m)_z − m_z besides t_z
            m_com = (T[..., :3, :3] @ (self.p_object_com - self.p_object_centroid))[..., None, :]  # (..., 1, 3)
            E = E + cfg.C_g * cfg.gravity * (np.einsum("...j,...j->...", R[..., 2, :], m_com) - m_com[..., 2])

        def moved(index: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
            offsets = self._p_object_offsets if index is None else self._p_object_offsets[index]
            if len(offsets) == 0:
                return None
            D = np.matmul(offsets, R_now_t)[..., None, :, :]  # (..., 1, n, 3), world orientation
            return D + c, np.matmul(D, Rt) + c_next  # now (..., 1, n, 3), next (..., S, n, 3)

        ground = moved(ground_idx)
        if ground is not None:
            p_now, p_next = ground
            weights = None
            if not self.uniform_support:
                weights = support_weights(p_now, None if m_com is None else c[..., 0, :] + m_com,
                                          contact_distance=cfg.ground_contact, rim=cfg.support_rim)
            E = E + friction_energy(p_next, p_now, C_f=cfg.C_f, contact_distance=cfg.ground_contact,
                                    tangential=cfg.friction_tangential, weights=weights, norm=cfg.friction_norm)
            E = E + penetration_energy(cfg.ground_margin - p_next[..., 2], C_r=cfg.C_r)  # eq. 17, the table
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
            E = E + penetration_energy(depth, C_r=cfg.C_r)  # eq. 17, the finger
        return E

    def _surface_energy(self, T: np.ndarray, T_prev: np.ndarray, Tf: np.ndarray, q: np.ndarray,
                        subset: np.ndarray | tuple | None, T_world_finger: np.ndarray | None) -> np.ndarray:
        """:meth:`energy` with ``finger_model: surface`` for one finger pose, compiled
        (predictors/physics/surface_kernels.py): the same terms, one candidate at a time, without numpy's
        per-call overhead. Shapes as :meth:`energy`'s."""
        from predictors.physics import surface_kernels

        cfg = self.config
        lead = np.broadcast_shapes(T.shape[:-2], T_prev.shape[:-2], q.shape[:-2])
        n_lead = int(np.prod(lead)) if lead else 1
        S = q.shape[-2]
        T = np.ascontiguousarray(np.broadcast_to(T, lead + (4, 4)).reshape(n_lead, 4, 4))
        T_prev = np.ascontiguousarray(np.broadcast_to(T_prev, lead + (4, 4)).reshape(n_lead, 4, 4))
        q = np.ascontiguousarray(np.broadcast_to(q, lead + (S, 6)).reshape(n_lead, S, 6))
        ground = subset[0] if isinstance(subset, tuple) else subset
        offsets = self._p_object_offsets if ground is None else np.ascontiguousarray(self._p_object_offsets[ground])
        contact = self.surface_contact
        spheres = contact.p_finger_centres @ Tf[:3, :3].T + Tf[:3, 3]
        friction = T_world_finger is not None and cfg.C_ff > 0
        step = Tf[:3, 3] - np.asarray(T_world_finger, dtype=float)[:3, 3] if friction else np.zeros(3)
        if self._surface_constants is None:  # made once: the kernel is called thousands of times per track
            self._surface_constants = {f: surface_kernels.pack_surface_constants(cfg, friction=f) for f in (False, True)}
        out = np.empty((n_lead, S))
        surface_kernels.energies(T, T_prev, q, self.p_object_centroid, offsets, self._second_moment, spheres, step,
                                 *contact.grid_arguments(), self._surface_constants[friction], out)
        return out.reshape(lead + (S,))

    def support(self, T_world_object: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The table's support weights of some particles and the centre of mass's offset, at one pose.

        Args:
            T_world_object: array, shape (4, 4).
            index: the particles (all that can be in contact with the table must be among them).

        Returns:
            W: array, shape (len(index),), (:func:`predictors.physics.energy.support_weights`; ones when
            uniform). m: array, shape (3,), the centre of mass minus the centroid, world orientation (zeros
            without ``com_offset``).
        """
        T = np.asarray(T_world_object, dtype=float)
        if self.p_object_com is None:
            m = np.zeros(3)
        else:
            m = T[:3, :3] @ (self.p_object_com - self.p_object_centroid)
        if self.uniform_support:
            return np.ones(len(index)), m
        p = self.particles(T)[index]
        c = self.centroid(T)
        W = support_weights(p, None if self.p_object_com is None else c + m,
                            contact_distance=self.config.ground_contact, rim=self.config.support_rim)
        return np.ascontiguousarray(W, dtype=float), m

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

    def log_density_near(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                         T_world_finger_next: np.ndarray, q: np.ndarray, *, T_world_object_mean: np.ndarray,
                         T_world_finger: np.ndarray | None = None) -> np.ndarray:
        """:meth:`log_density` of the candidates of many poses that lie near one mean pose (a particle filter's).

        Only the particles that some candidate of some pose could bring into contact with the table or the
        finger are evaluated, found once at the mean pose (the others add nothing to E_f and E_r, and E_a,
        E_g depend on the centroid only): the same density, several times cheaper.

        Args:
            T_world_object: array, shape (N, 4, 4), the poses now.
            T_world_object_prev: array, shape (N, 4, 4), one step ago.
            T_world_finger_next: array, shape (4, 4), the finger at t+1.
            q: array, shape (N, K, 6), each pose's candidate motions.
            T_world_object_mean: array, shape (4, 4), a pose near all of them.
            T_world_finger: array, shape (4, 4), the finger at t: adds friction with the finger, with the
                contact measured on the surface (``finger_model: surface``) only. Over the particles it
                rewarded spins that merely moved particles out of the finger, which made the seed-100/101
                cylinder tracks worse (docs/track.md).

        Returns:
            array, shape (N, K).
        """
        T, T_prev, T_mean = T_world_object, T_world_object_prev, T_world_object_mean
        radius = float(self.radius)
        # how far any point of any pose lies from the mean pose, plus how far a candidate moves it
        offset = np.linalg.norm(T[:, :3, 3] - T_mean[:3, 3], axis=1) + radius * np.linalg.norm(
            T[:, :3, :3] - T_mean[:3, :3], ord=2, axis=(1, 2))
        move = np.linalg.norm(q[..., :3], axis=-1) + radius * np.linalg.norm(q[..., 3:], axis=-1)
        reach = float(offset.max() + move.max()) + 1e-4
        subset = self.relevant_particles(T_mean, T_world_finger_next, reach=reach)
        E = self.energy(T, T_prev, T_world_finger_next, q, subset=subset,
                        T_world_finger=T_world_finger if self.surface_contact is not None else None)
        return -np.asarray(E, dtype=float) / self.config.kT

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

    def local_solver(self):
        """The deterministic solver (predictors/physics/solver.py), made on first use."""
        if self._local is None:
            from predictors.physics.solver import LocalSolver

            self._local = LocalSolver(self)
        return self._local

    def search_window(self, T_world_finger: np.ndarray | None, T_world_finger_next: np.ndarray | None
                      ) -> np.ndarray:
        """Half-widths of the DE search box about the previous motion, array, shape (6,)."""
        de = self.config.de
        return search_window(None if T_world_finger is None else np.asarray(T_world_finger)[:3, 3],
                             None if T_world_finger_next is None else np.asarray(T_world_finger_next)[:3, 3],
                             translation=de.translation_window, rotation=de.rotation_window)

    def most_likely_motion(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                           T_world_finger_next: np.ndarray, *, rng: np.random.Generator | None = None,
                           q_start: np.ndarray | None = None, T_world_finger: np.ndarray | None = None,
                           window_scale: float = 1.0) -> np.ndarray:
        """Minimise E(q) (eq. 12): with ``solver: local`` by the deterministic solver of
        predictors/physics/solver.py, with ``solver: de`` by differential evolution (predictors/de.py).

        The search box is centred on ``q_start`` (default: the previous motion, which warm-starts the
        population); zero motion and ``q_start`` are always in the first population, and the answer is
        never worse than either.

        Args:
            T_world_object: array, shape (4, 4).
            T_world_object_prev: array, shape (4, 4).
            T_world_finger_next: array, shape (4, 4).
            rng: the random generator of the DE (required with ``solver: de``).
            q_start: array, shape (6,), where to centre the search.
            T_world_finger: array, shape (4, 4), the finger now (widens the window by its step).
            window_scale: widens the search box by this factor.

        Returns:
            array, shape (6,).
        """
        if self.config.solver == "local":  # deterministic: rng unused (predictors/physics/solver.py)
            return self.local_solver().minimise(T_world_object, T_world_object_prev, T_world_finger_next,
                                                q_start=q_start, T_world_finger=T_world_finger,
                                                window_scale=window_scale)[0]
        if rng is None:
            raise ValueError("solver: de needs a random generator")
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

        # half of the population near the warm start (rows 2 to P/2), besides zero motion and the start itself
        X0 = initial_population(q_start, half, size=de.population, near=slice(2, de.population // 2), rng=rng)
        X, fx = minimise(f, X0, lo, hi, rng=rng, F=de.F, CR=de.CR, generations=de.generations,
                         stop=SpreadBelow(de.tol))
        i = int(np.argmin(fx))
        x, best = X[i].copy(), float(fx[i])
        for _ in range(de.polish):
            x, best = polish_axes(f, x, best, lo, hi)
        return x, best


def _one_pose(T: np.ndarray) -> np.ndarray | None:
    """The pose of an array of poses that are all the same (array, shape (4, 4)), or None when they differ."""
    T = np.asarray(T, dtype=float)
    if T.ndim == 2:
        return T
    flat = T.reshape(-1, 16)
    return flat[0].reshape(4, 4) if np.all(flat == flat[0]) else None
