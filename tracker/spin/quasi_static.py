"""The spin of a pushed symmetric object, from the quasi-static mechanics of pushing on a table.

The silhouette cannot show a cylinder's spin about its axis, so the tracker must take it from mechanics,
given the translation the silhouette does show. When the push is slow enough for inertia not to matter
(quasi-static; Mason 1986):

- **Standing on an end, pushed by the finger.** The fingertip is a point contact: it cannot twist, so the
  table's Coulomb friction on the base has **zero moment about the contact point**, whether the finger
  sticks or slides. If the force the finger must then supply fits its friction cone (coefficient
  ``finger_mu``) for the motion that *rolls the object along the finger* (no slide at the contact), the
  finger sticks and that is the spin; otherwise it slides, and the zero-moment condition alone fixes the
  spin.
- **Lying on its side.** It rolls on the table without slipping.

The table's normal pressure is not uniform: the push, applied at height h, tips the pressure toward the
leading edge, moving its centre by h · F / (m g) = mu h in the push's direction when the object slides
(mu = C_f / g, the table friction the Boltzmann expert already assumes, configs/predictors/physics.yaml).
The support is the base's outline (its convex hull's boundary), where a rigid base on a rigid table
bears its load, with an exponential pressure profile whose centre sits at that shift.

Measured on the ground truth of the 40 development cylinders (docs/track.md, "The spin models on ground
truth"): summed over a trial, the spin of :class:`QuasiStaticSpin` with the friction cone deciding is off
by 0.25 rad on average, against 0.37 for always rolling, 0.36 for always the moment balance, 0.61 for the
Boltzmann expert's most likely spin (tracker/spin/symmetry.py) and 0.92 for no spin. Much of what is left
depends on the real cylinder's centre of mass, off its axis by millimetres and unknown to the tracker; an
object whose centre of mass is calibrated gets its standing spin from a simulation instead
(tracker/spin/simulated.py).
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from tracker.spin.symmetry import spin_between, spin_transforms


def support_outlines_from_mesh(mesh: trimesh.Trimesh, axis: np.ndarray, p_object_centre: np.ndarray, *,
                               points: int, band: float) -> tuple[np.ndarray, np.ndarray]:
    """The outlines of the two ends of the mesh along an axis, where it stands on the table.

    Args:
        mesh: the object's mesh, object frame.
        axis: array, shape (3,), unit, object frame.
        p_object_centre: array, shape (3,), a point on the axis.
        points: points per outline, evenly spaced along it.
        band: metres: vertices this close to an end count as that end's.

    Returns:
        p_object_low, p_object_high: array, shape (points, 3), the outline of the end at the lowest and
        the highest position along ``axis``, object frame.
    """
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    v = np.asarray(mesh.vertices, dtype=float) - p_object_centre
    s = v @ a
    outlines = []
    for end in (s.min(), s.max()):
        xy = np.stack([v @ e1, v @ e2], axis=1)[np.abs(s - end) <= band]
        hull = xy[ConvexHull(xy).vertices]  # counter-clockwise
        edges = np.roll(hull, -1, axis=0) - hull
        length = np.linalg.norm(edges, axis=1)
        at = np.linspace(0.0, length.sum(), points, endpoint=False)
        k = np.searchsorted(np.cumsum(length), at, side="right")
        start = np.concatenate([[0.0], np.cumsum(length)[:-1]])
        p = hull[k] + edges[k] * ((at - start[k]) / length[k])[:, None]
        outlines.append(p_object_centre + end * a + p[:, :1] * e1 + p[:, 1:] * e2)
    return outlines[0], outlines[1]


def pressure_with_centre(p_support: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """Positive weights on support points whose weighted mean is moved by ``shift`` from their mean.

    An exponential profile, w ∝ exp(beta · p), with beta found by bisection; a shift beyond 97 % of the
    support's reach is clipped there (the object would be tipping over that edge).

    Args:
        p_support: array, shape (K, 2), horizontal positions about their mean.
        shift: array, shape (2,), metres.

    Returns:
        array, shape (K,), summing to 1.
    """
    length = float(np.linalg.norm(shift))
    if length < 1e-9:
        return np.full(len(p_support), 1.0 / len(p_support))
    along = p_support @ (shift / length)
    target = min(length, 0.97 * float(along.max()))
    lo, hi = 0.0, 50.0 / max(float(along.max()), 1e-9)
    for _ in range(50):
        beta = 0.5 * (lo + hi)
        w = np.exp(beta * (along - along.max()))
        if w @ along / w.sum() < target:
            lo = beta
        else:
            hi = beta
    return w / w.sum()


def rolling_spin(d: np.ndarray, u: np.ndarray, p_contact: np.ndarray) -> float:
    """The spin for which the object rolls on the finger: no sliding at the contact.

    Args:
        d: array, shape (2,), the base's translation in the step.
        u: array, shape (2,), the finger's.
        p_contact: array, shape (2,), the contact point relative to the base's centre.

    Returns:
        radians per step, about the vertical.
    """
    r = float(np.linalg.norm(p_contact))
    tangent = np.array([-p_contact[1], p_contact[0]]) / r  # z × the contact's direction
    return float(tangent @ (u - d)) / r


def sticks(d: np.ndarray, omega: float, p_contact: np.ndarray, p_support: np.ndarray, weight: np.ndarray, *,
           finger_mu: float) -> bool:
    """Whether the finger can hold the push force of the motion (d, omega) inside its friction cone.

    The finger's force balances the table's friction, sum_i w_i v_i / |v_i| (times mu m g, which cancels);
    the finger sticks when its tangential part is at most ``finger_mu`` times its push into the object.

    Args:
        d, omega: the motion (array, shape (2,); radians per step).
        p_contact, p_support, weight: as :func:`spin_from_moment_balance`.
        finger_mu: the finger's friction coefficient.
    """
    v = d + omega * np.stack([-p_support[:, 1], p_support[:, 0]], axis=1)
    force = weight @ (v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12))
    inward = -p_contact / float(np.linalg.norm(p_contact))
    push = float(force @ inward)
    return push > 0.0 and abs(float(force @ np.array([-inward[1], inward[0]]))) <= finger_mu * push


def spin_from_moment_balance(d: np.ndarray, p_contact: np.ndarray, p_support: np.ndarray, weight: np.ndarray,
                             *, reach: float, grid: int, near: float = 0.0) -> float:
    """The spin for which the table's friction has no moment about the finger's contact point.

    Velocities per unit step of the support points are ``d + omega z × p``; their friction directions are
    the unit velocities, weighted by the pressure. The moment about the contact, as a function of omega, is
    found on a grid and its zero crossing nearest ``near`` refined linearly.

    Args:
        d: array, shape (2,), the base's translation in the step (world horizontal), metres.
        p_contact: array, shape (2,), the finger's contact point, relative to the base's centre.
        p_support: array, shape (K, 2), the support points, relative to the base's centre.
        weight: array, shape (K,), their share of the load.
        near: radians: among several zeros, the one nearest this.
        reach: radians: the grid covers near ± reach.
        grid: grid points.

    Returns:
        radians per step, about the vertical (counter-clockwise seen from above).
    """
    omega = near + np.linspace(-reach, reach, grid)
    z_cross_p = np.stack([-p_support[:, 1], p_support[:, 0]], axis=1)
    v = d[None, None, :] + omega[:, None, None] * z_cross_p[None]  # (G, K, 2)
    u = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
    arm = p_support - p_contact
    moment = (weight * (arm[:, 0] * u[..., 1] - arm[:, 1] * u[..., 0])).sum(axis=-1)  # (G,)
    crossing = np.nonzero(np.diff(np.sign(moment)) != 0)[0]
    if len(crossing) == 0:
        return float(omega[np.argmin(np.abs(moment))])
    i = crossing[np.argmin(np.abs(omega[crossing] - near))]
    a, b = omega[i], omega[i + 1]
    return float(a - moment[i] * (b - a) / (moment[i + 1] - moment[i]))


LIMITS = ("cone", "mean")


class QuasiStaticSpin:
    """Gives a symmetric object the spin that slow pushing on a table gives it, where that is known.

    - Standing on an end (axis within ``tilt_limit`` of the vertical) with the finger touching it, given the
      estimated translation: with ``limits="cone"`` it rolls on the finger when the push force fits the
      finger's friction cone (:func:`sticks`), else the spin of :func:`spin_from_moment_balance`; with
      ``limits="mean"`` the mean of those two spins.
    - Lying on its side (axis within ``tilt_limit`` of the horizontal, or, once lying, within
      ``lying_exit``): it rolls on the table without slipping (:func:`rolling_on_table_spin`).
    - Otherwise (no contact, tipping over, falling) ``fallback``'s spin, the Boltzmann expert's most likely;
      for a tipping step (neither standing nor lying) searched about the step without twist (a tip about
      the rim), so that the result does not depend on the twist the filter's proposals gave the estimate.

    A :class:`tracker.spin.SpinModel` (:class:`tracker.spin.simulated.SimulatedSpin` simulates the standing
    spin instead).

    Args:
        mesh: the object's mesh.
        axis: array, shape (3,), the symmetry axis, object frame.
        p_object_centre: array, shape (3,), a point on it.
        contact: the finger's contact with the surface (``predictors.physics.finger_contact.FingerContact``).
        fallback: the conditioner for every other step.
        mu: the table's friction coefficient, for the pressure's shift.
        finger_mu: the finger's friction coefficient, for whether the finger sticks (``limits="cone"``).
        limits: how the standing spin is chosen between its two limits, rolling on the finger and the
            zero-moment spin: ``"cone"``, the one the finger's friction cone allows; ``"mean"``, their mean.
        contact_gap: metres: a finger this far from the surface still touches it (tracked poses are off
            by millimetres).
        tilt_limit: radians.
        lying_exit: radians: an object found lying counts as lying until its axis rises this far above the
            horizontal. Nothing holds a cylinder a few degrees off its side, but a fast-rolling one's
            estimate wobbles by 5–7°, and a step classed as tipping loses the roll (docs/track.md).
        outline_points, outline_band: the support's outline (:func:`support_outlines_from_mesh`'s ``points``
            and ``band``).
        moment_reach, moment_grid: the zero-moment spin's search (:func:`spin_from_moment_balance`'s
            ``reach`` and ``grid``).
    """

    def __init__(self, mesh: trimesh.Trimesh, axis: np.ndarray, p_object_centre: np.ndarray, contact, fallback, *,
                 mu: float, finger_mu: float, limits: str, contact_gap: float, tilt_limit: float,
                 lying_exit: float, outline_points: int, outline_band: float, moment_reach: float,
                 moment_grid: int) -> None:
        if limits not in LIMITS:
            raise ValueError(f"limits must be one of {', '.join(LIMITS)}, got {limits!r}")
        self.limits = limits
        self.axis = np.asarray(axis, dtype=float)
        self.p_object_centre = np.asarray(p_object_centre, dtype=float)
        self.p_object_vertices = np.asarray(mesh.vertices, dtype=float)
        self.contact = contact
        self.fallback = fallback
        self.mu = float(mu)
        self.finger_mu = float(finger_mu)
        self.contact_gap = float(contact_gap)
        self.tilt_limit, self.lying_exit = float(tilt_limit), float(lying_exit)
        self.sin_tilt_limit = float(np.sin(tilt_limit))
        self.cos_tilt_limit = float(np.cos(tilt_limit))
        self.sin_lying_exit = float(np.sin(lying_exit))
        self.outline_points, self.outline_band = int(outline_points), float(outline_band)
        self.moment_reach, self.moment_grid = float(moment_reach), int(moment_grid)
        self._lying = False  # the last step's estimate lay on its side
        self.p_object_outlines = support_outlines_from_mesh(mesh, self.axis, self.p_object_centre,
                                                            points=self.outline_points, band=self.outline_band)
        # steps per regime, for the record
        self.steps = {"rolls on the finger": 0, "slides on the finger": 0, "between the limits": 0,
                      "rolls on the table": 0, "fallback": 0}

    def most_likely_spin(self, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                         T_world_object_prev2: np.ndarray, T_world_finger_prev: np.ndarray,
                         T_world_finger: np.ndarray) -> float:
        """The turn about the axis of ``T_world_object`` that gives the step its quasi-static spin.

        Arguments and return as :meth:`tracker.spin.SpinModel.most_likely_spin`.
        """
        T, T_prev = np.asarray(T_world_object, dtype=float), np.asarray(T_world_object_prev, dtype=float)
        up, up_prev = T[:3, :3] @ self.axis, T_prev[:3, :3] @ self.axis
        p_world_axis = T[:3, :3] @ self.p_object_centre + T[:3, 3]
        p_world_axis_prev = T_prev[:3, :3] @ self.p_object_centre + T_prev[:3, 3]
        d = p_world_axis - p_world_axis_prev
        R_step = T[:3, :3] @ T_prev[:3, :3].T
        rise = max(abs(up[2]), abs(up_prev[2]))  # the sine of the axis's elevation, the larger of the two
        self._lying = rise <= (self.sin_lying_exit if self._lying else self.sin_tilt_limit)
        if float(np.linalg.norm(d[:2])) > 1e-7:
            if self._lying:
                self.steps["rolls on the table"] += 1
                p_world = self.p_object_vertices @ T_prev[:3, :3].T + T_prev[:3, 3]
                radius = float(p_world_axis_prev[2] - p_world[:, 2].min())
                omega = rolling_on_table_spin(d, up, radius)
                return omega - _turn_about(R_step, up)
            if min(abs(up[2]), abs(up_prev[2])) >= self.cos_tilt_limit:
                omega_now = _turn_about(R_step, np.array([0.0, 0.0, 1.0]))
                omega = self._standing_spin(T_prev, T_world_finger_prev, T_world_finger, p_world_axis_prev, d[:2],
                                            omega_now)
                if omega is not None:
                    return (omega - omega_now) / float(up[2])
        self.steps["fallback"] += 1
        if not self._lying and min(abs(up[2]), abs(up_prev[2])) < self.cos_tilt_limit:
            # Tipping: the fallback searches a narrow window, so centre it on the step without twist (a tip
            # about its rim), not on the proposals' twist, which nothing observes and the filter's widened
            # retry draws from a box a radian wide (seed-103 trial 10: one turn of 1.0 rad, kept while it lay)
            twist = float(spin_between(T_prev[None], T[None], self.axis)[0])
            T_swing = T @ spin_transforms(self.axis, self.p_object_centre, np.array([-twist]))[0]
            return -twist + self.fallback.most_likely_spin(T_swing, T_prev, T_world_object_prev2,
                                                           T_world_finger_prev, T_world_finger)
        return self.fallback.most_likely_spin(T, T_prev, T_world_object_prev2, T_world_finger_prev, T_world_finger)

    def _standing_spin(self, T_prev: np.ndarray, T_world_finger_prev: np.ndarray, T_world_finger: np.ndarray,
                       p_world_axis_prev: np.ndarray, d: np.ndarray, omega_now: float) -> float | None:
        """The spin about the vertical of an object standing on an end, or None when the finger is not touching."""
        depth, p_object_contact, _ = self.contact.contact(T_prev, T_world_finger_prev)
        if float(depth) < -self.contact_gap:
            return None
        # the end that stands on the table: the outline lower in the world
        p_world_ends = [p @ T_prev[:3, :3].T + T_prev[:3, 3] for p in self.p_object_outlines]
        p_world_support = min(p_world_ends, key=lambda p: float(p[:, 2].mean()))
        p_world_contact = T_prev[:3, :3] @ p_object_contact + T_prev[:3, 3]
        o = p_world_axis_prev[:2]
        height = float(p_world_contact[2] - p_world_support[:, 2].mean())
        p_support = p_world_support[:, :2] - o
        weight = pressure_with_centre(p_support - p_support.mean(axis=0),
                                      self.mu * max(height, 0.0) * d / np.linalg.norm(d))
        p_contact = p_world_contact[:2] - o
        u = (T_world_finger[:3, 3] - T_world_finger_prev[:3, 3])[:2]
        omega = rolling_spin(d, u, p_contact)
        if self.limits == "mean":
            self.steps["between the limits"] += 1
            return 0.5 * (omega + self._zero_moment_spin(d, p_contact, p_support, weight, omega_now))
        if sticks(d, omega, p_contact, p_support, weight, finger_mu=self.finger_mu):
            self.steps["rolls on the finger"] += 1
            return omega
        self.steps["slides on the finger"] += 1
        return self._zero_moment_spin(d, p_contact, p_support, weight, omega_now)

    def _zero_moment_spin(self, d: np.ndarray, p_contact: np.ndarray, p_support: np.ndarray, weight: np.ndarray,
                          near: float) -> float:
        """:func:`spin_from_moment_balance` with this model's search."""
        return spin_from_moment_balance(d, p_contact, p_support, weight, near=near, reach=self.moment_reach,
                                        grid=self.moment_grid)


def rolling_on_table_spin(d: np.ndarray, axis: np.ndarray, radius: float) -> float:
    """The turn about a lying object's axis that rolls it on the table without slipping.

    The line it touches the table along lies ``radius`` below the axis; rolling leaves it at rest, so the
    axis's motion across itself is ``omega (axis × z) radius``.

    Args:
        d: array, shape (3,), the axis point's translation in the step.
        axis: array, shape (3,), the (nearly horizontal) axis, world frame.
        radius: metres, the axis's height above the table.

    Returns:
        radians per step, about ``axis``.
    """
    across = np.cross(axis, [0.0, 0.0, 1.0])
    return float(d @ across) / (max(radius, 1e-6) * float(across @ across))


def _turn_about(R: np.ndarray, axis: np.ndarray) -> float:
    """The angle of rotation ``R`` about a unit ``axis`` (its rotation vector's component along it)."""
    return float(Rotation.from_matrix(R).as_rotvec() @ axis)
