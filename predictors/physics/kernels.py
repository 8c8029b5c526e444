"""The energy of eq. 13-17 of one step's candidates, compiled (numba), with the gradient and a Gauss-Newton
Hessian of a smoothed version, and its minimisation from a few starts by damped Newton steps: the same
terms as :mod:`predictors.physics.energy` and :meth:`PhysicsExpert.energy`, one candidate at a time.

(The search is in this module too, not in its own: numba's on-disk cache tracks the file a compiled
function is in, not the files of the functions it calls.)

The deterministic solver (:mod:`predictors.physics.solver`) evaluates about a hundred candidates per step,
one at a time; with numpy's per-call overhead (about 25 array operations per energy call) that overhead
would be the whole cost, so the loop over particles and the search itself are compiled. Only
``finger_model: particles`` is here (the surface contact of predictors/physics/finger_contact.py queries a
k-d tree).

Smoothing (width ``eps``, metres; ``eps = 0`` is the exact energy): a hinge max(d, 0) becomes the Huber-like
d²/(2 eps) on [0, eps] and d − eps/2 beyond; a length |u| becomes sqrt(|u|² + eps²) − eps. Contact sets (V_f,
the particles touching the finger) are taken at the point itself, as the exact energy does.
Values at ``eps = 0`` agree with :meth:`PhysicsExpert.energy` to rounding (tests/test_solver.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# layout of the constants vector (see pack_constants)
C_A, C_GG, C_F, C_R, GROUND_CONTACT, GROUND_MARGIN, C_FF, FINGER_CONTACT, FINGER_MARGIN, SHAPE, \
    TIP_RADIUS, ROD_RADIUS, ROD_LENGTH, RMS, TANGENTIAL, FINGER_FRICTION, FRICTION_NORM = range(17)
SPHERE_ROD, CYLINDER = 0.0, 1.0
TOUCH = 0.01  # a particle this share of the smoothing width short of contact counts as touching


@njit(cache=True)
def scratch(n_finger: int):
    """:func:`evaluate`'s scratch arrays (a tuple, in the order evaluate unpacks them), for ``n_finger`` finger
    particles: made once per search, so that an evaluation allocates nothing."""
    vector, matrix, jacobian = np.empty(3), np.empty((3, 3)), np.empty((3, 6))
    return (matrix.copy(), vector.copy(), vector.copy(), matrix.copy(), matrix.copy(), jacobian.copy(),
            jacobian.copy(), vector.copy(), matrix.copy(), matrix.copy(), matrix.copy(), matrix.copy(), matrix.copy(),
            matrix.copy(), np.empty(6), matrix.copy(), matrix.copy(), matrix.copy(), matrix.copy(), vector.copy(),
            np.empty(n_finger), np.empty((n_finger, 3)), np.empty((n_finger, 3)), np.empty((n_finger, 3)),
            np.empty((n_finger, 2)))


def pack_constants(config, finger, *, finger_friction: bool) -> np.ndarray:
    """The constants vector of :func:`energies`, array, shape (17,).

    Args:
        config: a ``PhysicsConfig``.
        finger: a ``FingerGeometry``.
        finger_friction: whether friction with the finger counts (``C_ff`` > 0 and the finger at t known).
    """
    k = np.zeros(17)
    k[C_A], k[C_GG], k[C_F], k[C_R] = config.C_a, config.C_g * config.gravity, config.C_f, config.C_r
    k[GROUND_CONTACT], k[GROUND_MARGIN] = config.ground_contact, config.ground_margin
    k[C_FF], k[FINGER_CONTACT], k[FINGER_MARGIN] = config.C_ff, config.finger_contact, config.finger_margin
    if finger.shape == "sphere_rod":
        k[SHAPE], k[TIP_RADIUS], k[ROD_RADIUS], k[ROD_LENGTH] = (SPHERE_ROD, finger.tip_radius, finger.rod_radius,
                                                                 finger.rod_length)
    else:  # cylinder: the radius, and half the length
        k[SHAPE], k[TIP_RADIUS], k[ROD_LENGTH] = CYLINDER, finger.radius, finger.length / 2.0
    k[RMS] = 1.0 if config.acceleration == "rms" else 0.0
    k[TANGENTIAL] = 1.0 if config.friction_tangential else 0.0
    k[FINGER_FRICTION] = 1.0 if finger_friction else 0.0
    if config.friction_norm != 1.0 and not config.friction_tangential:
        raise ValueError("friction_norm other than 1 needs friction_tangential (the kernel's power mean is horizontal)")
    k[FRICTION_NORM] = config.friction_norm
    return k


@njit(cache=True)
def _identity_plus(rx: float, ry: float, rz: float, a: float, b: float, out: np.ndarray) -> None:
    """I + a K + b K K into out (3, 3), K the cross-product matrix of r."""
    out[0, 0] = 1.0 - b * (ry * ry + rz * rz)
    out[1, 1] = 1.0 - b * (rx * rx + rz * rz)
    out[2, 2] = 1.0 - b * (rx * rx + ry * ry)
    out[0, 1] = -a * rz + b * rx * ry
    out[1, 0] = a * rz + b * rx * ry
    out[0, 2] = a * ry + b * rx * rz
    out[2, 0] = -a * ry + b * rx * rz
    out[1, 2] = -a * rx + b * ry * rz
    out[2, 1] = a * rx + b * ry * rz


@njit(cache=True)
def _rotation(rx: float, ry: float, rz: float, R: np.ndarray) -> None:
    """Rodrigues' formula into R (3, 3), with predictors.se3.rotation_from_rotvec's small-angle branch."""
    theta2 = rx * rx + ry * ry + rz * rz
    if theta2 < 1e-8:
        a = 1.0 - theta2 / 6.0
        b = 0.5 - theta2 / 24.0
    else:
        theta = math.sqrt(theta2)
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / theta2
    _identity_plus(rx, ry, rz, a, b, R)


@njit(cache=True)
def _left_jacobian(rx: float, ry: float, rz: float, J: np.ndarray) -> None:
    """SO(3)'s left Jacobian into J (3, 3): a change dr of the rotation vector turns R(r) by J dr."""
    theta2 = rx * rx + ry * ry + rz * rz
    if theta2 < 1e-8:
        a = 0.5 - theta2 / 24.0
        b = 1.0 / 6.0 - theta2 / 120.0
    else:
        theta = math.sqrt(theta2)
        a = (1.0 - math.cos(theta)) / theta2
        b = (theta - math.sin(theta)) / (theta2 * theta)
    _identity_plus(rx, ry, rz, a, b, J)


@njit(cache=True)
def _hinge(d: float, eps: float) -> tuple[float, float, float]:
    """max(d, 0) smoothed over [0, eps]: value, first and second derivative. A particle just short of
    contact (within TOUCH · eps) gets the contact's curvature already, so that a search resting it there
    sees the contact (the value and slope stay 0)."""
    if d <= -TOUCH * eps:
        return 0.0, 0.0, 0.0
    if d <= 0.0:
        return 0.0, 0.0, 1.0 / eps
    if d < eps:
        return 0.5 * d * d / eps, d / eps, 1.0 / eps
    return d - 0.5 * eps, 1.0, 0.0


@njit(cache=True)
def _finger_depth(x: float, y: float, z: float, k: np.ndarray) -> tuple[float, float, float, float, float, bool]:
    """A point's depth inside the inflated finger (finger frame; predictors.physics.energy.finger_depth).

    Returns:
        depth; the z of the outward normal before normalising (its x, y are the point's); the outward
        direction of steepest depth decrease, not normalised; whether the normal is radial to an axis (it
        then does not turn as the point moves along that axis).
    """
    margin = k[FINGER_MARGIN]
    rho2 = x * x + y * y
    if k[SHAPE] == SPHERE_ROD:
        sphere = k[TIP_RADIUS] + margin - math.sqrt(rho2 + z * z)
        along = min(max(z, 0.0), k[ROD_LENGTH])
        rod = k[ROD_RADIUS] + margin - math.sqrt(rho2 + (z - along) * (z - along))
        nz = z - along if rod > sphere else z
        return max(sphere, rod), nz, x, y, nz, rod > sphere and 0.0 < z < k[ROD_LENGTH]
    radial = k[TIP_RADIUS] + margin - math.sqrt(rho2)
    axial = k[ROD_LENGTH] + margin - abs(z)
    # friction's normal is always radial to the probe's axis
    if radial <= axial:
        return radial, 0.0, x, y, 0.0, True
    return axial, 0.0, 0.0, 0.0, z, True


@njit(cache=True)
def _accumulate(a: np.ndarray, gp: np.ndarray, M: np.ndarray, grad: np.ndarray, H: np.ndarray, J: np.ndarray,
                MJ: np.ndarray) -> None:
    """Add a particle term's gradient gp (3,) and curvature M (3, 3) in its position to the motion's
    gradient (6,) and Hessian (6, 6), in (translation, turn ω) coordinates: dp = dt + ω × a. J and MJ are
    scratch, shape (3, 6)."""
    grad[0] += gp[0]
    grad[1] += gp[1]
    grad[2] += gp[2]
    grad[3] += a[1] * gp[2] - a[2] * gp[1]  # a × gp
    grad[4] += a[2] * gp[0] - a[0] * gp[2]
    grad[5] += a[0] * gp[1] - a[1] * gp[0]
    # J = [I, -[a]x] (3 x 6); H += Jᵀ M J
    for i in range(3):
        J[i, 0] = 1.0 if i == 0 else 0.0
        J[i, 1] = 1.0 if i == 1 else 0.0
        J[i, 2] = 1.0 if i == 2 else 0.0
    # -[a]x
    J[0, 3], J[0, 4], J[0, 5] = 0.0, a[2], -a[1]
    J[1, 3], J[1, 4], J[1, 5] = -a[2], 0.0, a[0]
    J[2, 3], J[2, 4], J[2, 5] = a[1], -a[0], 0.0
    for i in range(3):
        for j in range(6):
            MJ[i, j] = M[i, 0] * J[0, j] + M[i, 1] * J[1, j] + M[i, 2] * J[2, j]
    for i in range(6):
        for j in range(i, 6):
            v = J[0, i] * MJ[0, j] + J[1, i] * MJ[1, j] + J[2, i] * MJ[2, j]
            H[i, j] += v
            if j != i:
                H[j, i] += v


@njit(cache=True)
def _accumulate_rank1(a: np.ndarray, n0: float, n1: float, n2: float, slope: float, curvature: float,
                      grad: np.ndarray, H: np.ndarray) -> None:
    """:func:`_accumulate` for a term whose gradient in the particle's position is ``slope · n`` and whose
    curvature is ``curvature · n nᵀ`` (cheaper: one rank-one update)."""
    v0, v1, v2 = n0, n1, n2
    v3, v4, v5 = a[1] * n2 - a[2] * n1, a[2] * n0 - a[0] * n2, a[0] * n1 - a[1] * n0  # Jᵀ n = (n, a × n)
    grad[0] += slope * v0
    grad[1] += slope * v1
    grad[2] += slope * v2
    grad[3] += slope * v3
    grad[4] += slope * v4
    grad[5] += slope * v5
    if curvature != 0.0:
        v = (v0, v1, v2, v3, v4, v5)
        for i in range(6):
            ci = curvature * v[i]
            for j in range(i, 6):
                H[i, j] += ci * v[j]
                if j != i:
                    H[j, i] += ci * v[j]


@njit(cache=True)
def _length_terms(u0: float, u1: float, u2: float, eps: float, weight: float, P: np.ndarray, derivatives: bool,
                  gp: np.ndarray, M: np.ndarray, h: np.ndarray, Hu: np.ndarray, T: np.ndarray) -> float:
    """``weight · (sqrt(|u|² + eps²) − eps)`` of a vector u whose Jacobian in the particle's position is P
    (3, 3): its value, and with ``derivatives`` its gradient gp (3,) and Gauss-Newton curvature M (3, 3) in
    the particle's position. h (3,), Hu and T (3, 3) are scratch."""
    s = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2 + eps * eps)
    value = weight * (s - eps)
    if not derivatives:
        return value
    if s <= 0.0:
        for i in range(3):
            gp[i] = 0.0
            for j in range(3):
                M[i, j] = 0.0
        return value
    u = (u0, u1, u2)
    for i in range(3):
        h[i] = weight * u[i] / s
    for i in range(3):
        gp[i] = P[0, i] * h[0] + P[1, i] * h[1] + P[2, i] * h[2]
    # Hessian in u: (I − u uᵀ / s²) / s, then Pᵀ · P
    for i in range(3):
        for j in range(3):
            Hu[i, j] = weight * ((1.0 if i == j else 0.0) - u[i] * u[j] / (s * s)) / s
    for i in range(3):
        for j in range(3):
            T[i, j] = Hu[i, 0] * P[0, j] + Hu[i, 1] * P[1, j] + Hu[i, 2] * P[2, j]
    for i in range(3):
        for j in range(3):
            M[i, j] = P[0, i] * T[0, j] + P[1, i] * T[1, j] + P[2, i] * T[2, j]
    return value


@njit(cache=True)
def evaluate(q: np.ndarray, D_ground: np.ndarray, D_finger: np.ndarray, c: np.ndarray, e0: np.ndarray,
             A: np.ndarray, Sigma: np.ndarray, R_finger: np.ndarray, o_finger: np.ndarray,
             finger_step: np.ndarray, k: np.ndarray, W_ground: np.ndarray, m_com: np.ndarray, eps: float,
             derivatives: bool, grad: np.ndarray,
             H: np.ndarray, work) -> float:
    """E(q) (eq. 13), smoothed by ``eps`` (0: exact), and with ``derivatives`` its gradient and a
    Gauss-Newton Hessian in q (written into grad (6,) and H (6, 6)).

    Args:
        q: array, shape (6,), the motion about the centroid (translation, rotation vector).
        D_ground: array, shape (G, 3), the particles that can reach the table, as offsets from the
            centroid in world orientation.
        D_finger: array, shape (F, 3), likewise the particles that can reach the finger.
        c: array, shape (3,), the centroid now. e0: array, shape (3,), its last displacement (c − c_prev).
        A: array, shape (3, 3), the orientation now → one step ago. Sigma: array, shape (3, 3), the
            particles' second moment in world orientation (both for ``acceleration: rms``).
        R_finger, o_finger: array, shape (3, 3) and (3,), the finger at t+1.
        finger_step: array, shape (3,), the finger's translation from t to t+1.
        k: array, shape (16,), the constants (:func:`pack_constants`).
        W_ground: array, shape (G,), D_ground's particles' shares of the table's support pressure
            (predictors.physics.energy.support_weights; ones: uniform, eq. 16 / |V_f|).
        m_com: array, shape (3,), the centre of mass minus the centroid, world orientation (zeros: the
            centroid is the centre of mass, eq. 15 / N).
        work: :func:`scratch` (F).

    Returns:
        The (smoothed) energy.
    """
    (R, a, gp, M, P, J, MJ, hs, Hu, Ts, B, RS, W, Sa, gm, Jl, HJ, Ht, Hr, g_rot, depths, normals, depth_grads,
     rotated, spans) = work
    _rotation(q[3], q[4], q[5], R)
    tx, ty, tz = q[0], q[1], q[2]
    if derivatives:
        for i in range(6):
            grad[i] = 0.0
            for j in range(6):
                H[i, j] = 0.0
    # eq. 14 / N
    ex, ey, ez = tx - e0[0], ty - e0[1], tz - e0[2]
    if k[RMS] > 0.5:  # C_a sqrt(tr(B Σ Bᵀ) + |e|²), B = R − 2I + A (PhysicsExpert._rms_acceleration_energy)
        for i in range(3):
            for j in range(3):
                B[i, j] = R[i, j] + A[i, j] - (2.0 if i == j else 0.0)
        for i in range(3):
            for j in range(3):
                RS[i, j] = R[i, 0] * Sigma[0, j] + R[i, 1] * Sigma[1, j] + R[i, 2] * Sigma[2, j]
        tr = 0.0
        for i in range(3):
            for j in range(3):
                for m in range(3):
                    tr += B[i, j] * Sigma[j, m] * B[i, m]
        m2 = max(tr + ex * ex + ey * ey + ez * ez, 0.0)
        s = math.sqrt(m2 + eps * eps)
        E = k[C_A] * (s - eps)
        if derivatives and s > 0.0:
            # ∇m: 2e (translation), 2w (turn), w_a = ε_abc (R Σ Bᵀ)_bc = mean_i (R D_i × B D_i)
            for i in range(3):
                for j in range(3):
                    W[i, j] = RS[i, 0] * B[j, 0] + RS[i, 1] * B[j, 1] + RS[i, 2] * B[j, 2]
            gm[0], gm[1], gm[2] = 2.0 * ex, 2.0 * ey, 2.0 * ez
            gm[3] = 2.0 * (W[1, 2] - W[2, 1])
            gm[4] = 2.0 * (W[2, 0] - W[0, 2])
            gm[5] = 2.0 * (W[0, 1] - W[1, 0])
            # Gauss-Newton: mean JᵀJ = diag(I, tr(Σ_a) I − Σ_a), Σ_a = R Σ Rᵀ (the centroid is the mean)
            for i in range(3):
                for j in range(3):
                    Sa[i, j] = RS[i, 0] * R[j, 0] + RS[i, 1] * R[j, 1] + RS[i, 2] * R[j, 2]
            trace = Sa[0, 0] + Sa[1, 1] + Sa[2, 2]
            f = k[C_A] / s
            for i in range(6):
                grad[i] += 0.5 * f * gm[i]
            for i in range(3):
                H[i, i] += f
                for j in range(3):
                    H[3 + i, 3 + j] += f * ((trace if i == j else 0.0) - Sa[i, j])
            for i in range(6):
                for j in range(6):
                    H[i, j] -= 0.25 * f * gm[i] * gm[j] / (s * s)
    else:  # the paper's |mean_i a_i|: the centroid's acceleration
        s = math.sqrt(ex * ex + ey * ey + ez * ez + eps * eps)
        E = k[C_A] * (s - eps)
        if derivatives and s > 0.0:
            e = (ex, ey, ez)
            for i in range(3):
                grad[i] += k[C_A] * e[i] / s
                for j in range(3):
                    H[i, j] += k[C_A] * ((1.0 if i == j else 0.0) - e[i] * e[j] / (s * s)) / s
    # eq. 15 / N
    E += k[C_GG] * tz
    if derivatives:
        grad[2] += k[C_GG]
    if m_com[0] != 0.0 or m_com[1] != 0.0 or m_com[2] != 0.0:  # the centre of mass off the centroid by m_com:
        # it rises by (R m)_z − m_z besides tz; d/dω of (ω × a)_z is (a_y, −a_x, 0) (Gauss-Newton: no curvature)
        az = R[2, 0] * m_com[0] + R[2, 1] * m_com[1] + R[2, 2] * m_com[2]
        E += k[C_GG] * (az - m_com[2])
        if derivatives:
            grad[3] += k[C_GG] * (R[1, 0] * m_com[0] + R[1, 1] * m_com[1] + R[1, 2] * m_com[2])
            grad[4] -= k[C_GG] * (R[0, 0] * m_com[0] + R[0, 1] * m_com[1] + R[0, 2] * m_com[2])
    # the table: friction over V_f (eq. 16 / |V_f|) and penetration (eq. 17). V_f is counted first, because
    # each member's friction is divided by its size.
    support = 0.0  # the support weights' sum over V_f (their count when uniform)
    p_norm = k[FRICTION_NORM]
    power_sum = 0.0  # with a power mean (p > 1, tangential only): sum_i W_i l_i^p, l_i the smoothed slide
    for i in range(D_ground.shape[0]):
        dx, dy, dz = D_ground[i, 0], D_ground[i, 1], D_ground[i, 2]
        z_next = R[2, 0] * dx + R[2, 1] * dy + R[2, 2] * dz + c[2] + tz
        if z_next < k[GROUND_CONTACT] or dz + c[2] < k[GROUND_CONTACT]:
            support += W_ground[i]
            if p_norm != 1.0:
                mx = R[0, 0] * dx + R[0, 1] * dy + R[0, 2] * dz - dx + tx
                my = R[1, 0] * dx + R[1, 1] * dy + R[1, 2] * dz - dy + ty
                power_sum += W_ground[i] * (math.sqrt(mx * mx + my * my + eps * eps) - eps) ** p_norm
    c_friction = k[C_F] / (support if support > 0.0 else 1.0)
    power_mean = 0.0
    if p_norm != 1.0 and support > 0.0:
        power_mean = (power_sum / support) ** (1.0 / p_norm)
        E += k[C_F] * power_mean
    for i in range(3):
        for j in range(3):
            P[i, j] = 0.0
    P[0, 0] = 1.0
    P[1, 1] = 1.0
    P[2, 2] = 0.0 if k[TANGENTIAL] > 0.5 else 1.0
    for i in range(D_ground.shape[0]):
        dx, dy, dz = D_ground[i, 0], D_ground[i, 1], D_ground[i, 2]
        a[0] = R[0, 0] * dx + R[0, 1] * dy + R[0, 2] * dz
        a[1] = R[1, 0] * dx + R[1, 1] * dy + R[1, 2] * dz
        a[2] = R[2, 0] * dx + R[2, 1] * dy + R[2, 2] * dz
        z_now = dz + c[2]
        z_next = a[2] + c[2] + tz
        d = k[GROUND_MARGIN] - z_next
        if d > -TOUCH * eps:
            h, h1, h2 = _hinge(d, eps)
            E += k[C_R] * h
            if derivatives:  # ∂d/∂p = −e_z
                _accumulate_rank1(a, 0.0, 0.0, -1.0, k[C_R] * h1, k[C_R] * h2, grad, H)
        if z_next < k[GROUND_CONTACT] or z_now < k[GROUND_CONTACT]:
            w_friction = c_friction * W_ground[i]
            mx, my, mz = a[0] - dx + tx, a[1] - dy + ty, a[2] - dz + tz
            if k[TANGENTIAL] > 0.5:
                # the horizontal slide's length: along u and across it, two rank-one curvatures
                ul = math.sqrt(mx * mx + my * my)
                sl = math.sqrt(ul * ul + eps * eps)
                curvature = 0.0  # along the slide, beyond the length's own
                if p_norm == 1.0:
                    E += w_friction * (sl - eps)
                elif power_mean > 0.0:
                    # the power mean's derivative in this slide l: C_f W_i l^(p-1) / (W mean^(p-1)); its own change
                    # with l (p - 1)/l times that (Gauss-Newton: the cross terms through the mean are left out)
                    ell = sl - eps
                    w_friction = w_friction * ell ** (p_norm - 1.0) / power_mean ** (p_norm - 1.0)
                    if ell > 0.0:
                        curvature = (p_norm - 1.0) * w_friction / ell * (ul / sl) ** 2
                else:
                    w_friction = 0.0
                if derivatives and sl > 0.0:
                    if ul > 1e-15:
                        ux, uy = mx / ul, my / ul
                    else:
                        ux, uy = 1.0, 0.0
                    _accumulate_rank1(a, ux, uy, 0.0, w_friction * ul / sl,
                                      w_friction * eps * eps / (sl * sl * sl) + curvature, grad, H)
                    _accumulate_rank1(a, -uy, ux, 0.0, 0.0, w_friction / sl, grad, H)
            else:
                E += _length_terms(mx, my, mz, eps, w_friction, P, derivatives, gp, M, hs, Hu, Ts)
                if derivatives:
                    _accumulate(a, gp, M, grad, H, J, MJ)
    # the finger: penetration (eq. 17) and friction with it, over the particles within finger_contact
    n_contact = 0
    for i in range(D_finger.shape[0]):
        dx, dy, dz = D_finger[i, 0], D_finger[i, 1], D_finger[i, 2]
        a[0] = R[0, 0] * dx + R[0, 1] * dy + R[0, 2] * dz
        a[1] = R[1, 0] * dx + R[1, 1] * dy + R[1, 2] * dz
        a[2] = R[2, 0] * dx + R[2, 1] * dy + R[2, 2] * dz
        rotated[i, 0], rotated[i, 1], rotated[i, 2] = a[0], a[1], a[2]
        wx, wy, wz = a[0] + c[0] + tx - o_finger[0], a[1] + c[1] + ty - o_finger[1], a[2] + c[2] + tz - o_finger[2]
        # finger frame: R_fᵀ w
        x = R_finger[0, 0] * wx + R_finger[1, 0] * wy + R_finger[2, 0] * wz
        y = R_finger[0, 1] * wx + R_finger[1, 1] * wy + R_finger[2, 1] * wz
        z = R_finger[0, 2] * wx + R_finger[1, 2] * wy + R_finger[2, 2] * wz
        depth, nz, gx, gy, gz, on_axis = _finger_depth(x, y, z, k)
        depths[i] = depth
        friction = k[FINGER_FRICTION] > 0.5 and depth > -k[FINGER_CONTACT]
        if friction:
            n_contact += 1
        if not friction and depth <= -TOUCH * eps:
            continue  # out of reach: no normal needed
        norm = max(math.sqrt(x * x + y * y + nz * nz), 1e-12)
        spans[i, 0] = norm
        spans[i, 1] = 1.0 if on_axis else 0.0
        nx_f, ny_f, nz_f = x / norm, y / norm, nz / norm
        normals[i, 0] = R_finger[0, 0] * nx_f + R_finger[0, 1] * ny_f + R_finger[0, 2] * nz_f
        normals[i, 1] = R_finger[1, 0] * nx_f + R_finger[1, 1] * ny_f + R_finger[1, 2] * nz_f
        normals[i, 2] = R_finger[2, 0] * nx_f + R_finger[2, 1] * ny_f + R_finger[2, 2] * nz_f
        gnorm = max(math.sqrt(gx * gx + gy * gy + gz * gz), 1e-12)
        gx, gy, gz = gx / gnorm, gy / gnorm, gz / gnorm
        depth_grads[i, 0] = -(R_finger[0, 0] * gx + R_finger[0, 1] * gy + R_finger[0, 2] * gz)
        depth_grads[i, 1] = -(R_finger[1, 0] * gx + R_finger[1, 1] * gy + R_finger[1, 2] * gz)
        depth_grads[i, 2] = -(R_finger[2, 0] * gx + R_finger[2, 1] * gy + R_finger[2, 2] * gz)
    w_friction = k[C_FF] / max(n_contact, 1)
    for i in range(D_finger.shape[0]):
        depth = depths[i]
        a[0], a[1], a[2] = rotated[i, 0], rotated[i, 1], rotated[i, 2]
        if depth > -TOUCH * eps:
            h, h1, h2 = _hinge(depth, eps)
            E += k[C_R] * h
            if derivatives:
                _accumulate_rank1(a, depth_grads[i, 0], depth_grads[i, 1], depth_grads[i, 2], k[C_R] * h1, k[C_R] * h2,
                                  grad, H)
        if k[FINGER_FRICTION] > 0.5 and depth > -k[FINGER_CONTACT]:
            nwx, nwy, nwz = normals[i, 0], normals[i, 1], normals[i, 2]
            # the slide relative to the finger, less its part along the normal: u = (I − n nᵀ)(m − step)
            rx = a[0] - D_finger[i, 0] + tx - finger_step[0]
            ry = a[1] - D_finger[i, 1] + ty - finger_step[1]
            rz = a[2] - D_finger[i, 2] + tz - finger_step[2]
            dot = rx * nwx + ry * nwy + rz * nwz
            if derivatives:
                # u's Jacobian in p, with the normal turning: P − (n rᵀ + (n·r) I) ∂n/∂p, where
                # ∂n/∂p = (I − n nᵀ − [radial to an axis e] e eᵀ) / |w|
                n = (nwx, nwy, nwz)
                r = (rx, ry, rz)
                axis = spans[i, 1]
                for ii in range(3):
                    for jj in range(3):
                        Hu[ii, jj] = ((1.0 if ii == jj else 0.0) - n[ii] * n[jj]
                                      - axis * R_finger[ii, 2] * R_finger[jj, 2]) / spans[i, 0]
                for jj in range(3):
                    hs[jj] = Hu[0, jj] * r[0] + Hu[1, jj] * r[1] + Hu[2, jj] * r[2]
                for ii in range(3):
                    for jj in range(3):
                        P[ii, jj] = (1.0 if ii == jj else 0.0) - n[ii] * n[jj] - n[ii] * hs[jj] - dot * Hu[ii, jj]
            E += _length_terms(rx - dot * nwx, ry - dot * nwy, rz - dot * nwz, eps, w_friction, P, derivatives, gp, M,
                               hs, Hu, Ts)
            if derivatives:
                _accumulate(a, gp, M, grad, H, J, MJ)
    if derivatives:  # the turn ω = J_l(r) dr: into rotation-vector coordinates
        _left_jacobian(q[3], q[4], q[5], Jl)
        for i in range(3):
            g_rot[i] = 0.0
            for j in range(3):
                g_rot[i] += Jl[j, i] * grad[3 + j]
                Ht[i, j] = 0.0  # H_tω J
                HJ[i, j] = 0.0
                Hr[i, j] = 0.0  # Jᵀ H_ωω J
        for i in range(3):
            for j in range(3):
                for m in range(3):
                    Ht[i, j] += H[i, 3 + m] * Jl[m, j]
                    HJ[i, j] += H[3 + i, 3 + m] * Jl[m, j]
        for i in range(3):
            for j in range(3):
                for m in range(3):
                    Hr[i, j] += Jl[m, i] * HJ[m, j]
        for i in range(3):
            grad[3 + i] = g_rot[i]
            for j in range(3):
                H[i, 3 + j] = Ht[i, j]
                H[3 + j, i] = Ht[i, j]
                H[3 + i, 3 + j] = Hr[i, j]
    return E


@njit(cache=True)
def first_contact(q: np.ndarray, dq: np.ndarray, D_ground: np.ndarray, D_finger: np.ndarray, c: np.ndarray,
                  R_finger: np.ndarray, o_finger: np.ndarray, k: np.ndarray, eps: float) -> float:
    """How far along ``dq`` (a multiple of it) the first particle not yet touching the table or the finger
    reaches it, to first order; infinity when none does.

    A smoothed hinge has no curvature before its contact, so a Newton step does not see a contact coming:
    a falling object's step would dive through the table. Stopping at the first contact makes the step
    the active-set one.
    """
    R = np.empty((3, 3))
    Jl = np.empty((3, 3))
    _rotation(q[3], q[4], q[5], R)
    _left_jacobian(q[3], q[4], q[5], Jl)
    wx = Jl[0, 0] * dq[3] + Jl[0, 1] * dq[4] + Jl[0, 2] * dq[5]
    wy = Jl[1, 0] * dq[3] + Jl[1, 1] * dq[4] + Jl[1, 2] * dq[5]
    wz = Jl[2, 0] * dq[3] + Jl[2, 1] * dq[4] + Jl[2, 2] * dq[5]
    best = np.inf
    for i in range(D_ground.shape[0]):
        dx, dy, dz = D_ground[i, 0], D_ground[i, 1], D_ground[i, 2]
        ax = R[0, 0] * dx + R[0, 1] * dy + R[0, 2] * dz
        ay = R[1, 0] * dx + R[1, 1] * dy + R[1, 2] * dz
        az = R[2, 0] * dx + R[2, 1] * dy + R[2, 2] * dz
        gap = az + c[2] + q[2] - k[GROUND_MARGIN]
        rate = dq[2] + wx * ay - wy * ax  # the z of dt + ω × a
        if gap >= TOUCH * eps and rate < 0.0:
            best = min(best, gap / -rate)
    for i in range(D_finger.shape[0]):
        dx, dy, dz = D_finger[i, 0], D_finger[i, 1], D_finger[i, 2]
        ax = R[0, 0] * dx + R[0, 1] * dy + R[0, 2] * dz
        ay = R[1, 0] * dx + R[1, 1] * dy + R[1, 2] * dz
        az = R[2, 0] * dx + R[2, 1] * dy + R[2, 2] * dz
        px, py, pz = ax + c[0] + q[0] - o_finger[0], ay + c[1] + q[1] - o_finger[1], az + c[2] + q[2] - o_finger[2]
        x = R_finger[0, 0] * px + R_finger[1, 0] * py + R_finger[2, 0] * pz
        y = R_finger[0, 1] * px + R_finger[1, 1] * py + R_finger[2, 1] * pz
        z = R_finger[0, 2] * px + R_finger[1, 2] * py + R_finger[2, 2] * pz
        depth, _, gx, gy, gz, _ = _finger_depth(x, y, z, k)
        if depth > -TOUCH * eps:
            continue
        # the particle's velocity dt + ω × a in the finger frame, against the outward direction
        vx, vy, vz = dq[0] + wy * az - wz * ay, dq[1] + wz * ax - wx * az, dq[2] + wx * ay - wy * ax
        ux = R_finger[0, 0] * vx + R_finger[1, 0] * vy + R_finger[2, 0] * vz
        uy = R_finger[0, 1] * vx + R_finger[1, 1] * vy + R_finger[2, 1] * vz
        uz = R_finger[0, 2] * vx + R_finger[1, 2] * vy + R_finger[2, 2] * vz
        norm = max(math.sqrt(gx * gx + gy * gy + gz * gz), 1e-12)
        rate = -(ux * gx + uy * gy + uz * gz) / norm  # how fast the depth grows
        if rate > 0.0:
            best = min(best, -depth / rate)
    return best


@njit(cache=True)
def _cholesky_solve(H: np.ndarray, g: np.ndarray, out: np.ndarray) -> bool:
    """Solve H x = −g for a 6 × 6 symmetric H by Cholesky; False when H is not positive definite."""
    n = 6
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = H[i, j]
            for m in range(j):
                s -= L[i, m] * L[j, m]
            if i == j:
                if s <= 0.0:
                    return False
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = -g[i]
        for m in range(i):
            s -= L[i, m] * y[m]
        y[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for m in range(i + 1, n):
            s -= L[m, i] * out[m]
        out[i] = s / L[i, i]
    return True


@njit(cache=True)
def minimise(x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, scale: np.ndarray, eps_schedule: np.ndarray,
             max_iterations: int, D_ground: np.ndarray, D_finger: np.ndarray, c: np.ndarray, e0: np.ndarray,
             A: np.ndarray, Sigma: np.ndarray, R_finger: np.ndarray, o_finger: np.ndarray,
             finger_step: np.ndarray, k: np.ndarray, W_ground: np.ndarray, m_com: np.ndarray,
             x_out: np.ndarray) -> tuple[float, int]:
    """Minimise the energy from one start, within the box [lo, hi].

    For each smoothing width in turn (largest first), damped Newton (Levenberg-Marquardt) steps on the
    smoothed energy (its gradient and Gauss-Newton Hessian from :func:`evaluate`): a coordinate at a bound
    of the box that its gradient pushes against is held there, the step is cut at the box's width and at
    the first new contact (:func:`first_contact`), then halved until the energy decreases (up to 6 times);
    when none helps the damping grows 16-fold, and after 3 such failures in a row the stage ends. A stage
    also ends when the model promises less than 1e-10 or the step moves no particle by a tenth of the width.

    Args:
        x0: array, shape (6,), the start.
        lo, hi: array, shape (6,), the box.
        scale: array, shape (6,), metres per unit of each coordinate (1 for translation, the object's
            radius for rotation): the damping's metric.
        eps_schedule: array, shape (K,), smoothing widths, metres, decreasing.
        max_iterations: Newton steps per width at most.
        The rest: the step's data (see :func:`predictors.physics.kernels.evaluate`).
        x_out: array, shape (6,): receives the end point.

    Returns:
        The exact energy at the end point, and how many energy evaluations it took.
    """
    max_halvings, max_failures, decrease_tol = 6, 2, 1e-10
    x = np.minimum(np.maximum(x0, lo), hi)
    g = np.empty(6)
    H = np.empty((6, 6))
    Hd = np.empty((6, 6))
    d = np.empty(6)
    gf = np.empty(6)
    held = np.zeros(6, dtype=np.bool_)
    xn = np.empty(6)
    g_dummy = np.empty(6)
    H_dummy = np.empty((6, 6))
    work = scratch(D_finger.shape[0])
    evaluations = 0
    for stage in range(eps_schedule.shape[0]):
        eps = eps_schedule[stage]
        E = evaluate(x, D_ground, D_finger, c, e0, A, Sigma, R_finger, o_finger, finger_step, k, W_ground, m_com, eps,
                     True, g, H, work)
        evaluations += 1
        top = 0.0
        for i in range(6):
            top = max(top, H[i, i] / (scale[i] * scale[i]))
        lam = 1e-6 * max(top, 1.0)
        failures = 0
        for _ in range(max_iterations):
            # the damped system (H + λ S) d = −g, S = diag(scale²)
            # coordinates held at a bound the gradient pushes against stay there (projected Newton)
            for i in range(6):
                gf[i] = g[i]
                held[i] = (x[i] <= lo[i] and g[i] > 0.0) or (x[i] >= hi[i] and g[i] < 0.0)
                if held[i]:
                    gf[i] = 0.0
            solved = False
            while not solved:
                for i in range(6):
                    for j in range(6):
                        Hd[i, j] = 0.0 if held[i] or held[j] else H[i, j]
                    Hd[i, i] = 1.0 if held[i] else Hd[i, i] + lam * scale[i] * scale[i]
                solved = _cholesky_solve(Hd, gf, d)
                if not solved:
                    lam *= 16.0
                    if lam > 1e30:
                        break
            if not solved:
                break
            slope = 0.0
            curvature = 0.0
            for i in range(6):
                slope += gf[i] * d[i]
                for j in range(6):
                    curvature += d[i] * Hd[i, j] * d[j]
            if -slope - 0.5 * curvature < decrease_tol:  # the model promises nothing more: converged
                break
            # no step longer than the box is wide (a deep penetration has no curvature to bound it)
            longest = 0.0
            for i in range(6):
                longest = max(longest, abs(d[i]) / (hi[i] - lo[i] + 1e-300))
            alpha = 1.0 if longest <= 1.0 else 1.0 / longest
            alpha = min(alpha, first_contact(x, d, D_ground, D_finger, c, R_finger, o_finger, k, eps))
            accepted = False
            for _ in range(max_halvings):
                for i in range(6):
                    xn[i] = min(max(x[i] + alpha * d[i], lo[i]), hi[i])
                En = evaluate(xn, D_ground, D_finger, c, e0, A, Sigma, R_finger, o_finger, finger_step, k, W_ground,
                              m_com, eps, False, g_dummy, H_dummy, work)
                evaluations += 1
                if En < E + 1e-4 * alpha * min(slope, 0.0):
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:  # no descent along the step (a contact switching, or rounding): damp, or stop
                failures += 1
                if failures > max_failures:
                    break
                lam *= 16.0
                continue
            failures = 0
            moved = 0.0
            for i in range(6):
                moved = max(moved, abs(xn[i] - x[i]) * scale[i])
                x[i] = xn[i]
            E = evaluate(x, D_ground, D_finger, c, e0, A, Sigma, R_finger, o_finger, finger_step, k, W_ground, m_com,
                         eps, True, g, H, work)
            evaluations += 1
            lam = max(lam * 0.25, 1e-12)
            if moved < 0.1 * eps:
                break
    for i in range(6):
        x_out[i] = x[i]
    E = evaluate(x, D_ground, D_finger, c, e0, A, Sigma, R_finger, o_finger, finger_step, k, W_ground, m_com, 0.0,
                 False, g, H, work)
    return E, evaluations + 1


@njit(cache=True)
def energies(Q: np.ndarray, D_ground: np.ndarray, D_finger: np.ndarray, c: np.ndarray, e0: np.ndarray,
             A: np.ndarray, Sigma: np.ndarray, R_finger: np.ndarray, o_finger: np.ndarray,
             finger_step: np.ndarray, k: np.ndarray, W_ground: np.ndarray, m_com: np.ndarray) -> np.ndarray:
    """The exact E(q) (eq. 13) of each candidate, array, shape (S,), for Q of shape (S, 6) (the other
    arguments as :func:`evaluate`)."""
    out = np.empty(Q.shape[0])
    grad = np.empty(6)
    H = np.empty((6, 6))
    work = scratch(D_finger.shape[0])
    for s in range(Q.shape[0]):
        out[s] = evaluate(Q[s], D_ground, D_finger, c, e0, A, Sigma, R_finger, o_finger, finger_step, k, W_ground,
                          m_com, 0.0, False, grad, H, work)
    return out


@njit(cache=True)
def solve(starts: np.ndarray, lo: np.ndarray, hi: np.ndarray, scale: np.ndarray, eps_schedule: np.ndarray,
          max_iterations: int, tie: float, D_ground: np.ndarray, D_finger: np.ndarray, c: np.ndarray,
          e0: np.ndarray, A: np.ndarray, Sigma: np.ndarray, R_finger: np.ndarray, o_finger: np.ndarray,
          finger_step: np.ndarray, k: np.ndarray, W_ground: np.ndarray, m_com: np.ndarray,
          x_out: np.ndarray) -> tuple[float, int]:
    """The lowest exact energy over the starts themselves and :func:`minimise` from each.

    A candidate replaces the best so far only if it is lower by more than ``tie``, so that between equal
    energies the earlier wins (the first start is zero motion: a resting object stays exactly at rest
    rather than creeping by rounding).

    Args:
        starts: array, shape (K, 6).
        tie: energy.
        The rest as :func:`minimise`.

    Returns:
        The energy of the answer (written into x_out) and the number of energy evaluations.
    """
    work = scratch(D_finger.shape[0])
    grad = np.empty(6)
    H = np.empty((6, 6))
    x = np.empty(6)
    best = np.inf
    evaluations = 0
    for s in range(starts.shape[0]):
        E = evaluate(starts[s], D_ground, D_finger, c, e0, A, Sigma, R_finger, o_finger, finger_step, k, W_ground,
                     m_com, 0.0, False, grad, H, work)
        evaluations += 1
        if E < best - tie or s == 0:
            best = E
            for i in range(6):
                x_out[i] = starts[s, i]
    for s in range(starts.shape[0]):
        E, n = minimise(starts[s], lo, hi, scale, eps_schedule, max_iterations, D_ground, D_finger, c, e0, A, Sigma,
                        R_finger, o_finger, finger_step, k, W_ground, m_com, x)
        evaluations += n
        if E < best - tie:
            best = E
            for i in range(6):
                x_out[i] = x[i]
    return best, evaluations
