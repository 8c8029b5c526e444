"""Fitting the minimum-energy expert's constants to recorded pushes (``pushtrack fit``, docs/physics.md).

Two stages:

1. **The most likely trajectory.** C_f, C_ff, C_a (eq. 14-16 and the finger's friction), the centre of mass's
   offset from the mesh's volume centroid (eq. 15 at the centre of mass, and the centre of the table's
   support pressure under it) and the support pressure's radial slope (``support_rim``,
   :func:`predictors.physics.energy.support_weights`), and on request the friction's power mean
   (``friction_norm``, in :data:`FRICTION_NORM_FIT_RANGE`), minimise the open-loop error of the deterministic most
   likely rollout (eq. 12 at every step, from the initial pose and the finger motion alone), averaged over
   the training trials that moved: E_av (eq. 23) when the trial knows the object's pose at every step,
   E_f (eq. 24) when it knows the first and the last only; the trials that toppled and those that did not
   weigh alike (:func:`balanced_mean`). Nelder-Mead (scipy) or a compass search (:func:`compass_search`) in
   coordinates scaled to [0, 1] (log-scaled for the constants), from the starting configuration, within a
   budget of evaluations. Nothing is drawn: the objective is a deterministic function of the constants.
   With ``validation`` > 0 a share of the moved trials (:func:`validation_split`) is held out of the
   objective, each new best is scored on them, and the constants kept are those they score best (early
   stopping, against fitting the training trials' noise).
2. **The temperature.** kT does not move the most likely trajectory; it sets the spread of ``--samples``.
   It is chosen so that the samples' central 90 % region (:func:`central_region`) holds the true final
   position in 90 % of the training trials: K trajectories per trial at a trial kT, the ratio z of the true
   final position's distance from the samples' median to the region's radius, and kT searched for where z's
   90th percentile is 1 by secant steps in (log kT, log z), then bisection once a bracket is known, a few
   passes with the same draws (common random numbers); the pass kept is the one whose training coverage is
   nearest 90 % (``_fit_kT``, ``chosen_pass``).

The rollouts of one evaluation run in ``jobs`` worker processes (each rollout is deterministic, so the
result does not depend on how they are shared out).
"""

from __future__ import annotations

import math
import multiprocessing
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize

from predictors.errors import BadInput
from predictors.formats.trial import Trial, load_trial
from predictors.metrics import errors_and_ranges, metric_points, score_trial, MIN_RANGE
from predictors.physics.config import FIT_FORMAT as FORMAT, SUPPORT_RIM_RANGE, PhysicsConfig
from predictors.physics.expert import PhysicsExpert
from predictors.physics.particles import object_particles
from predictors.rollout import rollout_most_likely, rollout_samples

COVERAGE = 0.9  # the central region's probability
# ``pushtrack fit --resolution fine``: a denser particle sample, most of it on the surface, and the finger
# inflated by 0.7 mm rather than the base's 3 mm: with 256 particles a wall's points lie about a centimetre
# apart, and the inflation that keeps the finger from slipping between them also makes it catch corners the
# real one slides past. Chosen on the training pushes of Zhou et al.'s logs (docs/physics.md, "The particle
# sample's resolution is what limits it"); a rollout costs about three times as much.
FINE_SAMPLE: dict[str, Any] = {"n_particles": 1024, "surface_fraction": 0.8, "finger_margin": 0.0007}

TOPPLE_TILT = math.radians(45.0)  # a trial whose object tilts this far from its start has toppled
COM_BOUND = 0.6  # the centre of mass is searched within this share of the mesh's half extents about its centroid
METHODS = ("nelder-mead", "compass")  # the first stage's search (fit's ``method``)
COMPASS_STEP = 0.25  # the compass search's first step, in the [0, 1]-scaled coordinates ...
COMPASS_MIN_STEP = 1.0 / 64.0  # ... halved after a sweep that moves nowhere, down to this
# the friction's power mean (``friction_norm``), when fitted: from Coulomb's sum over the support (1) to the
# quadratic limit surface's form (2), the two ends docs/physics.md ("The friction term's form") compares
FRICTION_NORM_FIT_RANGE = (1.0, 2.0)


@dataclass(frozen=True)
class Parameter:
    """One fitted constant: its range and whether it is searched on a log scale."""

    name: str
    lo: float
    hi: float
    log: bool

    def to_unit(self, value: float) -> float:
        if self.log:
            return (math.log(value) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (value - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        u = min(max(float(u), 0.0), 1.0)
        if self.log:
            return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)


def parameters(mesh_extents: np.ndarray, *, friction_norm: bool = False) -> tuple[Parameter, ...]:
    """The fitted constants of the first stage and their ranges (the centre of mass's from the mesh's extents,
    array, shape (3,), metres); with ``friction_norm``, the friction's power mean as well, last."""
    half = COM_BOUND * np.asarray(mesh_extents, dtype=float) / 2.0
    return (Parameter("C_f", 0.4, 40.0, True), Parameter("C_ff", 0.02, 20.0, True),
            Parameter("C_a", 0.05, 20.0, True),
            Parameter("com_x", -half[0], half[0], False), Parameter("com_y", -half[1], half[1], False),
            Parameter("com_z", -half[2], half[2], False), Parameter("support_rim", *SUPPORT_RIM_RANGE, False),
            ) + ((Parameter("friction_norm", *FRICTION_NORM_FIT_RANGE, False),) if friction_norm else ())


def config_with(base: PhysicsConfig, values: dict[str, float]) -> PhysicsConfig:
    """The base configuration with the first stage's values (``com_x``.. become ``com_offset``)."""
    changes = {k: float(v) for k, v in values.items() if not k.startswith("com_")}
    if any(k.startswith("com_") for k in values):
        changes["com_offset"] = (float(values["com_x"]), float(values["com_y"]), float(values["com_z"]))
    return base.replace(**changes)


def start_values(base: PhysicsConfig) -> dict[str, float]:
    """Where the first stage starts: the base configuration (the centre of mass at the volume centroid)."""
    com = base.com_offset if base.com_offset is not None else (0.0, 0.0, 0.0)
    return {"C_f": base.C_f, "C_ff": base.C_ff, "C_a": base.C_a, "com_x": com[0], "com_y": com[1],
            "com_z": com[2], "support_rim": base.support_rim, "friction_norm": base.friction_norm}


def compass_search(objective: Callable[[np.ndarray], float], u0: np.ndarray, *, max_evaluations: int,
                   step: float = COMPASS_STEP, min_step: float = COMPASS_MIN_STEP) -> tuple[np.ndarray, float]:
    """Minimise ``objective`` over the unit cube by a compass search (Kolda, Lewis and Torczon, "Optimization by
    direct search", SIAM Review 45, 2003, section 3.3), from ``u0``.

    One coordinate at a time, a step forward or back (the way that last succeeded on it first); a step that
    lowers the objective is taken at once. A sweep over every coordinate that takes no step halves the step,
    down to ``min_step``. Nelder-Mead's first simplex steps each coordinate to one side only and then moves as
    a whole; this tries both sides of every constant, one or two evaluations each, and so finds a constant
    that is better far from where it stands (docs/physics.md, the real pushes).

    Args:
        objective: of an array, shape (n,), in [0, 1].
        u0: the start, array, shape (n,).
        max_evaluations: the budget, the start's evaluation included.
        step, min_step: the first and the smallest step.

    Returns:
        The best point, array, shape (n,), and its value.
    """
    u = np.clip(np.asarray(u0, dtype=float), 0.0, 1.0)
    value = objective(u)
    evaluations = 1
    forward = np.ones(len(u))
    while evaluations < max_evaluations and step >= min_step:
        moved = False
        for j in range(len(u)):
            for sign in (forward[j], -forward[j]):
                v = u.copy()
                v[j] = min(max(u[j] + sign * step, 0.0), 1.0)
                if v[j] == u[j] or evaluations >= max_evaluations:
                    continue
                trial = objective(v)
                evaluations += 1
                if trial < value:
                    u, value, forward[j], moved = v, trial, sign, True
                    break
        if not moved:
            step /= 2.0
    return u, value


# -- the training trials -------------------------------------------------------------------------------------


@dataclass
class FitTrial:
    """One training trial as the fit uses it.

    Attributes:
        path: its directory.
        steps: array, shape (K,), the steps whose object pose is known (0 first).
        T_world_object_known: array, shape (K, 4, 4), the poses there.
        complete: whether every step is known (E_av) or not (E_f from the endpoints).
        moved: whether the object moved ``MIN_RANGE`` by any known step.
        toppled: whether it fell over: the world's vertical, seen from the object, turned more than
            ``TOPPLE_TILT`` from where it started at some known step (the outcome group of
            :func:`balanced_mean`).
    """

    path: Path
    trial: Trial
    steps: np.ndarray
    T_world_object_known: np.ndarray
    complete: bool
    moved: bool
    p_object_metric: np.ndarray = field(repr=False)
    toppled: bool = False


def object_name(trial: Trial) -> str:
    """The trial's object name (meta.json ``object.name``; the mesh's file name when it has none)."""
    name = trial.meta["object"].get("name")
    return str(name) if name else str(trial.meta["object"]["mesh"])


def load_fit_trials(paths: Sequence[Path], *, require_motion: bool = True) -> list[FitTrial]:
    """Read the training trials and check them: ground truth present, one object, at least one moved (unless
    not ``require_motion``).

    Raises:
        BadInput: a trial without object.txt, trials of different objects, or none that moved.
    """
    out: list[FitTrial] = []
    points: dict[str, np.ndarray] = {}
    first = None
    for path in paths:
        trial = load_trial(path)
        if not trial.has_ground_truth:
            raise BadInput(trial.path / "object.txt", "no such file (fitting needs the recorded object motion)")
        name = object_name(trial)
        if first is None:
            first = (name, trial.path)
        elif name != first[0]:
            raise BadInput(trial.path / "meta.json", f"is a push of {name!r}, {first[1]} of {first[0]!r}: fit one"
                                                     " object at a time (its centre of mass and support are its own)")
        steps, T = trial.known_ground_truth()
        if name not in points:
            points[name] = metric_points(trial.mesh)
        p = points[name]
        _, R = errors_and_ranges(T, T, p)  # the range of each known pose from the first
        complete = len(steps) == trial.steps + 1
        up = T[:, 2, :3] @ T[0, 2, :3]  # the world's up in the object frame, against its start: no yaw in it
        out.append(FitTrial(path=trial.path, trial=trial, steps=np.asarray(steps), T_world_object_known=T,
                            complete=complete, moved=bool((R[1:] >= MIN_RANGE).any()), p_object_metric=p,
                            toppled=bool((up < math.cos(TOPPLE_TILT)).any())))
    if not out:
        raise BadInput("SET", "no trials given")
    if require_motion and not any(t.moved for t in out):
        where = paths[0].parent if len(paths) > 1 else paths[0]
        raise BadInput(where, f"none of its {len(out)} trials moves the object {MIN_RANGE * 1000:.0f} mm:"
                              " nothing to fit")
    return out


def balanced_mean(errors: Sequence[float], toppled: Sequence[bool]) -> float:
    """The first stage's objective: the mean of the errors of the trials that toppled and the mean of those
    that did not, averaged (the plain mean when every trial is of one kind).

    A push either slides a tall object or topples it, and a rollout on the wrong branch errs an order of
    magnitude more than one on the right branch (a wrongly toppled tallbox ends far from where a slide
    leaves it). With the plain mean over 16 trials that topple and 4 that slide, the fit bought its gain on
    the majority with constants that topple the sliders (docs/physics.md, "Why the tallbox's fit generalises
    badly"); weighing the two outcomes alike asks for constants that get both right. The outcome is the
    data's (:attr:`FitTrial.toppled`), not the rollout's. The price: a kind with few trials weighs as much as
    the other, so a single toppled push among many pulls the fit as hard as all the rest (``pushtrack fit``
    says when the kinds are mixed).
    """
    e = np.asarray(errors, dtype=float)
    kinds = np.asarray(toppled, dtype=bool)
    return float(np.mean([e[kinds == k].mean() for k in (False, True) if (kinds == k).any()]))


def validation_split(toppled: Sequence[bool], fraction: float) -> np.ndarray:
    """Which moved trials the first stage holds out to choose its constants by (``fit``'s ``validation``).

    Within each outcome (toppled or not, as :func:`balanced_mean` groups them), every k-th trial in the given
    order, k = round(1 / ``fraction``), starting at the (k // 2)-th, so that both kinds are held out in
    proportion; a kind with fewer than k trials is kept whole for training. Nothing is drawn.

    Args:
        toppled: array, shape (M,), whether each moved trial toppled.
        fraction: the share held out, in (0, 0.5]; 0 holds out none.

    Returns:
        array, shape (M,), bool: held out.
    """
    kinds = np.asarray(toppled, dtype=bool)
    held = np.zeros(len(kinds), dtype=bool)
    if fraction <= 0:
        return held
    k = max(2, int(round(1.0 / fraction)))
    for kind in (False, True):
        idx = np.flatnonzero(kinds == kind)
        if len(idx) >= k:
            held[idx[k // 2::k]] = True
    return held


def trial_error(config: PhysicsConfig, ft: FitTrial, p_object_particles: np.ndarray) -> tuple[float, np.ndarray]:
    """The open-loop error of one trial's most likely rollout: E_av (eq. 23) if every step is known, else E_f
    (eq. 24) from the endpoints; and the predicted final pose, array, shape (4, 4)."""
    trial = ft.trial
    expert = PhysicsExpert(trial.mesh, trial.finger, config=config, p_object_particles=p_object_particles)
    T, _ = rollout_most_likely(expert, trial.T_world_object_initial, trial.T_world_finger, rng=None)
    if ft.complete:
        score = score_trial(T, ft.T_world_object_known, ft.p_object_metric)
        return float(score.E_av), T[-1]
    E, R = errors_and_ranges(np.stack([ft.T_world_object_known[0], T[-1]]), ft.T_world_object_known[[0, -1]],
                             ft.p_object_metric)
    return float(E[-1] / max(R[-1], MIN_RANGE)), T[-1]


def trial_samples(config: PhysicsConfig, ft: FitTrial, p_object_particles: np.ndarray, samples: int,
                  seed: Sequence[int]) -> np.ndarray:
    """K trajectories' final horizontal positions (the object frame's origin), array, shape (K, 2)."""
    trial = ft.trial
    expert = PhysicsExpert(trial.mesh, trial.finger, config=config, p_object_particles=p_object_particles)
    T, qs = rollout_most_likely(expert, trial.T_world_object_initial, trial.T_world_finger, rng=None)
    drawn = rollout_samples(expert, trial.T_world_object_initial, trial.T_world_finger, qs, samples=samples,
                            rng=np.random.default_rng(list(seed)), compiled=True)
    return drawn[:, -1, :2, 3]


def central_region(p_samples: np.ndarray, *, coverage: float = COVERAGE) -> tuple[np.ndarray, float]:
    """The samples' central region: the disc about their coordinate-wise median whose radius is the
    ``ceil(coverage · K)``-th smallest distance of a sample from it (it holds that many of the K samples).

    Args:
        p_samples: array, shape (K, 2).

    Returns:
        centre: array, shape (2,). radius: metres.
    """
    centre = np.median(p_samples, axis=0)
    d = np.sort(np.linalg.norm(p_samples - centre, axis=1))
    return centre, float(d[min(len(d), math.ceil(coverage * len(d))) - 1])


def next_log_kT(tried: Sequence[tuple[float, float]]) -> float:
    """The kT stage's next log kT from the passes so far, (log kT, log q) each, q the 90th percentile of
    distance / radius, which falls as kT grows.

    Before passes on both sides of q = 1 are known, a secant step through the last two passes (a slope of
    −1/2 from one, a Gaussian's spread), by at most a factor 4; then the middle (in log) of the nearest two
    that bracket it. Bisection rather than false position because q can be flat over a range of kT and drop
    like a cliff at its end, where the samples' spread collapses onto the most likely motion (the Zhou
    pushes), and false position then crawls along the flat side.
    """
    above = [x for x, y in tried if y > 0]  # too narrow: kT must grow beyond these
    below = [x for x, y in tried if y <= 0]
    if above and below:
        return 0.5 * (max(above) + min(below))
    x1, y1 = tried[-1]
    slope = -0.5
    if len(tried) > 1:
        x0, y0 = tried[-2]
        if x1 != x0 and y1 != y0:
            slope = (y1 - y0) / (x1 - x0)
    slope = min(slope, -0.1)  # a flat or rising pair (sampling noise) takes the bounded step
    return x1 + float(np.clip(-y1 / slope, -math.log(4.0), math.log(4.0)))


def _fit_kT(config: PhysicsConfig, chosen: list[int], truth: np.ndarray, *, samples: int, passes: int,
            entropy: tuple[int, ...], pool: "Rollouts",
            say: Callable[[str], None]) -> tuple[float, float, list[tuple[float, float]]]:
    """The second stage: the kT at which the 90th percentile q of z (the true final position's distance from
    the samples' median over the central region's radius) is 1, so that the region holds the truth in 90 % of
    the training trials.

    q falls as kT grows, but not as a power law (flat, then a cliff: :func:`next_log_kT`, which takes each
    step). Each pass's samples use the same draws (common random numbers), so q changes with kT only. The
    pass kept is :func:`chosen_pass`'s.

    Args:
        config: the first stage's configuration, with the starting kT.
        chosen: indices of the training trials used.
        truth: array, shape (len(chosen), 2), their true final horizontal positions.
        samples, passes: K trajectories per trial; passes.
        entropy: the seed's words (trial i's draws: ``default_rng([*entropy, i])``).
        pool: the rollouts' workers.
        say: progress.

    Returns:
        The chosen kT, its training coverage, and (kT, training coverage) of every pass.
    """
    kT = config.kT
    tried: list[tuple[float, float, float]] = []  # (log kT, log q, coverage)
    history: list[tuple[float, float]] = []  # (kT, coverage), as tried
    for k in range(passes):
        finals = pool.map(_samples_task, [(i, config.replace(kT=kT), samples, (*entropy, i)) for i in chosen])
        regions = [central_region(f) for f in finals]
        r = np.array([max(radius, 1e-9) for _, radius in regions])
        z = np.array([np.linalg.norm(t - c) for t, (c, _) in zip(truth, regions)]) / r
        coverage = float(np.mean(z <= 1.0))
        q = max(float(np.quantile(z, COVERAGE)), 1e-6)
        tried.append((math.log(kT), math.log(q), coverage))
        history.append((kT, coverage))
        say(f"fit: kT pass {k + 1}/{passes}: kT {kT:.4g}, training coverage {coverage:.2f} of {len(chosen)}"
            f" trials, 90th percentile of distance / radius {q:.3f}, median region radius"
            f" {np.median(r) * 1000:.1f} mm")
        if k + 1 == passes or abs(math.log(q)) < 1e-3:
            break
        x = next_log_kT([(x, y) for x, y, _ in tried])
        kT = math.exp(x)
    x, _, coverage = tried[chosen_pass(tried)]
    return math.exp(x), coverage, history


def chosen_pass(tried: Sequence[tuple[float, float, float]]) -> int:
    """The kT pass to keep, from (log kT, log q, training coverage) each: the training coverage nearest 90 %,
    then q nearest 1. The coverage decides because near the cliff (:func:`next_log_kT`) the ratios split into
    trials well inside and trials far outside, and q crosses 1 in a jump: a pass with q = 1.3 can cover 75 %."""
    return min(range(len(tried)), key=lambda k: (round(abs(tried[k][2] - COVERAGE), 9), abs(tried[k][1])))


# -- the worker processes -----------------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _particles(ft: FitTrial, config: PhysicsConfig) -> np.ndarray:
    key = (object_name(ft.trial), config.n_particles, config.surface_fraction)
    cache = _WORKER.setdefault("particles", {})
    if key not in cache:
        cache[key] = object_particles(ft.trial.mesh, config.n_particles, surface_fraction=config.surface_fraction,
                                      placement="even", rng=None)
    return cache[key]


def _init_worker(paths: list[str]) -> None:
    _WORKER["trials"] = load_fit_trials([Path(p) for p in paths])


def _error_task(args: tuple[int, PhysicsConfig], trials: list[FitTrial] | None = None) -> tuple[float, np.ndarray]:
    i, config = args
    ft = (trials if trials is not None else _WORKER["trials"])[i]
    return trial_error(config, ft, _particles(ft, config))


def _samples_task(args: tuple[int, PhysicsConfig, int, tuple[int, ...]],
                  trials: list[FitTrial] | None = None) -> np.ndarray:
    i, config, samples, seed = args
    ft = (trials if trials is not None else _WORKER["trials"])[i]
    return trial_samples(config, ft, _particles(ft, config), samples, seed)


class Rollouts:
    """Runs the training trials' rollouts, here (``jobs`` = 1) or in ``jobs`` worker processes."""

    def __init__(self, trials: list[FitTrial], *, jobs: int) -> None:
        self.trials = trials
        self.jobs = max(1, int(jobs))
        self._pool = None
        if self.jobs > 1:
            self._pool = ProcessPoolExecutor(self.jobs, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_init_worker,
                                             initargs=([str(t.path) for t in trials],))

    def map(self, fn: Callable, tasks: list) -> list:
        if self._pool is None:  # the trials passed, not a module global: two fits may share a process (Dask)
            return [fn(t, self.trials) for t in tasks]
        return list(self._pool.map(fn, tasks))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> "Rollouts":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- the fit ----------------------------------------------------------------------------------------------------


@dataclass
class FitResult:
    """What :func:`fit` found.

    Attributes:
        config: the fitted configuration.
        values: the first stage's constants.
        start_value, value: the objective at the start and at the end.
        evaluations: how many times the objective was evaluated.
        kT_passes: (kT, training coverage) of each pass of the second stage.
        coverage: the training coverage at the chosen kT.
        per_trial: each moved trial's error at the end (its path, the error).
        kT_trials: how many moved trials the second stage used (0: kT was not fitted).
        method: the first stage's search.
        constants: the first stage's constants, by name (``com_x``, ``com_y``, ``com_z`` for the centre of mass).
        held_out: each held-out trial's error at the end (its path, the error); empty without ``validation``.
        held_out_start, held_out_value: the held-out trials' objective at the start and at the end (None
            without ``validation``).
        chosen_evaluation: the evaluation whose constants were kept (1: the start).
        validation: the share held out (``fit``'s ``validation``).
    """

    config: PhysicsConfig
    values: dict[str, float]
    start_value: float
    value: float
    evaluations: int
    kT_passes: list[tuple[float, float]]
    coverage: float | None
    per_trial: list[tuple[str, float]]
    kT_trials: int = 0
    method: str = "nelder-mead"
    constants: tuple[str, ...] = ()
    held_out: list[tuple[str, float]] = field(default_factory=list)
    held_out_start: float | None = None
    held_out_value: float | None = None
    chosen_evaluation: int = 1
    validation: float = 0.0


def fit(trials: list[FitTrial], base: PhysicsConfig, *, evaluations: int = 50, samples: int = 16,
        kT_trials: int = 20, kT_passes: int = 8, seed: int | Sequence[int] = 0, jobs: int = 1,
        method: str = "nelder-mead", friction_norm: bool = False, validation: float = 0.0,
        log: Callable[[str], None] | None = None) -> FitResult:
    """Fit the constants (both stages, see the module's docstring).

    Args:
        trials: the training trials (:func:`load_fit_trials`), of one object.
        base: the starting configuration; every constant not fitted keeps its value.
        evaluations: the first stage's budget of objective evaluations.
        samples: K, trajectories per trial in the second stage (0: kT is not fitted).
        kT_trials: the second stage uses at most this many moved trials (evenly spaced in the given order).
        kT_passes: passes of the second stage.
        seed: the second stage's draws: trial i's samples draw from ``default_rng([seed, i])``, or
            ``default_rng([*seed, i])`` for a sequence (a sweep's piece: ``experiment fig9``'s fits).
        jobs: worker processes.
        method: the first stage's search, one of :data:`METHODS`: ``"nelder-mead"`` (scipy) or ``"compass"``
            (:func:`compass_search`).
        friction_norm: fit the friction's power mean too, in :data:`FRICTION_NORM_FIT_RANGE` (else the base's
            is kept); it needs ``friction_tangential``.
        validation: the share of the moved trials held out of the first stage's objective
            (:func:`validation_split`); the search's successive bests, the start among them, are scored on them
            too, and the constants of the one they score best are kept (early stopping). 0: none held out, the
            search's best is kept.
        log: receives a line of progress now and then (stderr by default).

    Returns:
        The result.
    """
    say = log or (lambda line: print(line, file=sys.stderr, flush=True))
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if not 0.0 <= validation <= 0.5:
        raise BadInput("--validation", f"must lie in [0, 0.5], got {validation:g}")
    moved_all = [i for i, t in enumerate(trials) if t.moved]
    held = validation_split([trials[i].toppled for i in moved_all], validation)
    if validation > 0 and not held.any():
        raise BadInput("--validation", f"{len(moved_all)} moved trials are too few to hold out {validation:g} of them")
    moved = [i for i, h in zip(moved_all, held) if not h]  # the first stage's objective
    check = [i for i, h in zip(moved_all, held) if h]  # held out: chooses among its successive bests
    toppled = [trials[i].toppled for i in moved]
    if 0 < sum(toppled) < len(moved):
        say(f"fit: {sum(toppled)} of the {len(moved)} moved trials toppled; the two kinds weigh alike in the"
            " objective")
    if check:
        say(f"fit: {len(check)} of the {len(moved_all)} moved trials held out to choose the constants by")
    if friction_norm and not base.friction_tangential:
        raise BadInput("--physics-config", "fitting friction_norm needs friction_tangential: true")
    mesh = trials[0].trial.mesh
    params = parameters(mesh.bounding_box.extents, friction_norm=friction_norm)
    start = start_values(base)
    for p in params:  # a start outside a range widens it (a base configuration of one's own)
        if not p.lo <= start[p.name] <= p.hi:
            raise BadInput("--physics-config", f"{p.name} = {start[p.name]} lies outside the fit's range"
                                               f" [{p.lo:g}, {p.hi:g}]")
    history: list[float] = []
    best: dict[str, Any] = {"value": math.inf}
    bests: list[dict[str, Any]] = []  # each new best, scored on the held-out trials too
    entropy = (int(seed),) if isinstance(seed, (int, np.integer)) else tuple(int(s) for s in seed)

    with Rollouts(trials, jobs=jobs) as pool:
        def objective(u: np.ndarray) -> float:
            values = {p.name: p.from_unit(x) for p, x in zip(params, u)}
            config = config_with(base, values)
            errors = [e for e, _ in pool.map(_error_task, [(i, config) for i in moved])]
            value = balanced_mean(errors, toppled)
            history.append(value)
            if value < best["value"]:
                best.update(value=value, values=values, errors=errors)
                entry = dict(best, evaluation=len(history), check_errors=[], check_value=None)
                if check:
                    entry["check_errors"] = [e for e, _ in pool.map(_error_task, [(i, config) for i in check])]
                    entry["check_value"] = balanced_mean(entry["check_errors"], [trials[i].toppled for i in check])
                    say(f"fit: evaluation {len(history)}: training {value:.4f}, held out {entry['check_value']:.4f}"
                        f" (start {bests[0]['check_value'] if bests else entry['check_value']:.4f})")
                bests.append(entry)
            if len(history) == 1 or len(history) % 10 == 0 or len(history) == evaluations:
                say(f"fit: evaluation {len(history)}/{evaluations}: {value:.4f} (best {best['value']:.4f}, start"
                    f" {history[0]:.4f})")
            return value

        u0 = np.array([p.to_unit(start[p.name]) for p in params])
        if evaluations > 1 and method == "compass":
            compass_search(objective, u0, max_evaluations=evaluations)
        elif evaluations > 1:
            # the first simplex: a step of 0.1 along each coordinate, into the range
            simplex = [u0] + [u0 + np.where(np.arange(len(u0)) == j, 0.1 if u0[j] <= 0.9 else -0.1, 0.0)
                              for j in range(len(u0))]
            scipy.optimize.minimize(objective, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * len(u0),
                                    options={"maxfev": evaluations, "initial_simplex": np.array(simplex),
                                             "xatol": 1e-3, "fatol": 1e-4})
        else:
            objective(u0)
        # early stopping: of the successive bests, the one the held-out trials score best (the first of ties)
        kept = min(bests, key=lambda b: b["check_value"]) if check else bests[-1]
        if check:
            say(f"fit: kept evaluation {kept['evaluation']}'s constants: training {kept['value']:.4f}, held out"
                f" {kept['check_value']:.4f} (start {bests[0]['value']:.4f}, {bests[0]['check_value']:.4f}; the"
                f" search's best {bests[-1]['value']:.4f}, {bests[-1]['check_value']:.4f})")
        config = config_with(base, kept["values"])
        passes: list[tuple[float, float]] = []
        coverage = None
        # kT does not move the most likely rollout: it is fitted on every moved trial, held out or not
        chosen = [moved_all[int(j)] for j in np.unique(np.linspace(0, len(moved_all) - 1,
                                                                   min(kT_trials, len(moved_all))).round().astype(int))]
        if samples > 0 and kT_passes > 0:
            truth = np.array([trials[i].T_world_object_known[-1, :2, 3] for i in chosen])
            kT, coverage, passes = _fit_kT(config, chosen, truth, samples=samples, passes=kT_passes,
                                           entropy=entropy, pool=pool, say=say)
            config = config.replace(kT=kT)
    per_trial = [(str(trials[i].path), float(e)) for i, e in zip(moved, kept["errors"])]
    held_out = [(str(trials[i].path), float(e)) for i, e in zip(check, kept["check_errors"])]
    return FitResult(config=config, values=kept["values"], start_value=history[0], value=kept["value"],
                     evaluations=len(history), kT_passes=passes, coverage=coverage, per_trial=per_trial,
                     kT_trials=len(chosen) if samples > 0 else 0, method=method,
                     constants=tuple(p.name for p in params), held_out=held_out,
                     held_out_start=bests[0]["check_value"], held_out_value=kept["check_value"],
                     chosen_evaluation=kept["evaluation"], validation=float(validation))


def fitted_yaml(base_raw: dict[str, Any], result: FitResult, *, object_name: str, sets: Sequence[str],
                trials: list[FitTrial], seed: int, samples: int, base_source: str) -> str:
    """The fitted physics configuration as YAML: the base file's keys with the fitted values, and a
    ``fitted:`` section saying what it was fitted on (read back by ``load_physics_config``).

    Args:
        base_raw: the base configuration file's mapping.
        result: :func:`fit`'s result.
        object_name: the object of the training trials.
        sets: the sets (or trials) as given.
        trials: the training trials.
        seed, samples: the second stage's.
        base_source: the base configuration's file.
    """
    import yaml

    cfg = result.config
    out = dict(base_raw)
    out.update(C_f=cfg.C_f, C_ff=cfg.C_ff, C_a=cfg.C_a, kT=cfg.kT, com_offset=[float(v) for v in cfg.com_offset],
               support_rim=cfg.support_rim, friction_norm=cfg.friction_norm)
    n_complete = sum(t.complete for t in trials)
    objective = ("mean over the moved trials of the most likely open-loop rollout's E_av (eq. 23) where every"
                 " pose is known, E_f (eq. 24) where only the first and last are; the trials that toppled"
                 " (tilted 45 deg from the start) and those that did not weighed alike, each kind's mean averaged")
    out["fitted"] = {
        "format": FORMAT,
        "object": object_name,
        "sets": [str(s) for s in sets],
        "trials": len(trials),
        "trials_moved": sum(t.moved for t in trials),
        "trials_every_pose": n_complete,
        "trials_toppled": sum(t.toppled for t in trials if t.moved),
        "base": base_source,
        "objective": objective,
        "start_value": result.start_value,
        "value": result.value,
        "evaluations": result.evaluations,
        "constants": list(result.constants),
        "method": (("Nelder-Mead (scipy)" if result.method == "nelder-mead" else
                    f"compass search (first step {COMPASS_STEP:g}, halved to {COMPASS_MIN_STEP:g})")
                   + " on [0, 1]-scaled constants (log for C_f, C_ff, C_a), from the base"),
        "kT": {
            "method": ("secant steps, then bisection, in log kT to where the samples' central 90 % disc (about"
                       " their median, radius the ceil(0.9 K)-th distance) holds the true final position in 90 % of"
                       " the training trials (the 90th percentile of distance / radius is 1); the pass whose"
                       " training coverage is nearest 90 % kept"),
            "samples": samples,
            "trials": result.kT_trials,
            "seed": seed,
            "passes": [{"kT": kT, "coverage": c} for kT, c in result.kT_passes],
            "training_coverage": result.coverage,
        } if result.kT_passes else "not fitted (the base's)",
        "per_trial": [{"trial": p, "error": e} for p, e in result.per_trial],
    }
    if result.held_out:
        out["fitted"]["validation"] = {
            "method": ("early stopping: the search's successive bests, the start among them, scored on trials held"
                       " out of its objective (within each outcome every k-th, k = round(1 / fraction)); the"
                       " constants of the one they score best kept"),
            "fraction": result.validation,
            "trials": len(result.held_out),
            "start_value": result.held_out_start,
            "value": result.held_out_value,
            "kept_evaluation": result.chosen_evaluation,
            "per_trial": [{"trial": p, "error": e} for p, e in result.held_out],
        }
    header = ("# Fitted by pushtrack fit (predictors/physics/fit.py, docs/physics.md \"Fitting the constants\").\n"
              f"# Applies to {object_name}: its centre of mass and support pressure are that object's.\n")
    return header + yaml.safe_dump(out, sort_keys=False, default_flow_style=None, width=110)
