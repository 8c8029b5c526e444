"""A standing symmetric object's spin from one simulated step, for an object whose centre of mass is known.

No silhouette shows a uniformly coloured cylinder's spin about its axis; while it stands and the finger
pushes it, the spin is set mostly by where its centre of mass lies, off the axis by a few millimetres
(docs/track.md). The quasi-static rule (tracker/spin/quasi_static.py) cannot know that, nor can a
simulator that is not told it. Given the centre of mass — the object's calibration in
configs/objects/NAME.yaml — one step of a rigid-body simulation (the arm following its recorded joints)
started at the filter's estimate gives the spin. The simulation is injected
(:class:`tracker.simulation.TrialSimulation`, the motion model's own: tracker.tracking builds it in the world
``simulation.world`` of configs/tracking.yaml, the mis-tuned ``virtual`` one, with the calibrated centre of
mass; its wrong friction and masses, as an engineer would guess them, matter less than the centre of mass:
docs/track.md).

Every other step (lying, tipping, not touched) is :class:`tracker.spin.quasi_static.QuasiStaticSpin`'s.
"""

from __future__ import annotations

import numpy as np
import trimesh

from predictors.se3 import transform_from_rotation_translation, turn_about_vertical
from tracker.simulation import TrialSimulation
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
        simulation: one simulated step of the trial's push from a given pose (the world must carry the
            object's calibrated centre of mass).
    """

    def __init__(self, mesh: trimesh.Trimesh, base: QuasiStaticSpin, simulation: TrialSimulation) -> None:
        super().__init__(mesh, base.axis, base.p_object_centre, base.contact, base.fallback, mu=base.mu,
                         finger_mu=base.finger_mu, limits=base.limits, contact_gap=base.contact_gap,
                         tilt_limit=base.tilt_limit, lying_exit=base.lying_exit,
                         outline_points=base.outline_points, outline_band=base.outline_band,
                         moment_reach=base.moment_reach, moment_grid=base.moment_grid)
        self.simulation = simulation
        self._prev2: np.ndarray | None = None
        self.steps["simulated"] = 0

    def most_likely_spin(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                         T_world_object_prev2: np.ndarray, T_world_finger_prev: np.ndarray,
                         T_world_finger: np.ndarray) -> float:
        """As :meth:`tracker.spin.quasi_static.QuasiStaticSpin.most_likely_spin`."""
        self._prev2 = np.asarray(T_world_object_prev2, dtype=float)  # the simulation's starting velocity
        return super().most_likely_spin(T_world_object, T_world_object_prev, T_world_object_prev2,
                                        T_world_finger_prev, T_world_finger)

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
        T_next = self.simulation.step(starts[0], starts[1], T_world_finger_prev, T_world_finger, lift=False)
        return float(turn_about_vertical(T_next[:3, :3] @ starts[1][:3, :3].T))
