"""Training poses for the steps a trial does not know: the steady motion between its known poses.

A real log may know the object's pose at the start and the end of a push only (Zhou et al.'s evaluation logs
of the MIT push dataset, docs/import.md). The learned experts learn from one step at a time, so they need a
pose at every step. A slow push with the finger's velocity constant is nearly quasi-static and steady: after
the finger first touches, the object turns about a fixed point of its own frame at a constant rate. So
between two known poses the object rests until the finger reaches its outline (found at the earlier known
pose from the finger's path alone) and then moves with one constant body twist to the later pose:
``T_world_object(s) = T_world_a @ expm(s * logm(inv(T_world_a) @ T_world_b))``, s from 0 to 1 linearly in
time. What it costs where every pose is known is measured in docs/poe.md ("Learning from the first and last
poses").
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import trimesh

from predictors.formats.trial import Trial
from predictors.se3 import invert_transform, transform_points

#: m: the finger counts as touching once its surface is this close to the object's (motion capture and the
#: importer's shift leave gaps of a fraction of a millimetre where the finger already pushes).
TOUCH_TOLERANCE = 1e-3


def first_touch(mesh: trimesh.Trimesh, T_world_object: np.ndarray, p_world_finger: np.ndarray, *,
                radius: float, tolerance: float = TOUCH_TOLERANCE) -> int | None:
    """The first of a finger's positions at which it touches the object held at one pose.

    Args:
        mesh: the object's mesh in its own frame.
        T_world_object: array, shape (4, 4), the object's pose.
        p_world_finger: array, shape (N, 3), the centre of the finger's touching part (tip sphere, or the
            probe cylinder's point at the object's height).
        radius: that part's radius, m.
        tolerance: m, see :data:`TOUCH_TOLERANCE`.

    Returns:
        the index into ``p_world_finger``, or None when it never comes that close.
    """
    p_object_finger = transform_points(invert_transform(T_world_object), p_world_finger)
    depth = trimesh.proximity.signed_distance(mesh, p_object_finger)  # > 0 inside
    touching = np.flatnonzero(-depth - radius <= tolerance)
    return int(touching[0]) if len(touching) else None


def steady_ground_truth(trial: Trial, *, radius: float, tolerance: float = TOUCH_TOLERANCE) -> np.ndarray:
    """The trial's object pose at every step: the known ones, and the steady motion between them.

    Between known steps a < b the object stays at its pose of step a until the first step c >= a at which the
    finger touches it there (:func:`first_touch`; c = a if it never does, as when the finger's path is off), and
    from c to b it moves with the constant body twist that takes it from its pose at a to its pose at b.

    Args:
        trial: a trial with its object.txt (every step, or those of meta.json's ``ground_truth_steps``).
        radius: the radius of the finger's touching part, m.
        tolerance: m, see :data:`TOUCH_TOLERANCE`.

    Returns:
        array, shape (T+1, 4, 4), ``T_world_object``; equal to the known poses at their steps.
    """
    steps, T_known = trial.known_ground_truth()
    if trial.ground_truth_complete:
        return T_known
    p_world_finger = trial.T_world_finger[:, :3, 3]
    T_world_object = np.empty((trial.steps + 1, 4, 4))
    for (a, b), T_world_a, T_world_b in zip(zip(steps[:-1], steps[1:]), T_known[:-1], T_known[1:]):
        touch = first_touch(trial.mesh, T_world_a, p_world_finger[a:b + 1], radius=radius, tolerance=tolerance)
        c = a + (touch if touch is not None and a + touch < b else 0)
        twist = np.real(scipy.linalg.logm(invert_transform(T_world_a) @ T_world_b))
        s = np.clip((np.arange(a, b + 1) - c) / (b - c), 0.0, 1.0)
        T_world_object[a:b + 1] = T_world_a @ np.stack([scipy.linalg.expm(si * twist) for si in s])
        T_world_object[b] = T_world_b
    return T_world_object
