"""Conditional kernel densities over rigid-body motions (section II-B of the paper).

A motion is a position p (3,) and a unit quaternion quat (4,) x y z w. The motion kernel is a Gaussian in
position times a quaternion kernel, with distance lin·|p − p'|² + ang·(1 − |quat·quat'|) (so quat and
−quat are the same rotation); lin = 1 / (2 σ_p²). The conditioning variables c (d,) get a product of
Gaussian kernels, one per dimension, with widths h·s_d (s_d the spread of dimension d in the training
data). The conditional density is

    p(m | c) = Σ_j K_c(c, c_j) K_m(m, m_j) / Σ_j K_c(c, c_j),

normalised: the position kernel w.r.t. Lebesgue measure on R³, the rotation kernel w.r.t. the Haar
probability measure on SO(3). The sums run over the ``k`` nearest training points in the scaled
conditioning space (a cKDTree), so a query costs O(k log N), not O(N).

Bandwidths (σ_p, ang, h) maximise the leave-one-out log-likelihood of a random subsample of the data,
within bounds that stop the many exactly repeated "object at rest" motions from shrinking them to zero.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import integrate, optimize
from scipy.spatial import cKDTree

from predictors.sampling import logsumexp


@functools.lru_cache(maxsize=4096)
def _log_quaternion_normaliser(ang: float) -> float:
    """log ∫_SO(3) exp(−ang (1 − |q·q0|)) dR under the Haar probability measure.

    The relative rotation angle θ has density (1 − cos θ)/π on [0, π] and |q·q0| = cos(θ/2).
    """
    upper = min(math.pi, 40.0 / math.sqrt(max(ang, 1e-12)))
    value, _ = integrate.quad(lambda t: math.exp(-ang * (1.0 - math.cos(t / 2))) * (1.0 - math.cos(t)) / math.pi,
                              0.0, upper, limit=200, epsabs=0.0, epsrel=1e-10)
    return math.log(value)


def log_motion_normaliser(sigma_p: float, ang: float) -> float:
    """log of the motion kernel's normalising constant's inverse: −log(∫ K_m).

    Args:
        sigma_p: position bandwidth, metres.
        ang: quaternion kernel concentration.
    """
    return -1.5 * math.log(2.0 * math.pi * sigma_p**2) - _log_quaternion_normaliser(round(float(ang), 9))


@dataclass(frozen=True)
class Bandwidths:
    """Kernel widths of a :class:`ConditionalMotionKDE`.

    Attributes:
        sigma_p: the position kernel's standard deviation, metres (lin = 1/(2 σ_p²)).
        ang: the quaternion kernel's concentration.
        h: array, shape (d,): the conditioning kernels' widths, in units of each dimension's spread.
    """

    sigma_p: float
    ang: float
    h: np.ndarray

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Bandwidths) and self.sigma_p == other.sigma_p and self.ang == other.ang
                and np.array_equal(self.h, other.h))


@dataclass(frozen=True)
class BandwidthBounds:
    """Bounds on the bandwidths searched by the leave-one-out fit.

    ``sigma_p_min`` and ``ang_max`` stand for the resolution of the recorded poses: motions of an object
    at rest repeat exactly, and without a floor their leave-one-out likelihood grows without bound as the
    kernels shrink.
    """

    sigma_p_min: float = 1e-4
    sigma_p_max: float = 0.05
    ang_min: float = 1.0
    ang_max: float = 4e5
    h_min: float = 0.02
    h_max: float = 5.0


class ConditionalMotionKDE:
    """p(motion | conditioning variables), a kernel density with a neighbour search (section II-B).

    Args:
        conditions: array, shape (N, d), the training conditioning variables.
        p: array, shape (N, 3), the training motions' positions.
        quat: array, shape (N, 4), their quaternions (x y z w, unit).
        scale: array, shape (d,), the spread s_d of each conditioning dimension.
        bandwidths: the kernel widths.
        k: how many nearest training points (in the scaled conditioning space) each query sums over.
    """

    def __init__(self, conditions: np.ndarray, p: np.ndarray, quat: np.ndarray, scale: np.ndarray,
                 bandwidths: Bandwidths, *, k: int = 64) -> None:
        self.conditions = np.asarray(conditions, dtype=float)
        self.p = np.asarray(p, dtype=float)
        self.quat = np.asarray(quat, dtype=float)
        self.scale = np.asarray(scale, dtype=float)
        self.bandwidths = bandwidths
        self.k = int(min(k, len(self.p)))
        if self.conditions.ndim != 2 or len(self.conditions) != len(self.p) or len(self.p) != len(self.quat):
            raise ValueError("conditions, p and quat must have the same number of rows")
        if len(self.p) == 0:
            raise ValueError("a kernel density needs at least one training motion")
        self._tree = cKDTree(self.conditions / (self.scale * bandwidths.h))
        self._log_norm = log_motion_normaliser(bandwidths.sigma_p, bandwidths.ang)

    @property
    def n(self) -> int:
        return len(self.p)

    @classmethod
    def fit(cls, conditions: np.ndarray, p: np.ndarray, quat: np.ndarray, *, rng: np.random.Generator,
            scale_floor: np.ndarray | float = 1e-6, bounds: BandwidthBounds = BandwidthBounds(),
            fit_samples: int = 600, k: int = 64, groups: np.ndarray | None = None,
            dim_groups: list[list[int]] | None = None) -> "ConditionalMotionKDE":
        """Choose the bandwidths by leave-one-out likelihood and build the density.

        Args:
            conditions: array, shape (N, d).
            p: array, shape (N, 3).
            quat: array, shape (N, 4).
            rng: draws the subsample the bandwidths are fitted on.
            scale_floor: array, shape (d,) or scalar, the smallest spread s_d (for nearly constant dimensions).
            bounds: the bandwidth search bounds.
            fit_samples: the subsample's size (the fit costs O(fit_samples²) per evaluation).
            k: neighbours per query.
            groups: array, shape (N,), e.g. the trial each sample came from: leave-one-out leaves out the
                sample's whole group (consecutive steps of one push are nearly copies of each other, and
                leaving out one of them alone would pick kernels too narrow to generalise). None: each
                sample is its own group.
            dim_groups: conditioning dimensions that share one width h (e.g. the three coordinates of a
                position); None: all share one.
        """
        conditions = np.asarray(conditions, dtype=float)
        p, quat = np.asarray(p, dtype=float), np.asarray(quat, dtype=float)
        quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
        scale = np.maximum(conditions.std(axis=0), scale_floor) if len(conditions) > 1 else \
            np.maximum(np.ones(conditions.shape[1]), scale_floor)
        bandwidths = fit_bandwidths(conditions / scale, p, quat, rng=rng, bounds=bounds, fit_samples=fit_samples,
                                    groups=groups, dim_groups=dim_groups)
        return cls(conditions, p, quat, scale, bandwidths, k=k)

    def neighbours(self, condition: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The training points nearest to one condition and their normalised log conditioning weights.

        Args:
            condition: array, shape (d,), or (F, d) for F conditions at once.

        Returns:
            index: array, shape (k,) or (F, k). log_weight: array, same shape, logsumexp = 0 along the last axis.
        """
        z = np.asarray(condition, dtype=float) / (self.scale * self.bandwidths.h)
        dist, index = self._tree.query(z, k=self.k)
        if self.k == 1:
            dist, index = np.asarray(dist)[..., None], np.asarray(index)[..., None]
        log_w = -0.5 * dist**2
        return index, log_w - logsumexp(log_w, axis=-1, keepdims=True)

    def log_density_given(self, index: np.ndarray, log_weight: np.ndarray, p: np.ndarray,
                          quat: np.ndarray) -> np.ndarray:
        """log p(m | c) for many candidate motions sharing one condition (from :meth:`neighbours`).

        Args:
            index, log_weight: from :meth:`neighbours`, arrays, shape (k,), or (F, k) for F conditions.
            p: array, shape (..., 3), or (..., F, 3): candidate positions (for each condition).
            quat: array, shape (..., 4), or (..., F, 4): candidate unit quaternions.

        Returns:
            array, shape (...).
        """
        bw = self.bandwidths
        dp2 = ((p[..., None, :] - self.p[index]) ** 2).sum(-1)
        d_quat = 1.0 - np.abs(np.einsum("...i,...ki->...k", quat, self.quat[index]))
        log_k = log_weight - dp2 / (2.0 * bw.sigma_p**2) - bw.ang * d_quat
        return logsumexp(log_k, axis=-1) + self._log_norm

    def log_density(self, conditions: np.ndarray, p: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """log p(m_i | c_i) for pairs of conditions and motions.

        Args:
            conditions: array, shape (M, d).
            p: array, shape (M, 3).
            quat: array, shape (M, 4).

        Returns:
            array, shape (M,).
        """
        out = np.empty(len(p))
        for i in range(len(p)):
            index, log_w = self.neighbours(conditions[i])
            out[i] = self.log_density_given(index, log_w, p[i], quat[i])
        return out

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """The density as plain arrays (for an .npz model file, no pickle)."""
        bw = self.bandwidths
        return {f"{prefix}/conditions": self.conditions, f"{prefix}/p": self.p, f"{prefix}/q": self.quat,
                f"{prefix}/scale": self.scale,
                f"{prefix}/bandwidths": np.array([bw.sigma_p, bw.ang]), f"{prefix}/h": np.asarray(bw.h, dtype=float),
                f"{prefix}/k": np.array(self.k)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], prefix: str) -> "ConditionalMotionKDE":
        """Inverse of :meth:`arrays`; raises KeyError or ValueError on malformed arrays."""
        sigma_p, ang = (float(v) for v in arrays[f"{prefix}/bandwidths"])
        h = np.asarray(arrays[f"{prefix}/h"], dtype=float)
        if not (sigma_p > 0 and ang > 0 and np.all(h > 0)) or h.shape != (arrays[f"{prefix}/conditions"].shape[1],):
            raise ValueError(f"{prefix}: bandwidths must be positive")
        return cls(arrays[f"{prefix}/conditions"], arrays[f"{prefix}/p"], arrays[f"{prefix}/q"],
                   arrays[f"{prefix}/scale"], Bandwidths(sigma_p, ang, h), k=int(arrays[f"{prefix}/k"]))


def fit_bandwidths(z: np.ndarray, p: np.ndarray, quat: np.ndarray, *, rng: np.random.Generator,
                   bounds: BandwidthBounds = BandwidthBounds(), fit_samples: int = 600,
                   groups: np.ndarray | None = None, dim_groups: list[list[int]] | None = None) -> Bandwidths:
    """Bandwidths maximising the leave-one-out conditional log-likelihood on a random subsample.

    Args:
        z: array, shape (N, d), conditioning variables already divided by their spread.
        p: array, shape (N, 3).
        quat: array, shape (N, 4), unit.
        rng: draws the subsample.
        bounds: the search box.
        fit_samples: the subsample's size.
        groups: array, shape (N,): leave out the sample's whole group (see :meth:`ConditionalMotionKDE.fit`).
        dim_groups: conditioning dimensions sharing one width (see :meth:`ConditionalMotionKDE.fit`).

    Returns:
        The bandwidths.
    """
    # Motions of an object at rest repeat exactly, and their leave-one-out likelihood grows without bound
    # as the kernels shrink: the bounds' floors (sigma_p_min, ang_max) stop that. They stay in the fit,
    # because telling resting states from moving ones is much of what the conditioning kernels must do.
    groups = np.arange(len(p)) if groups is None else np.asarray(groups)
    n = len(p)
    if n > fit_samples:
        pick = rng.choice(n, size=fit_samples, replace=False)
        z, p, quat, groups = z[pick], p[pick], quat[pick], groups[pick]
        n = fit_samples
    d = z.shape[1]
    dim_groups = [list(range(d))] if dim_groups is None else [list(g) for g in dim_groups]
    G = len(dim_groups)

    def widths(h_groups: np.ndarray) -> np.ndarray:
        h = np.empty(d)
        for g, dims in zip(h_groups, dim_groups):
            h[dims] = g
        return h

    if n < 3:
        return Bandwidths(sigma_p=float(np.clip(0.005, bounds.sigma_p_min, bounds.sigma_p_max)),
                          ang=float(np.clip(1000.0, bounds.ang_min, bounds.ang_max)), h=np.ones(d))
    dz2 = np.stack([((z[:, None, dims] - z[None, :, dims]) ** 2).sum(-1) for dims in dim_groups])  # (G, n, n)
    dp2 = ((p[:, None, :] - p[None, :, :]) ** 2).sum(-1)
    d_quat = 1.0 - np.abs(quat @ quat.T)
    eye = groups[:, None] == groups[None, :]
    if eye.all():  # a single group: fall back to leaving out single samples
        eye = np.eye(n, dtype=bool)
    lo = np.log([bounds.sigma_p_min, bounds.ang_min] + [bounds.h_min] * G)
    hi = np.log([bounds.sigma_p_max, bounds.ang_max] + [bounds.h_max] * G)

    def negative_loo(theta: np.ndarray) -> float:
        sigma_p, ang, *h = np.exp(np.clip(theta, lo, hi))
        log_kc = np.where(eye, -np.inf, -np.einsum("g,gij->ij", 0.5 / np.square(h), dz2))
        log_km = -dp2 / (2.0 * sigma_p**2) - ang * d_quat
        ll = logsumexp(log_kc + log_km, axis=1) - logsumexp(log_kc, axis=1)
        ll = ll[np.isfinite(ll)]  # a sample whose group is all there is has no left-out estimate
        value = -(ll.mean() + log_motion_normaliser(sigma_p, ang))
        # outside the box: the clipped value plus a slope back towards it
        return float(value + 10.0 * np.sum(np.maximum(theta - hi, 0) + np.maximum(lo - theta, 0)))

    # rule-of-thumb start: Scott's factor for the conditioning, the data's spread for the motion
    spread_p = float(np.sqrt(np.mean(np.var(p, axis=0)))) + bounds.sigma_p_min
    spread_quat = float(np.mean(d_quat)) + 1.0 / bounds.ang_max
    start = np.clip(np.log([0.3 * spread_p, 1.0 / spread_quat] + [n ** (-1.0 / (d + 4))] * G), lo, hi)
    # a simplex that starts wide (factors of e) so a poor start is left quickly
    simplex = np.vstack([start, start + np.diag([1.0, 1.5] + [1.0] * G)])
    best = optimize.minimize(negative_loo, start, method="Nelder-Mead",
                             options={"xatol": 0.03, "fatol": 1e-3, "maxiter": 150 * (2 + G),
                                      "initial_simplex": simplex})
    sigma_p, ang, *h = np.exp(np.clip(best.x, lo, hi))
    return Bandwidths(sigma_p=float(sigma_p), ang=float(ang), h=widths(np.array(h)))
