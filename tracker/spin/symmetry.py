"""The spin of a rotationally symmetric object, which its silhouette cannot see.

Turning a cylinder about its own axis changes neither its silhouette nor (uniformly coloured) its shading,
so the observation leaves that spin where the motion model put it: at the spin of the *predicted*
motion. But the expert's prediction couples the spin with the translation (a finger that drags the
object's side either slides it or rolls it), and the observation then corrects the translation alone:
the tracks kept the spin of a cylinder that slid while the video showed one that rolled, and drifted by
20–30 mm (E_t counts the spin).

:class:`SpinConditioner` gives the spin its posterior instead: after each filter step, the spin about the
symmetry axis that minimises the expert's energy (eq. 13) given the *estimated* rest of the motion — the
most likely spin under p(spin | observed translation and tilt) ∝ p_Boltzmann(q), since the likelihood is
flat in it — and turns every particle by the same amount about its own axis, which leaves every particle's
likelihood as it was. On 20 development cylinders (seed 102), with the silhouette erosion in place, the
tracks never lost rose from 13 to 17 of 20 (``spin.condition`` in configs/tracking.yaml).
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from predictors.geometry import inside_mesh
from predictors.se3 import rotation_from_rotvec
from predictors.se3 import transform_from_rotation_translation


def symmetry_axis_from_mesh(mesh: trimesh.Trimesh, *, rng: np.random.Generator, points: int,
                            tolerance: float) -> np.ndarray | None:
    """The axis about which the mesh is rotationally symmetric, if it has one.

    The candidates are the principal axes of inertia through the volume centroid; an axis counts when
    turning the solid by 37°, 71° and 113° about it changes which of ``points`` random points lie inside
    for at most ``tolerance`` of the points inside (configs/tracking.yaml ``spin.symmetry_points``,
    ``spin.symmetry_tolerance``; what they give: docs/track.md).

    Args:
        mesh: a closed mesh.
        rng: draws the test points.
        points: how many test points, uniform in a cube about the centroid as wide as the mesh's diagonal.
        tolerance: the largest share of disagreeing points.

    Returns:
        array, shape (3,), a unit axis in the mesh frame (through ``mesh.center_mass``), or None.
    """
    centre = np.asarray(mesh.center_mass, dtype=float)
    lo, hi = mesh.bounds
    half = 0.5 * float(np.linalg.norm(hi - lo))
    p = centre + rng.uniform(-half, half, size=(points, 3))
    inside = inside_mesh(mesh, p)
    if not inside.any():
        return None
    for axis in np.asarray(mesh.principal_inertia_vectors, dtype=float):
        axis = axis / np.linalg.norm(axis)
        worst = 0.0
        for angle in np.radians([37.0, 71.0, 113.0]):
            turned = centre + (p - centre) @ rotation_from_rotvec(angle * axis).T
            worst = max(worst, float(np.mean(inside_mesh(mesh, turned) != inside)) / float(np.mean(inside)))
            if worst > tolerance:
                break
        if worst <= tolerance:
            return axis if axis[np.argmax(np.abs(axis))] > 0 else -axis  # one sign: its largest entry positive
    return None


def spin_transforms(axis: np.ndarray, p_object_centre: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Body-frame transforms that turn the object about its own axis through a point.

    Args:
        axis: array, shape (3,), unit, object frame.
        p_object_centre: array, shape (3,), a point on the axis, object frame.
        angle: array, shape (S,), radians.

    Returns:
        array, shape (S, 4, 4): ``T_object_turned``, so that ``T_world_object @ T_object_turned`` is the
        turned pose.
    """
    R = rotation_from_rotvec(np.atleast_1d(angle)[:, None] * np.asarray(axis, dtype=float))
    return transform_from_rotation_translation(R, p_object_centre - R @ p_object_centre)


def spin_between(T_world_a: np.ndarray, T_world_b: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The turn about a symmetric object's own axis that takes pose a closest to pose b (its twist).

    The relative rotation R_a_b = R_a^T R_b splits into a swing (which tilts the axis) and a twist about
    it; the twist is the part the silhouette of a symmetric object cannot see.

    Args:
        T_world_a, T_world_b: array, shape (N, 4, 4).
        axis: array, shape (3,), unit, object frame.

    Returns:
        array, shape (N,), radians in (-pi, pi]: ``T_world_a @ spin_transforms(axis, c, twist)`` has
        pose b's spin.
    """
    R_a_b = np.swapaxes(T_world_a[:, :3, :3], -1, -2) @ T_world_b[:, :3, :3]
    quat = Rotation.from_matrix(R_a_b).as_quat()  # (x, y, z, w)
    twist = 2.0 * np.arctan2(quat[:, :3] @ np.asarray(axis, dtype=float), quat[:, 3])
    return (twist + np.pi) % (2.0 * np.pi) - np.pi


def with_spin_of(T_world_a: np.ndarray, T_world_b: np.ndarray, axis: np.ndarray,
                 p_object_centre: np.ndarray) -> np.ndarray:
    """Poses a, each turned about its own axis to have the spin of pose b (a's tilt and position kept).

    Args:
        T_world_a, T_world_b: array, shape (N, 4, 4).
        axis: array, shape (3,), unit, object frame.
        p_object_centre: array, shape (3,), a point on the axis, object frame.

    Returns:
        array, shape (N, 4, 4).
    """
    return T_world_a @ spin_transforms(axis, p_object_centre, spin_between(T_world_a, T_world_b, axis))


class SpinConditioner:
    """Sets the unobservable spin of a symmetric object to its most likely value given the rest of the motion.

    The energy uses the expert's own points. Their few table contacts have a centroid off the axis by
    millimetres, so the table's friction alone prefers one direction of spin (in one seed-0 draw, by
    0.015 rad per step for a cylinder pushed 1 mm per step). Axis-symmetric points (turned copies) remove
    that preference but made the development tracks worse (seeds 102 / 103: 7 and 10 of 20 never lost,
    against 18 and 13): a tracked cylinder tilted by 2–3°, touching the table on one side only, kept
    spinning after the push had ended. Why the random points do better is not understood.

    A :class:`tracker.spin.SpinModel`.

    Args:
        expert: the Boltzmann expert (``predictors.physics.PhysicsExpert``).
        axis: array, shape (3,), the symmetry axis in the object frame.
        p_object_centre: array, shape (3,), a point on it (object frame).
        window: radians, the search about the filter's own spin for the step.
        points: grid points per search (a coarse grid, then a fine one around its best).
    """

    def __init__(self, expert, axis: np.ndarray, p_object_centre: np.ndarray, *, window: float,
                 points: int) -> None:
        self.expert = expert
        self.axis = np.asarray(axis, dtype=float)
        self.p_object_centre = np.asarray(p_object_centre, dtype=float)
        self.window = float(window)
        self.points = int(points)

    def most_likely_spin(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                         T_world_object_prev2: np.ndarray, T_world_finger_prev: np.ndarray,
                         T_world_finger: np.ndarray) -> float:
        """The turn about the axis that makes the step from the previous pose least costly in the expert's
        energy (eq. 13); arguments and return as :meth:`tracker.spin.SpinModel.most_likely_spin`."""
        best, width = 0.0, self.window
        for _ in range(2):
            angle = best + np.linspace(-width, width, self.points)
            T_turned = T_world_object @ spin_transforms(self.axis, self.p_object_centre, angle)
            q = self.expert.motion_from_poses(T_world_object_prev, T_turned)  # (S, 6), eq. 13's q
            E = self.expert.energy(T_world_object_prev, T_world_object_prev2, T_world_finger, q,
                                   T_world_finger=T_world_finger_prev)
            best = float(angle[int(np.argmin(E))])
            width *= 2.0 / (self.points - 1)
        return best
