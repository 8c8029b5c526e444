"""The surface finger contact (predictors/physics/finger_contact.py) and the energy of many candidate motions
with it (eq. 13-17, ``finger_model: surface``), compiled with numba.

The tracker scores a step's 1200 candidate motions and runs a differential evolution of about 25 energy
calls per frame; in numpy each call made about 60 array operations and one k-d tree query per finger sphere,
and that overhead, not the arithmetic, was most of the tracker's time (docs/track.md, "Speed"). Here the
loops over candidates, particles and finger spheres are compiled, and the nearest surface sample is found
in a grid made once per surface sample:

Each grid cell (``CELL`` wide) lists the samples that can be the nearest one, within the largest look-up
bound, of any point in the cell: those within min(d + h, bound) + h of its centre, d the centre's nearest
sample's distance and h the cell's half diagonal (the nearest sample of a point in the cell lies no farther
than d + h from it, and the point no farther than h from the centre). Each cell's list is sorted by distance
to the centre, so a look-up stops at the first sample that cannot beat the best so far. A look-up therefore
returns what ``scipy.spatial.cKDTree.query(x, distance_upper_bound=b)`` returns — the nearest sample at a
distance below b, or none — with the same squared distances (ties, of measure zero, may pick another
sample). The energies agree with the numpy code of :meth:`PhysicsExpert.energy` to rounding
(tests/test_surface_kernels.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

CELL = 0.005  # metres: the look-up grid's cell (5 mm: ~0.5 s to build for 6000 samples, ~100 per cell)

# layout of the constants vector (see pack_surface_constants)
C_A, C_GG, C_F, C_R, GROUND_CONTACT, GROUND_MARGIN, C_FF, FINGER_CONTACT, RMS, TANGENTIAL, FRICTION = range(11)


class SurfaceGrid:
    """The look-up grid of a surface sample (see the module's docstring).

    Args:
        p_surface: array, shape (P, 3), the samples.
        bound: metres, the largest look-up bound any query will use.
        cell: metres, the cells' width.

    Attributes:
        origin: array, shape (3,), the grid's lower corner. dims: array, shape (3,), int64, cells per axis.
        lower: array, shape (C,), a lower bound of any point's distance to the samples, per cell. box: array,
            shape (2, 3), the samples' bounding box.
        starts: array, shape (C + 1,), int64: cell c's candidates are ``members[starts[c]:starts[c + 1]]``.
        members: array, shape (M,), int64, sample indices. reach: array, shape (M,), their distance to their
            cell's centre, ascending within each cell.
    """

    def __init__(self, p_surface: np.ndarray, *, bound: float, cell: float = CELL) -> None:
        from scipy.spatial import cKDTree

        p = np.ascontiguousarray(p_surface, dtype=float)
        self.cell = float(cell)
        self.bound = float(bound)
        # outside the samples' box widened by the bound and a cell no sample is within the bound
        self.origin = p.min(axis=0) - self.bound - self.cell
        self.dims = np.ceil((p.max(axis=0) + self.bound + self.cell - self.origin) / self.cell).astype(np.int64)
        index = np.indices(self.dims).reshape(3, -1).T
        centres = self.origin + (index + 0.5) * self.cell
        half = 0.5 * math.sqrt(3.0) * self.cell
        tree = cKDTree(p)
        d, _ = tree.query(centres)
        self.lower = d - half
        self.box = np.stack([p.min(axis=0), p.max(axis=0)])  # the samples' bounding box, shape (2, 3)
        active = np.flatnonzero(self.lower < self.bound)
        radius = np.minimum(d[active] + half, self.bound) + half
        found = tree.query_ball_point(centres[active], radius, return_sorted=False)
        counts = np.zeros(len(centres), dtype=np.int64)
        counts[active] = [len(f) for f in found]
        self.starts = np.concatenate([[0], np.cumsum(counts)])
        members = np.fromiter((i for f in found for i in f), dtype=np.int64, count=int(self.starts[-1]))
        cell_of = np.repeat(np.arange(len(centres)), counts)
        reach = np.sqrt(np.sum((p[members] - centres[cell_of]) ** 2, axis=1))
        order = np.lexsort((reach, cell_of))  # by cell, then by distance to the cell's centre
        self.members, self.reach = members[order], reach[order]


@njit(cache=True)
def _nearest(x: float, y: float, z: float, bound: float, origin, cell: float, dims, lower, starts, members, reach,
             p_surface) -> tuple[float, int]:
    """The nearest sample closer than ``bound`` to (x, y, z): its distance and index, or (inf, -1)."""
    fi = (x - origin[0]) / cell
    fj = (y - origin[1]) / cell
    fk = (z - origin[2]) / cell
    if not (0.0 <= fi < dims[0] and 0.0 <= fj < dims[1] and 0.0 <= fk < dims[2]):
        return math.inf, -1
    c = (int(fi) * dims[1] + int(fj)) * dims[2] + int(fk)
    if lower[c] >= bound:
        return math.inf, -1
    half = 0.8660254037844386 * cell
    best2 = bound * bound
    best = -1
    for m in range(starts[c], starts[c + 1]):
        limit = reach[m] - half  # no later member of the cell comes nearer than this
        if limit > 0.0 and limit * limit >= best2:
            break
        s = members[m]
        dx, dy, dz = x - p_surface[s, 0], y - p_surface[s, 1], z - p_surface[s, 2]
        d2 = dx * dx + dy * dy + dz * dz
        if d2 < best2:
            best2 = d2
            best = s
    if best < 0:
        return math.inf, -1
    return math.sqrt(best2), best


@njit(cache=True)
def _distance_bound(x: float, y: float, z: float, origin, cell: float, dims, lower, box) -> float:
    """A lower bound of the distance from (x, y, z) to every sample: the cell's, or outside the grid the
    distance to the samples' bounding box."""
    fi = (x - origin[0]) / cell
    fj = (y - origin[1]) / cell
    fk = (z - origin[2]) / cell
    if 0.0 <= fi < dims[0] and 0.0 <= fj < dims[1] and 0.0 <= fk < dims[2]:
        return lower[(int(fi) * dims[1] + int(fj)) * dims[2] + int(fk)]
    dx = max(box[0, 0] - x, 0.0, x - box[1, 0])
    dy = max(box[0, 1] - y, 0.0, y - box[1, 1])
    dz = max(box[0, 2] - z, 0.0, z - box[1, 2])
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def _reachable(R_object, t_object, spheres, bound, origin, cell, dims, lower, box, keep) -> int:
    """Which finger spheres any of the poses (R_object (M, 3, 3), t_object (M, 3)) can bring within their
    bound of the surface: their indices, ascending, into keep (J,); returns how many.

    Pose m places sphere j within |t_m − t_0| + ‖R_m − R_0‖_F |p_j − t_0| of where pose 0 places it (the
    Frobenius norm bounds the spectral one), so a sphere whose distance from the samples at pose 0 exceeds
    its bound by more than that is out of reach at every pose: leaving it out changes no contact."""
    max_t = 0.0
    max_R = 0.0
    for m in range(1, R_object.shape[0]):
        dt = 0.0
        dR = 0.0
        for i in range(3):
            dt += (t_object[m, i] - t_object[0, i]) ** 2
            for j in range(3):
                dR += (R_object[m, i, j] - R_object[0, i, j]) ** 2
        max_t = max(max_t, math.sqrt(dt))
        max_R = max(max_R, math.sqrt(dR))
    R, t = R_object[0], t_object[0]
    n = 0
    for j in range(spheres.shape[0]):
        wx, wy, wz = spheres[j, 0] - t[0], spheres[j, 1] - t[1], spheres[j, 2] - t[2]
        x = R[0, 0] * wx + R[1, 0] * wy + R[2, 0] * wz
        y = R[0, 1] * wx + R[1, 1] * wy + R[2, 1] * wz
        z = R[0, 2] * wx + R[1, 2] * wy + R[2, 2] * wz
        spread = max_t + max_R * math.sqrt(wx * wx + wy * wy + wz * wz)
        if _distance_bound(x, y, z, origin, cell, dims, lower, box) < bound[j] + spread:
            keep[n] = j
            n += 1
    return n


@njit(cache=True)
def _contact(R, t, spheres, keep, n_keep, radii, bound, origin, cell, dims, lower, starts, members, reach,
             p_surface, n_surface) -> tuple[float, int]:
    """One pose's deepest finger sphere (FingerContact.contact) among spheres[keep[:n_keep]]: its depth and
    the index of the object's surface sample nearest it. R (3, 3), t (3,): the object's pose; spheres
    (J, 3): world centres."""
    best_depth = -math.inf
    best_index = -1
    for jj in range(n_keep):
        j = keep[jj]
        wx, wy, wz = spheres[j, 0] - t[0], spheres[j, 1] - t[1], spheres[j, 2] - t[2]
        # object frame: Rᵀ (p − t)
        x = R[0, 0] * wx + R[1, 0] * wy + R[2, 0] * wz
        y = R[0, 1] * wx + R[1, 1] * wy + R[2, 1] * wz
        z = R[0, 2] * wx + R[1, 2] * wy + R[2, 2] * wz
        d, s = _nearest(x, y, z, bound[j], origin, cell, dims, lower, starts, members, reach, p_surface)
        if s < 0:
            continue  # farther than its bound: never the contact
        side = ((x - p_surface[s, 0]) * n_surface[s, 0] + (y - p_surface[s, 1]) * n_surface[s, 1]
                + (z - p_surface[s, 2]) * n_surface[s, 2])
        depth = radii[j] - (d if side >= 0.0 else -d)
        if depth > best_depth:
            best_depth = depth
            best_index = s
    if best_index < 0:  # every sphere out of reach: the tip reports its bound, at the last sample
        return radii[0] - bound[0], p_surface.shape[0] - 1
    return best_depth, best_index


@njit(cache=True)
def contacts(R_object, t_object, spheres, radii, bound, origin, cell, dims, lower, box, starts, members, reach,
             p_surface, n_surface, depth, index) -> None:
    """:func:`_contact` of many poses (R_object (M, 3, 3), t_object (M, 3)) into depth (M,) and index (M,)."""
    if R_object.shape[0] == 0:
        return
    keep = np.empty(spheres.shape[0], dtype=np.int64)
    n_keep = _reachable(R_object, t_object, spheres, bound, origin, cell, dims, lower, box, keep)
    for m in range(R_object.shape[0]):
        depth[m], index[m] = _contact(R_object[m], t_object[m], spheres, keep, n_keep, radii, bound, origin, cell,
                                      dims, lower, starts, members, reach, p_surface, n_surface)


def pack_surface_constants(config, *, friction: bool) -> np.ndarray:
    """The constants vector of :func:`energies`, array, shape (11,).

    Args:
        config: a ``PhysicsConfig``.
        friction: whether friction with the finger counts (``C_ff`` > 0 and the finger at t known).
    """
    k = np.zeros(11)
    k[C_A], k[C_GG], k[C_F], k[C_R] = config.C_a, config.C_g * config.gravity, config.C_f, config.C_r
    k[GROUND_CONTACT], k[GROUND_MARGIN] = config.ground_contact, config.ground_margin
    k[C_FF], k[FINGER_CONTACT] = config.C_ff, config.finger_contact
    k[RMS] = 1.0 if config.acceleration == "rms" else 0.0
    k[TANGENTIAL] = 1.0 if config.friction_tangential else 0.0
    k[FRICTION] = 1.0 if friction else 0.0
    return k


@njit(cache=True)
def energies(T_now, T_prev, q, p_centroid, offsets, second_moment, spheres, finger_step, radii, bound, origin, cell,
             dims, lower, box, starts, members, reach, p_surface, n_surface, k, out) -> None:
    """E(q) (eq. 13) of every pose's candidates, the finger's contact measured on the surface.

    Args:
        T_now: array, shape (M, 4, 4), the object now. T_prev: one step ago.
        q: array, shape (M, S, 6), each pose's candidate motions about its particles' centroid.
        p_centroid: array, shape (3,), the particles' centroid, object frame.
        offsets: array, shape (G, 3), the particles that can touch the table, less the centroid, object frame.
        second_moment: array, shape (3, 3), the particles' second moment about the centroid, object frame.
        spheres: array, shape (J, 3), the finger's spheres at t+1, world. finger_step: array, shape (3,),
            the finger's translation from t to t+1.
        radii, bound: array, shape (J,), the spheres' radii and look-up bounds (FingerContact).
        origin ... reach: the :class:`SurfaceGrid`'s arrays. p_surface, n_surface: array, shape (P, 3), the samples.
        k: array, shape (11,), :func:`pack_surface_constants`.
        out: array, shape (M, S), written.
    """
    S = q.shape[1]
    Rq = np.empty((3, 3))
    Rn_all = np.empty((S, 3, 3))
    tn_all = np.empty((S, 3))
    partial = np.empty(S)
    keep = np.empty(spheres.shape[0], dtype=np.int64)
    D = np.empty((offsets.shape[0], 3))
    for m in range(T_now.shape[0]):
        R = T_now[m, :3, :3]
        t = T_now[m, :3, 3]
        c0 = R[0, 0] * p_centroid[0] + R[0, 1] * p_centroid[1] + R[0, 2] * p_centroid[2] + t[0]
        c1 = R[1, 0] * p_centroid[0] + R[1, 1] * p_centroid[1] + R[1, 2] * p_centroid[2] + t[1]
        c2 = R[2, 0] * p_centroid[0] + R[2, 1] * p_centroid[1] + R[2, 2] * p_centroid[2] + t[2]
        P = T_prev[m, :3, :3]
        t_prev = T_prev[m, :3, 3]
        e0 = c0 - (P[0, 0] * p_centroid[0] + P[0, 1] * p_centroid[1] + P[0, 2] * p_centroid[2] + t_prev[0])
        e1 = c1 - (P[1, 0] * p_centroid[0] + P[1, 1] * p_centroid[1] + P[1, 2] * p_centroid[2] + t_prev[1])
        e2 = c2 - (P[2, 0] * p_centroid[0] + P[2, 1] * p_centroid[1] + P[2, 2] * p_centroid[2] + t_prev[2])
        # A = R_prev Rᵀ (orientation now → one step ago), Σ_w = R Σ Rᵀ
        A = np.ascontiguousarray(P) @ np.ascontiguousarray(R).T
        Sigma = np.ascontiguousarray(R) @ second_moment @ np.ascontiguousarray(R).T
        for i in range(offsets.shape[0]):
            for a in range(3):
                D[i, a] = R[a, 0] * offsets[i, 0] + R[a, 1] * offsets[i, 1] + R[a, 2] * offsets[i, 2]
        for s in range(q.shape[1]):
            tx, ty, tz = q[m, s, 0], q[m, s, 1], q[m, s, 2]
            _rodrigues(q[m, s, 3], q[m, s, 4], q[m, s, 5], Rq)
            ex, ey, ez = tx - e0, ty - e1, tz - e2
            if k[RMS] > 0.5:  # C_a sqrt(tr(B Σ Bᵀ) + |e|²), B = R(q) − 2I + A
                tr = 0.0
                for i in range(3):
                    for j in range(3):
                        bij = Rq[i, j] + A[i, j] - (2.0 if i == j else 0.0)
                        for n in range(3):
                            bin_ = Rq[i, n] + A[i, n] - (2.0 if i == n else 0.0)
                            tr += bij * Sigma[j, n] * bin_
                E = k[C_A] * math.sqrt(max(tr + ex * ex + ey * ey + ez * ez, 0.0))
            else:
                E = k[C_A] * math.sqrt(ex * ex + ey * ey + ez * ez)
            E += k[C_GG] * ((c2 + tz) - c2)  # eq. 15 / N: the centroid's fall
            # the table: friction over V_f (eq. 16 / |V_f|) and penetration (eq. 17)
            n_contact = 0
            slide = 0.0
            pen = 0.0
            for i in range(D.shape[0]):
                dx, dy, dz = D[i, 0], D[i, 1], D[i, 2]
                ax = Rq[0, 0] * dx + Rq[0, 1] * dy + Rq[0, 2] * dz
                ay = Rq[1, 0] * dx + Rq[1, 1] * dy + Rq[1, 2] * dz
                az = Rq[2, 0] * dx + Rq[2, 1] * dy + Rq[2, 2] * dz
                z_now = dz + c2
                z_next = az + c2 + tz
                if z_next < k[GROUND_CONTACT] or z_now < k[GROUND_CONTACT]:
                    n_contact += 1
                    mx, my = (ax + c0 + tx) - (dx + c0), (ay + c1 + ty) - (dy + c1)
                    if k[TANGENTIAL] > 0.5:
                        slide += math.sqrt(mx * mx + my * my)
                    else:
                        mz = (az + c2 + tz) - (dz + c2)
                        slide += math.sqrt(mx * mx + my * my + mz * mz)
                d = k[GROUND_MARGIN] - z_next
                if d > 0.0:
                    pen += d
            E += k[C_F] * slide / max(n_contact, 1)
            E += k[C_R] * pen
            # the object after the motion: R_next = R(q) R, t_next = R(q) (t − c) + c + t(q)
            Rn, tn = Rn_all[s], tn_all[s]
            for i in range(3):
                for j in range(3):
                    Rn[i, j] = Rq[i, 0] * R[0, j] + Rq[i, 1] * R[1, j] + Rq[i, 2] * R[2, j]
            ux, uy, uz = t[0] - c0, t[1] - c1, t[2] - c2
            tn[0] = Rq[0, 0] * ux + Rq[0, 1] * uy + Rq[0, 2] * uz + c0 + tx
            tn[1] = Rq[1, 0] * ux + Rq[1, 1] * uy + Rq[1, 2] * uz + c1 + ty
            tn[2] = Rq[2, 0] * ux + Rq[2, 1] * uy + Rq[2, 2] * uz + c2 + tz
            partial[s] = E
        # the finger: one contact on the surface (finger_contact_energy), over the spheres this pose's
        # candidates can bring near it
        n_keep = _reachable(Rn_all, tn_all, spheres, bound, origin, cell, dims, lower, box, keep)
        for s in range(S):
            Rn, tn = Rn_all[s], tn_all[s]
            depth, si = _contact(Rn, tn, spheres, keep, n_keep, radii, bound, origin, cell, dims, lower, starts,
                                 members, reach, p_surface, n_surface)
            finger = k[C_R] * max(depth, 0.0)
            if k[FRICTION] > 0.5 and depth > -k[FINGER_CONTACT]:
                sx, sy, sz = p_surface[si, 0], p_surface[si, 1], p_surface[si, 2]
                # the contact point's slide relative to the finger, less its part along the normal
                r0 = (Rn[0, 0] * sx + Rn[0, 1] * sy + Rn[0, 2] * sz + tn[0]) - (
                    R[0, 0] * sx + R[0, 1] * sy + R[0, 2] * sz + t[0]) - finger_step[0]
                r1 = (Rn[1, 0] * sx + Rn[1, 1] * sy + Rn[1, 2] * sz + tn[1]) - (
                    R[1, 0] * sx + R[1, 1] * sy + R[1, 2] * sz + t[1]) - finger_step[1]
                r2 = (Rn[2, 0] * sx + Rn[2, 1] * sy + Rn[2, 2] * sz + tn[2]) - (
                    R[2, 0] * sx + R[2, 1] * sy + R[2, 2] * sz + t[2]) - finger_step[2]
                nx, ny, nz = n_surface[si, 0], n_surface[si, 1], n_surface[si, 2]
                w0 = Rn[0, 0] * nx + Rn[0, 1] * ny + Rn[0, 2] * nz
                w1 = Rn[1, 0] * nx + Rn[1, 1] * ny + Rn[1, 2] * nz
                w2 = Rn[2, 0] * nx + Rn[2, 1] * ny + Rn[2, 2] * nz
                along = r0 * w0 + r1 * w1 + r2 * w2
                g0, g1, g2 = r0 - along * w0, r1 - along * w1, r2 - along * w2
                finger += k[C_FF] * math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
            out[m, s] = partial[s] + finger


@njit(cache=True)
def _rodrigues(rx: float, ry: float, rz: float, R: np.ndarray) -> None:
    """R(r) into R (3, 3), as predictors.se3.rotation_from_rotvec (its small-angle branch included).

    The same formula as predictors.physics.kernels._rotation, written again on purpose: numba's on-disk
    cache recompiles a kernel when its own file changes, not when a function it calls from another file
    does, so an import would let an edit there leave this file's cached kernels stale."""
    theta2 = rx * rx + ry * ry + rz * rz
    if theta2 < 1e-8:
        a = 1.0 - theta2 / 6.0
        b = 0.5 - theta2 / 24.0
    else:
        theta = math.sqrt(theta2)
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / theta2
    R[0, 0] = 1.0 - b * (ry * ry + rz * rz)
    R[1, 1] = 1.0 - b * (rx * rx + rz * rz)
    R[2, 2] = 1.0 - b * (rx * rx + ry * ry)
    R[0, 1] = -a * rz + b * rx * ry
    R[1, 0] = a * rz + b * rx * ry
    R[0, 2] = a * ry + b * rx * rz
    R[2, 0] = -a * ry + b * rx * rz
    R[1, 2] = -a * rx + b * ry * rz
    R[2, 1] = a * rx + b * ry * rz
