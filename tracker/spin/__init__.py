"""The spin of a rotationally symmetric object about its axis, which no silhouette shows: its symmetry axis
(symmetry), the quasi-static mechanics of pushing (quasi_static), and one simulated step (simulated).

Every spin model has the interface of :class:`SpinModel`; the motion model
(``tracker.motion.PhysicsMotion``) calls nothing else. A simulated spin is given its simulator
(:class:`StepSimulator`, e.g. ``sim.step.StepSimulator``) by whoever builds it (``tracker.tracking``): the
spin models themselves never import the simulator.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class SpinModel(Protocol):
    """Gives a symmetric object's unobservable spin its most likely value given the rest of the motion.

    Attributes:
        axis: array, shape (3,), the unit symmetry axis in the object frame.
        p_object_centre: array, shape (3,), a point on the axis, object frame.
        simulates: whether :meth:`simulated_step` can run (only a spin model with a simulator).
    """

    axis: np.ndarray
    p_object_centre: np.ndarray
    simulates: bool

    def most_likely_spin(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                         T_world_object_prev2: np.ndarray, T_world_finger_prev: np.ndarray,
                         T_world_finger: np.ndarray) -> float:
        """The turn about the axis of ``T_world_object`` that makes the step from the previous pose most likely.

        Args:
            T_world_object: array, shape (4, 4), the filter's estimate now (t).
            T_world_object_prev, T_world_object_prev2: array, shape (4, 4), at t − 1 and t − 2.
            T_world_finger_prev, T_world_finger: array, shape (4, 4), the finger at t − 1 and t.

        Returns:
            radians: ``T_world_object @ spin_transforms(axis, centre, [angle])[0]`` is the most likely pose.
        """
        ...

    def simulated_step(self, T_world_object_prev: np.ndarray, T_world_object: np.ndarray,
                       T_world_finger_prev: np.ndarray, T_world_finger: np.ndarray) -> np.ndarray:
        """The pose one simulated step after ``T_world_object``, array, shape (4, 4).

        Raises:
            ValueError: the spin model has no simulator (``simulates`` is false).
        """
        ...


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


def no_simulator(model: object) -> ValueError:
    """The error a spin model without a simulator raises from ``simulated_step``."""
    return ValueError(f"{type(model).__name__} has no simulator: only a simulated spin (tracker.spin.simulated)"
                      " has one")
