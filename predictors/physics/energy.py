"""The work terms of a candidate motion, eq. 14-17, over particles in the world frame.

Normalisation (see configs/predictors/physics.yaml): E_a and E_g are averaged over the N particles, as the
authors' early code did; E_f is averaged over the particles in contact with the table; E_r is a plain sum
over the penetrating particles (a constraint should not weaken as N grows).
"""

from __future__ import annotations

import numpy as np

from predictors.errors import BadInput
from predictors.formats.trial import FingerGeometry


def acceleration_energy(p_world_next: np.ndarray, p_world: np.ndarray, p_world_prev: np.ndarray, *,
                        C_a: float) -> np.ndarray:
    """E_a (eq. 14) divided by N: ``C_a · |mean_i (q v_i − 2 v_i + v_i,prev)|``.

    Only the particles' mean enters, so any set with the same centroids (e.g. the centroids alone,
    shape (..., 1, 3)) gives the same value.

    Args:
        p_world_next: array, shape (..., N, 3), the particles after the candidate motion.
        p_world: array, shape (..., N, 3), now.
        p_world_prev: array, shape (..., N, 3), one step ago.

    Returns:
        array, shape (...).
    """
    a = p_world_next.mean(axis=-2) - 2.0 * p_world.mean(axis=-2) + p_world_prev.mean(axis=-2)
    return C_a * np.sqrt(np.einsum("...i,...i->...", a, a))


def gravity_energy(p_world_next: np.ndarray, p_world: np.ndarray, *, C_g: float, gravity: float) -> np.ndarray:
    """E_g (eq. 15) divided by N: ``−C_g · mean_i G·(q v_i − v_i)`` with G = (0, 0, −gravity).

    Args:
        p_world_next: array, shape (..., N, 3).
        p_world: array, shape (..., N, 3).

    Returns:
        array, shape (...): lower for downward motions.
    """
    dz = (p_world_next[..., 2] - p_world[..., 2]).mean(axis=-1)
    return C_g * gravity * dz


def friction_energy(p_world_next: np.ndarray, p_world: np.ndarray, *, C_f: float, contact_distance: float,
                    tangential: bool = True, weights: np.ndarray | None = None, norm: float = 1.0) -> np.ndarray:
    """E_f (eq. 16) averaged over V_f: the sliding of the particles in contact with the table (z = 0).

    V_f holds the particles within ``contact_distance`` of the table now *or* after the motion (so a motion
    cannot escape friction by lifting and sliding in one step).

    With ``norm`` p > 1 the mean is a power mean, C_f (mean_i |slide_i|^p)^(1/p): the same for a slide
    without a turn, more for a turn. p = 1 is Coulomb's law summed over the support; p = 2 makes the
    friction of a planar motion (v, ω) about the centre of pressure C_f sqrt(|v|² + ω² mean |r|²), a
    quadratic limit surface's form (docs/physics.md, "The friction term's form").

    Args:
        p_world_next: array, shape (..., N, 3).
        p_world: array, shape (..., N, 3).
        C_f: the constant.
        contact_distance: metres.
        tangential: count only the horizontal part of each displacement (Coulomb friction).
        weights: array, shape (..., N), each particle's share of the support pressure
            (:func:`support_weights`); the mean over V_f is then weighted by it. Uniform when None.
        norm: the power mean's exponent p, at least 1.

    Returns:
        array, shape (...); 0 when no particle touches the table.
    """
    d = p_world_next - p_world
    if tangential:
        d = d[..., :2]
    slide = np.sqrt(np.einsum("...i,...i->...", d, d))
    contact = (p_world_next[..., 2] < contact_distance) | (p_world[..., 2] < contact_distance)
    w = contact.astype(float) if weights is None else np.where(contact, weights, 0.0)
    total = w.sum(axis=-1)
    total = np.where(total > 0.0, total, 1.0)
    if norm == 1.0:
        return C_f * (w * slide).sum(axis=-1) / total
    return C_f * ((w * slide ** norm).sum(axis=-1) / total) ** (1.0 / norm)


SUPPORT_REGULARISER = 1e-6  # m^2: added to the contact patch's covariance, so a line or point contact stays solvable


def support_weights(p_world: np.ndarray, p_world_com: np.ndarray | None, *, contact_distance: float,
                    rim: float) -> np.ndarray:
    """Each particle's share of the table's support pressure: the fitted family of docs/physics.md.

    Over the particles now within ``contact_distance`` of the table (the contact patch), with horizontal
    positions x_i: first a radial profile a_i = max(0, 1 + rim · (|x_i − x̄|² / mean |x − x̄|² − 1)) about
    the patch's centroid x̄ (``rim`` > 0 presses the rim harder, < 0 the centre, 0 uniform); then, when the
    centre of mass is given, a linear pressure field w_i = a_i · max(0, 1 + gᵀ (x_i − μ)) whose centre of
    pressure Σ w_i x_i / Σ w_i lies under the centre of mass (g = S⁻¹ (m − μ), μ and S the a-weighted mean
    and covariance of the patch): the moment balance of a resting rigid object. Exact unless the clipping at
    0 bites (a centre of mass beyond the patch: the object would topple). No particle in contact: all 1.

    Args:
        p_world: array, shape (..., N, 3), the particles now.
        p_world_com: array, shape (..., 3), the centre of mass now; None: no linear field.
        contact_distance: metres.
        rim: the radial profile's slope.

    Returns:
        array, shape (..., N), not normalised.
    """
    p = np.asarray(p_world, dtype=float)
    x = p[..., :2]
    patch = p[..., 2] < contact_distance  # (..., N)
    count = patch.sum(axis=-1)
    has = count > 0
    safe = np.maximum(count, 1)[..., None]
    centre = np.where(patch[..., None], x, 0.0).sum(axis=-2) / safe  # (..., 2)
    r2 = np.einsum("...i,...i->...", x - centre[..., None, :], x - centre[..., None, :])
    spread = np.where(patch, r2, 0.0).sum(axis=-1) / safe[..., 0]
    if rim != 0.0:
        a = np.maximum(1.0 + rim * (r2 / np.maximum(spread, 1e-12)[..., None] - 1.0), 0.0)
        a = np.where((spread > 1e-12)[..., None], a, 1.0)
    else:
        a = np.ones(p.shape[:-1])
    w = a
    if p_world_com is not None:
        wa = np.where(patch, a, 0.0)
        total = np.maximum(wa.sum(axis=-1), 1e-300)[..., None]
        mu = (wa[..., None] * x).sum(axis=-2) / total  # (..., 2)
        dx = x - mu[..., None, :]
        S = np.einsum("...n,...ni,...nj->...ij", wa, dx, dx) / total[..., None] + SUPPORT_REGULARISER * np.eye(2)
        target = np.asarray(p_world_com, dtype=float)[..., :2] - mu
        g = np.linalg.solve(S, target[..., None])[..., 0]  # (..., 2)
        w = a * np.maximum(1.0 + np.einsum("...ni,...i->...n", dx, g), 0.0)
    return np.where(has[..., None], w, 1.0)


def finger_depth(p_world: np.ndarray, T_world_finger: np.ndarray, finger: FingerGeometry, *,
                 margin: float = 0.0, normals: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed depth of each particle inside the finger (inflated by ``margin``): positive inside, metres.

    ``sphere_rod``: the union of the tip sphere and the rod (a capsule of the rod's radius from the tip's
    centre along +z); the depth is the larger of the two. ``cylinder``: a vertical probe; the depth is the
    smaller of the radial and the axial depth.

    Args:
        p_world: array, shape (..., N, 3).
        T_world_finger: array, shape (..., 4, 4), broadcastable against p_world's leading dims.
        finger: the geometry.
        margin: metres added to every radius (and half-length).
        normals: also return the outward unit normals of the nearest finger surface, in the world.

    Returns:
        depth: array, shape (..., N). normal: array, shape (..., N, 3), or None.
    """
    T = np.asarray(T_world_finger, dtype=float)
    R = T[..., :3, :3]
    # world → finger frame: R^T (x − o), written as a row-vector product
    p = np.matmul(p_world - T[..., None, :3, 3], R)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    rho2 = x * x + y * y
    n = None
    if finger.shape == "sphere_rod":
        r_sphere = np.sqrt(rho2 + z * z)
        a = np.clip(z, 0.0, finger.rod_length)
        r_rod = np.sqrt(rho2 + (z - a) ** 2)
        sphere = finger.tip_radius + margin - r_sphere
        rod = finger.rod_radius + margin - r_rod
        depth = np.maximum(sphere, rod)
        if normals:
            n = p.copy()
            n[..., 2] = np.where(rod > sphere, z - a, z)
    elif finger.shape == "cylinder":
        radial = finger.radius + margin - np.sqrt(rho2)
        axial = finger.length / 2.0 + margin - np.abs(z)
        depth = np.minimum(radial, axial)
        if normals:
            n = p * np.array([1.0, 1.0, 0.0])
    else:
        raise BadInput("finger", f"unknown finger shape {finger.shape!r}")
    if n is not None:
        n = n / np.maximum(np.sqrt(np.einsum("...i,...i->...", n, n))[..., None], 1e-12)
        n = np.matmul(n, np.swapaxes(R, -1, -2))
    return depth, n


def finger_penetration(p_world: np.ndarray, T_world_finger: np.ndarray, finger: FingerGeometry, *,
                       margin: float = 0.0) -> np.ndarray:
    """How deep each particle lies inside the finger (inflated by ``margin``), metres, 0 outside.

    Args:
        p_world: array, shape (..., N, 3).
        T_world_finger: array, shape (..., 4, 4), broadcastable against p_world's leading dims.
        finger: the geometry.
        margin: metres added to every radius (and half-length).

    Returns:
        array, shape (..., N).
    """
    return np.maximum(finger_depth(p_world, T_world_finger, finger, margin=margin)[0], 0.0)


def finger_friction_energy(p_world_next: np.ndarray, p_world: np.ndarray, T_world_finger_next: np.ndarray,
                           T_world_finger: np.ndarray, finger: FingerGeometry, *, C_ff: float,
                           contact_distance: float, margin: float = 0.0,
                           depth_normal: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Friction with the finger (the "two objects in contact moving in tangential direction" of section
    III-A, which eq. 16 writes for the table only): the mean tangential slide, relative to the finger's
    translation, of the particles within ``contact_distance`` of the (inflated) finger after the motion.

    Args:
        p_world_next: array, shape (..., N, 3).
        p_world: array, shape (..., N, 3).
        T_world_finger_next: array, shape (..., 4, 4), the finger at t+1.
        T_world_finger: array, shape (..., 4, 4), the finger at t.
        finger: its geometry.
        depth_normal: :func:`finger_depth` of ``p_world_next`` with normals, if already computed.

    Returns:
        array, shape (...); 0 when no particle touches the finger.
    """
    Tn = np.asarray(T_world_finger_next, dtype=float)
    To = np.asarray(T_world_finger, dtype=float)
    depth, n = depth_normal if depth_normal is not None else finger_depth(p_world_next, Tn, finger, margin=margin,
                                                                          normals=True)
    contact = depth > -contact_distance
    rel = (p_world_next - p_world) - (Tn[..., None, :3, 3] - To[..., None, :3, 3])
    tangential = rel - np.einsum("...i,...i->...", rel, n)[..., None] * n
    slide = np.sqrt(np.einsum("...i,...i->...", tangential, tangential))
    count = contact.sum(axis=-1)
    return C_ff * np.where(contact, slide, 0.0).sum(axis=-1) / np.maximum(count, 1)


def penetration_energy(depth: np.ndarray, *, C_r: float) -> np.ndarray:
    """E_r (eq. 17): ``C_r · Σ_{i∈V_r} d_i``, a plain sum over the particles that penetrate.

    Args:
        depth: array, shape (..., N), how deep each particle lies inside the finger or below the table
            (:func:`finger_depth`, ``margin − z``), metres; the particles at depth ≤ 0 are not in V_r.
        C_r: the penetration constant.

    Returns:
        array, shape (...).
    """
    return C_r * np.maximum(depth, 0.0).sum(axis=-1)
