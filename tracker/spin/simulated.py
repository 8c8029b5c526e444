"""A standing symmetric object's spin from one simulated step, for an object whose centre of mass is known.

No silhouette shows a uniformly coloured cylinder's spin about its axis; while it stands and the finger
pushes it, the spin is set mostly by where its centre of mass lies, off the axis by a few millimetres
(docs/track.md). The quasi-static rule (tracker/spin/quasi_static.py) cannot know that, nor can a
simulator that is not told it. Given the centre of mass — the object's calibration in
configs/objects/NAME.yaml — one step of a rigid-body simulation (the arm following its recorded joints)
started at the filter's estimate gives the spin. The simulator is injected (:class:`tracker.spin.StepSimulator`;
tracker.tracking builds a ``sim.step.StepSimulator`` of the world ``spin.world`` of configs/tracking.yaml, the
mis-tuned ``virtual`` one, whose wrong friction and masses, as an engineer would guess them, matter less than
the centre of mass: docs/track.md).

Every other step (lying, tipping, not touched) is :class:`tracker.spin.quasi_static.QuasiStaticSpin`'s. The same
simulator gives the filter's retry its proposal (:meth:`SimulatedSpin.simulated_step`,
``tracker.motion.PhysicsMotion.propose_simulated``).
"""

from __future__ import annotations

import numpy as np
import trimesh

from predictors.se3 import transform_from_rotation_translation, turn_about_vertical
from tracker.spin import StepSimulator
from tracker.spin.quasi_static import QuasiStaticSpin


class SimulatedSpin(QuasiStaticSpin):
    """QuasiStaticSpin with the standing spin, while the finger touches, from one simulated step.

    The simulation starts from the estimates at t − 2 and t − 1 (their difference is the velocity),
    levelled about the axis point with their turn about the vertical kept, set down on the table and
    moved to just touch the finger, since an estimate is off by millimetres and a simulator would
    otherwise begin with the object inside the finger or the table.

    Args:
        mesh: the object's mesh.
        base: the quasi-static conditioner whose axis, contact, constants and fallback this one shares.
        simulator: steps the trial's push in the world to simulate (``sim.step.StepSimulator``); this closes it.
        T_world_finger: array, shape (T+1, 4, 4), the finger's poses of the trial.
        joints: array, shape (T+1, 5), the arm's joints at those steps.
    """

    simulates = True

    def __init__(self, mesh: trimesh.Trimesh, base: QuasiStaticSpin, simulator: StepSimulator,
                 T_world_finger: np.ndarray, joints: np.ndarray) -> None:
        super().__init__(mesh, base.axis, base.p_object_centre, base.contact, base.fallback, mu=base.mu,
                         finger_mu=base.finger_mu, limits=base.limits, contact_gap=base.contact_gap,
                         tilt_limit=base.tilt_limit, lying_exit=base.lying_exit,
                         outline_points=base.outline_points, outline_band=base.outline_band,
                         moment_reach=base.moment_reach, moment_grid=base.moment_grid)
        self.simulator = simulator
        self.p_world_finger = np.asarray(T_world_finger, dtype=float)[:, :3, 3]
        self.joints = np.asarray(joints, dtype=float)
        if len(self.joints) != len(self.p_world_finger):
            raise ValueError(f"{len(self.joints)} joint rows for {len(self.p_world_finger)} finger poses")
        self._prev2: np.ndarray | None = None
        self.steps["simulated"] = 0

    def close(self) -> None:
        """Release the simulator (also done when this is collected)."""
        self.simulator.close()

    def __del__(self) -> None:
        simulator = getattr(self, "simulator", None)
        if simulator is not None:
            simulator.close()

    def most_likely_spin(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                         T_world_object_prev2: np.ndarray, T_world_finger_prev: np.ndarray,
                         T_world_finger: np.ndarray) -> float:
        """As :meth:`tracker.spin.quasi_static.QuasiStaticSpin.most_likely_spin`."""
        self._prev2 = np.asarray(T_world_object_prev2, dtype=float)  # the simulation's starting velocity
        return super().most_likely_spin(T_world_object, T_world_object_prev, T_world_object_prev2,
                                        T_world_finger_prev, T_world_finger)

    def simulated_step(self, T_world_object_prev: np.ndarray, T_world_object: np.ndarray,
                       T_world_finger_prev: np.ndarray, T_world_finger: np.ndarray) -> np.ndarray:
        """The pose one step after ``T_world_object`` in the simulation, array, shape (4, 4).

        Started as it is (tilted, toppling, lying), only lifted out of the table if an estimate sinks into
        it; the finger moves from ``T_world_finger_prev`` to ``T_world_finger``.
        """
        T_prev, T = np.array(T_world_object_prev, dtype=float), np.array(T_world_object, dtype=float)
        lift = -float((self.p_object_vertices @ T[:3, :3].T + T[:3, 3])[:, 2].min())
        if lift > 0:
            T_prev[2, 3] += lift
            T[2, 3] += lift
        return self._simulate(T_prev, T, T_world_finger_prev, T_world_finger)

    def _simulate(self, T_world_object_prev: np.ndarray, T_world_object: np.ndarray,
                  T_world_finger_prev: np.ndarray, T_world_finger: np.ndarray) -> np.ndarray:
        """One simulated step from these poses, the arm moving through the trial step whose finger poses
        are (k − 1, k): its joints are looked up by them. Array, shape (4, 4)."""
        miss = (np.linalg.norm(self.p_world_finger[1:] - T_world_finger[:3, 3], axis=1)
                + np.linalg.norm(self.p_world_finger[:-1] - T_world_finger_prev[:3, 3], axis=1))
        k = int(np.argmin(miss)) + 1
        return self.simulator.step(T_world_object_prev, T_world_object, self.joints[k - 1], self.joints[k])

    def _standing_spin(self, T_prev: np.ndarray, T_world_finger_prev: np.ndarray, T_world_finger: np.ndarray,
                       p_world_axis_prev: np.ndarray, d: np.ndarray, omega_now: float) -> float | None:
        depth, _, n_object = self.contact.contact(T_prev, T_world_finger_prev)
        if float(depth) < -self.contact_gap:
            return None
        self.steps["simulated"] += 1
        starts = []
        for T in (self._prev2, T_prev):  # levelled about the axis point, their turn about the vertical kept
            yaw = float(turn_about_vertical(T[:3, :3]))
            R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
            p_world_axis = T[:3, :3] @ self.p_object_centre + T[:3, 3]
            starts.append(transform_from_rotation_translation(R, p_world_axis - R @ self.p_object_centre))
        shift = np.zeros(3)
        shift[2] = -float((self.p_object_vertices @ starts[1][:3, :3].T + starts[1][:3, 3])[:, 2].min())
        n_world = (T_prev[:3, :3] @ n_object)[:2]
        if np.linalg.norm(n_world) > 1e-9:  # just touching the finger
            shift[:2] = -float(depth) * n_world / np.linalg.norm(n_world)
        for L in starts:
            L[:3, 3] += shift
        T_next = self._simulate(starts[0], starts[1], T_world_finger_prev, T_world_finger)
        return float(turn_about_vertical(T_next[:3, :3] @ starts[1][:3, :3].T))
