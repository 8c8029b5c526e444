"""One simulated step of the tracked push, from wherever the filter's estimate is: for any object.

The Boltzmann expert is quasi-static: it has no inertia, so past its tipping point an object falls the
whole way in one of its steps, and it topples what slides or the reverse when its friction and the
object's hidden centre of mass disagree with the world's (docs/track.md, "Falls"). A rigid-body
simulation has the inertia, and the finger holding a leaning object. :class:`TrialSimulation` runs one
step of it from a given pose and velocity, the arm following the trial's recorded joints; the motion
model proposes around that step besides the expert's (tracker/motion.py), and a symmetric object with a
calibrated centre of mass takes its standing spin from it (tracker/spin/simulated.py).

The simulator is injected (:class:`StepSimulator`, ``sim.step.StepSimulator``), built in one place
(``tracker.tracking.trial_simulation``), so this module never imports pybullet. :func:`support_tilt`
says when the object is off every face it could rest on, the cheap test of when a simulated step is
worth its cost.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import trimesh


class StepSimulator(Protocol):
    """One step of a trial's push in a rigid-body simulation, started wherever it is asked to start
    (``sim.step.StepSimulator``)."""

    def step(self, T_world_object_prev: np.ndarray, T_world_object: np.ndarray, q_arm: np.ndarray,
             q_arm_next: np.ndarray) -> np.ndarray:
        """The object's pose after one step from ``T_world_object`` (with the velocity of the step from
        ``T_world_object_prev``), the arm moving from joints ``q_arm`` (array, shape (5,)) to ``q_arm_next``.
        Array, shape (4, 4)."""
        ...

    def close(self) -> None:
        """Release the simulation."""
        ...


class TrialSimulation:
    """Steps of one trial's push, simulated from given object poses.

    Args:
        simulator: steps the push (``sim.step.StepSimulator``); this closes it.
        mesh: the object's mesh (to keep a started pose out of the table).
        T_world_finger: array, shape (T+1, 4, 4), the trial's finger poses.
        joints: array, shape (T+1, 5), the arm's joints at those steps.

    Attributes:
        calls: simulated steps so far, for the record.
    """

    def __init__(self, simulator: StepSimulator, mesh: trimesh.Trimesh, T_world_finger: np.ndarray,
                 joints: np.ndarray) -> None:
        self.simulator = simulator
        self.p_object_vertices = np.asarray(mesh.vertices, dtype=float)
        self.p_world_finger = np.asarray(T_world_finger, dtype=float)[:, :3, 3]
        self.joints = np.asarray(joints, dtype=float)
        if len(self.joints) != len(self.p_world_finger):
            raise ValueError(f"{len(self.joints)} joint rows for {len(self.p_world_finger)} finger poses")
        self.calls = 0

    def close(self) -> None:
        """Release the simulator (also done when this is collected)."""
        self.simulator.close()

    def __del__(self) -> None:
        simulator = getattr(self, "simulator", None)
        if simulator is not None:
            simulator.close()

    def step(self, T_world_object_prev: np.ndarray, T_world_object: np.ndarray, T_world_finger_prev: np.ndarray,
             T_world_finger: np.ndarray, *, lift: bool = True) -> np.ndarray:
        """The pose one simulated step after ``T_world_object``, array, shape (4, 4).

        Started as it is (standing, tipping, lying) with the velocity of the step from
        ``T_world_object_prev``; with ``lift``, both poses are first raised by as much as the second sinks
        into the table (an estimate is off by millimetres, and a simulator would shoot a sunk object out).
        The arm moves through the trial step whose finger poses are ``T_world_finger_prev`` and
        ``T_world_finger``: its joints are looked up by them.
        """
        T_prev, T = np.array(T_world_object_prev, dtype=float), np.array(T_world_object, dtype=float)
        if lift:
            sink = -float((self.p_object_vertices @ T[:3, :3].T + T[:3, 3])[:, 2].min())
            if sink > 0:
                T_prev[2, 3] += sink
                T[2, 3] += sink
        miss = (np.linalg.norm(self.p_world_finger[1:] - np.asarray(T_world_finger)[:3, 3], axis=1)
                + np.linalg.norm(self.p_world_finger[:-1] - np.asarray(T_world_finger_prev)[:3, 3], axis=1))
        k = int(np.argmin(miss)) + 1
        self.calls += 1
        return self.simulator.step(T_prev, T, self.joints[k - 1], self.joints[k])


def support_normals_from_mesh(mesh: trimesh.Trimesh) -> np.ndarray:
    """The outward normals of the faces of the mesh's convex hull (the faces it can rest on), unique.

    Returns:
        array, shape (F, 3), unit, object frame.
    """
    normals = np.asarray(mesh.convex_hull.face_normals, dtype=float)
    return np.unique(np.round(normals, 9), axis=0)


def support_tilt(R_world_object: np.ndarray, n_object_faces: np.ndarray) -> np.ndarray:
    """How far a pose is from resting on a face of its hull: the angle between the most downward face
    normal and straight down.

    0 for a box on any of its faces, the tilt while it tips over an edge, about half the angle between
    two facets for a polygonal cylinder on its side.

    Args:
        R_world_object: array, shape (..., 3, 3).
        n_object_faces: array, shape (F, 3), :func:`support_normals_from_mesh`.

    Returns:
        array, shape (...,), radians.
    """
    down = -np.einsum("...j,fj->...f", np.asarray(R_world_object)[..., 2, :], n_object_faces)
    return np.arccos(np.clip(down.max(axis=-1), -1.0, 1.0))
