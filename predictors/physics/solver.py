"""The deterministic minimiser of eq. 12 (``solver: local`` in configs/predictors/physics.yaml).

Each step minimises the same energy as the differential evolution (E_a + E_g + E_f + E_r, eq. 13-17, over
the same particles, in the same search box about the previous motion) by damped Newton steps from three
starts: zero motion, the previous motion (a warm start), and following the finger's translation. Each
start is refined on the energy smoothed by a width that shrinks from 1 mm to 10 nm (hinges and lengths,
predictors/physics/kernels.py), every step stopped at the first new contact; the answer is the lowest exact
energy found, the starts included. Nothing is drawn at random: the answer is a function of the step's poses.

A step in which no particle can touch the finger is solved in the box without the finger's step (the finger
cannot push), and the same problem twice (an object at rest, the finger far) is answered from the last
solve: exactly the answer a new solve would give.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from predictors.errors import BadInput
from predictors.physics import kernels

if TYPE_CHECKING:
    from predictors.physics.expert import PhysicsExpert


class LocalSolver:
    """The deterministic minimiser for one :class:`predictors.physics.PhysicsExpert`.

    Args:
        expert: the expert (its particles, finger and constants).

    Attributes:
        evaluations: energy evaluations so far (for the benchmarks).
        solves: searches run; reused: steps answered from the last solve.
    """

    def __init__(self, expert: PhysicsExpert) -> None:
        config = expert.config
        if config.finger_model != "particles" or expert.surface_contact is not None:
            raise BadInput("physics configuration", "solver: local needs finger_model: particles "
                                                    "(the surface model's contact is not compiled; use solver: de)")
        self.expert = expert
        self._constants = {friction: kernels.pack_constants(config, expert.finger, finger_friction=friction)
                           for friction in (False, True)}
        self._scale = np.array([1.0, 1.0, 1.0] + [max(expert.radius, 1e-6)] * 3)
        self._smoothing = np.array(config.local.smoothing(), dtype=float)
        self._no_particles = np.zeros((0, 3))
        self._last: tuple[bytes, np.ndarray, float] | None = None
        self.evaluations = 0
        self.solves = 0
        self.reused = 0

    def minimise(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                 T_world_finger_next: np.ndarray, *, q_start: np.ndarray | None = None,
                 T_world_finger: np.ndarray | None = None, window_scale: float = 1.0) -> tuple[np.ndarray, float]:
        """The most likely motion (eq. 12) and its energy.

        Args:
            T_world_object: array, shape (4, 4), the object now.
            T_world_object_prev: array, shape (4, 4), one step ago.
            T_world_finger_next: array, shape (4, 4), the finger at t+1.
            q_start: array, shape (6,), the centre of the search box; the previous motion when None.
            T_world_finger: array, shape (4, 4), the finger now (friction with the finger, the box's width).
            window_scale: widens the search box by this factor.

        Returns:
            q: array, shape (6,). E: its energy.
        """
        ex = self.expert
        T = np.asarray(T_world_object, dtype=float)
        T_prev = np.asarray(T_world_object_prev, dtype=float)
        T_f_next = np.asarray(T_world_finger_next, dtype=float)
        q_start = ex.motion_from_poses(T_prev, T) if q_start is None else np.asarray(q_start, dtype=float)
        # first the box the finger cannot push in: if no particle can reach the finger there, that is the step
        half = ex.search_window(None, None) * window_scale
        ground, near_finger = ex.relevant_particles(T, T_f_next, reach=self._reach(q_start, half))
        if len(near_finger):
            half = ex.search_window(T_world_finger, T_f_next) * window_scale
            ground, near_finger = ex.relevant_particles(T, T_f_next, reach=self._reach(q_start, half))
            key = None
        else:
            key = T.tobytes() + T_prev.tobytes() + q_start.tobytes() + np.float64(window_scale).tobytes()
            if self._last is not None and self._last[0] == key:
                self.reused += 1
                return self._last[1].copy(), self._last[2]
        step = np.zeros(3) if T_world_finger is None else T_f_next[:3, 3] - np.asarray(T_world_finger, float)[:3, 3]
        starts = [np.zeros(6), q_start]
        if len(near_finger) and np.any(step):
            starts.append(np.concatenate([step, np.zeros(3)]))
        x = np.empty(6)
        E, n = kernels.solve(np.array(starts), q_start - half, q_start + half, self._scale, self._smoothing,
                             ex.config.local.iterations, ex.config.local.tie,
                             *self._step_data(T, T_prev, T_f_next, T_world_finger, ground, near_finger), x)
        self.evaluations += n
        self.solves += 1
        if key is not None:
            self._last = (key, x.copy(), float(E))
        return x, float(E)

    def _step_data(self, T: np.ndarray, T_prev: np.ndarray, T_f_next: np.ndarray, T_world_finger: np.ndarray | None,
                   ground: np.ndarray, near_finger: np.ndarray) -> tuple:
        """The kernels' arguments of one step from D_ground to m_com (predictors.physics.kernels.evaluate)."""
        ex = self.expert
        R_now = T[:3, :3]
        D = ex._p_object_offsets @ R_now.T  # offsets from the centroid, world orientation
        c = ex.centroid(T)
        friction = T_world_finger is not None and ex.config.C_ff > 0 and len(near_finger) > 0
        step = np.zeros(3) if T_world_finger is None else T_f_next[:3, 3] - np.asarray(T_world_finger, float)[:3, 3]
        W_ground, m_com = ex.support(T, ground)
        return (np.ascontiguousarray(D[ground]),
                np.ascontiguousarray(D[near_finger]) if len(near_finger) else self._no_particles,
                c, c - ex.centroid(T_prev), T_prev[:3, :3] @ R_now.T, R_now @ ex._second_moment @ R_now.T,
                np.ascontiguousarray(T_f_next[:3, :3]), np.ascontiguousarray(T_f_next[:3, 3]), step,
                self._constants[friction], W_ground, m_com)

    def energies(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray, T_world_finger_next: np.ndarray,
                 q: np.ndarray, *, T_world_finger: np.ndarray | None = None) -> np.ndarray:
        """The exact E(q) (eq. 13) of each pose's candidates, compiled: :meth:`PhysicsExpert.energy` to rounding
        (about 1e-10 relative), several times faster for a few poses of many candidates.

        Args:
            T_world_object: array, shape (K, 4, 4), the poses now.
            T_world_object_prev: array, shape (K, 4, 4), one step ago.
            T_world_finger_next: array, shape (4, 4), the finger at t+1.
            q: array, shape (K, M, 6), each pose's candidates.
            T_world_finger: array, shape (4, 4), the finger at t (friction with the finger), or None.

        Returns:
            array, shape (K, M).
        """
        ex = self.expert
        T_f_next = np.asarray(T_world_finger_next, dtype=float)
        out = np.empty(q.shape[:2])
        for k in range(len(q)):
            T = np.asarray(T_world_object[k], dtype=float)
            Q = np.ascontiguousarray(q[k], dtype=float)
            reach = float(np.max(np.linalg.norm(Q[:, :3], axis=1) + ex.radius * np.linalg.norm(Q[:, 3:], axis=1)))
            ground, near_finger = ex.relevant_particles(T, T_f_next, reach=reach + 1e-4)
            out[k] = kernels.energies(Q, *self._step_data(T, np.asarray(T_world_object_prev[k], dtype=float), T_f_next,
                                                          T_world_finger, ground, near_finger))
        return out

    def _reach(self, q_start: np.ndarray, half: np.ndarray) -> float:
        """How far a motion in the box q_start ± half can move any particle, metres."""
        return float(np.linalg.norm(np.abs(q_start[:3]) + half[:3])
                     + np.linalg.norm(np.abs(q_start[3:]) + half[3:]) * self.expert.radius)
