"""The spin of a rotationally symmetric object about its axis, which no silhouette shows: its symmetry axis
(symmetry), the quasi-static mechanics of pushing (quasi_static), and one simulated step (simulated).

Every spin model has the interface of :class:`SpinModel`; the motion model
(``tracker.motion.PhysicsMotion``) calls nothing else. A simulated spin is given its simulation
(``tracker.simulation.TrialSimulation``, the motion model's own) by whoever builds it (``tracker.tracking``):
the spin models themselves never import the simulator.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class SpinModel(Protocol):
    """Gives a symmetric object's unobservable spin its most likely value given the rest of the motion.

    Attributes:
        axis: array, shape (3,), the unit symmetry axis in the object frame.
        p_object_centre: array, shape (3,), a point on the axis, object frame.
    """

    axis: np.ndarray
    p_object_centre: np.ndarray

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
