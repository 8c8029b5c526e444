"""The paper's Fig. 9 on our two worlds.

Fig. 9: for each object, N real-world trials are split into K folds (section IV-B). Each fold trains the
learned experts on the other folds' real trials, or on the virtual-world trials of the same push plans
(as many as that), and every configuration predicts the held-out real fold open loop:

    real+multi       learned experts trained on real trials
    real+physics     the same, with the Boltzmann expert as the global expert (eq. 20)
    virtual+physics  learned experts trained on virtual trials, with the Boltzmann expert as global expert
    virtual+multi    learned experts trained on virtual trials
    physics          the Boltzmann expert alone
    real+fitted      the Boltzmann expert alone, its constants fitted (predictors.physics.fit) on real trials
    virtual+fitted   the same, fitted on virtual trials
    engine           the virtual pybullet world replaying the finger
    static           the object never moves

The fitted configurations fit the expert once per fold and world, on at most ``fit.trials`` of the fold's
training trials within a small budget (configs/fig9.yaml ``fit:``, docs/poe.md); ``fit: null`` leaves them out.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from predictors.errors import BadInput
from predictors.io import config_path, read_yaml_mapping
from predictors.sweep import DirectoryData, Piece, Shared, Sweep, pack_directory, unpacked

if TYPE_CHECKING:
    from predictors.physics import PhysicsConfig

CONFIGS = ("real+multi", "real+physics", "virtual+physics", "virtual+multi", "physics", "real+fitted",
           "virtual+fitted", "engine", "static")
LEARNED = ("real+multi", "real+physics", "virtual+physics", "virtual+multi")
FITTED = {"real+fitted": "real", "virtual+fitted": "virtual"}  # configuration → the world it is fitted on
LABELS = {"real+multi": "real data + multi expert", "real+physics": "real data + sim physics",
          "virtual+physics": "virtual data + sim physics", "virtual+multi": "virtual data + multi expert",
          "physics": "sim physics alone", "real+fitted": "sim physics fitted on real data",
          "virtual+fitted": "sim physics fitted on virtual data", "engine": "engine (virtual pybullet)",
          "static": "static"}
_FIT = 1000  # a fit's entropy is (seed, object, fold, _FIT, world): never a training's or a prediction's


@dataclass(frozen=True)
class FitBudget:
    """configs/fig9.yaml's ``fit:``: what one fit of real+fitted or virtual+fitted may spend (one per fold and
    world; predictors.physics.fit.fit's two stages; docs/poe.md says how it was chosen).

    Attributes:
        trials: at most this many of the fold's training trials that moved the object, evenly spaced.
        evaluations: Nelder-Mead evaluations of the first stage (C_f, C_ff, C_a, centre of mass, support).
        samples: K, trajectories per trial for kT (0: kT is the base's; no fig9 score depends on kT).
        kt_trials: kT on at most this many of those trials.
        kt_passes: passes of the kT stage.
    """

    trials: int = 6
    evaluations: int = 16
    samples: int = 8
    kt_trials: int = 3
    kt_passes: int = 2


def load_fit_budget(raw: Any, where: str | os.PathLike) -> FitBudget | None:
    """``fit:`` of an experiment configuration: a :class:`FitBudget`, or None (``fit: null``: no fitted
    configurations).

    Raises:
        BadInput: not a mapping, an unknown key, or a value that is not an integer within its range.
    """
    if raw is None:
        return None
    if isinstance(raw, FitBudget):
        return raw
    if not isinstance(raw, dict):
        raise BadInput(where, f"fit must be a mapping of {', '.join(FitBudget.__dataclass_fields__)}, or null")
    values = {}
    for key, value in raw.items():
        if key not in FitBudget.__dataclass_fields__:
            raise BadInput(where, f"unknown key fit.{key}")
        least = 0 if key == "samples" else 1
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise BadInput(where, f"fit.{key} must be an integer of at least {least}, got {value!r}")
        values[key] = value
    return FitBudget(**values)


@dataclass
class Fig9Config:
    """configs/fig9.yaml."""

    objects: list[str] = field(default_factory=lambda: ["box"])
    trials: int = 40
    folds: int = 10
    seed: int = 0
    record_seed: int = 9000
    physics_particles: int = 128
    poe: dict[str, Any] = field(default_factory=dict)
    transfer_train: list[str] = field(default_factory=lambda: ["box", "cylinder"])
    transfer_test: list[str] = field(default_factory=lambda: ["polyflap", "tallbox"])
    transfer_train_trials: int = 30
    transfer_test_trials: int = 15
    scene: str | None = None  # a scene YAML (relative to the working directory); None: configs/scene.yaml
    # the physics and +physics configurations' constants, and the fits' start (relative to the working
    # directory; ``--physics-config``); None: configs/predictors/physics.yaml
    physics_config: str | None = None
    fit: FitBudget | None = field(default_factory=FitBudget)  # None: no real+fitted, virtual+fitted

    def echo(self) -> dict[str, Any]:
        """The configuration as the report repeats it (without ``scene`` and ``physics_config`` when they are
        the shipped ones, and without ``fit`` at ``fit: null``, as the reports written before the keys existed:
        a run without fits writes what the code before them wrote)."""
        out = {k: v for k, v in self.__dict__.items() if not (k in ("scene", "physics_config", "fit") and v is None)}
        if self.fit is not None:
            out["fit"] = dataclasses.asdict(self.fit)
        return out

    def configs(self) -> tuple[str, ...]:
        """The configurations this run predicts with: :data:`CONFIGS`, without the fitted ones at ``fit: null``."""
        return tuple(k for k in CONFIGS if self.fit is not None or k not in FITTED)


def load_fig9_config(path: str | os.PathLike | None = None, **overrides: Any) -> Fig9Config:
    """Read configs/fig9.yaml (or ``path``) and apply command-line overrides.

    Raises:
        BadInput: missing or malformed file, unknown keys, bad values, or folds > trials.
    """
    where = Path(path) if path is not None else config_path("fig9.yaml")
    raw = read_yaml_mapping(where, what="experiment configuration", empty_ok=True)
    known = set(Fig9Config.__dataclass_fields__)
    unknown = set(raw) - known
    if unknown:
        raise BadInput(where, f"unknown key {sorted(unknown)[0]}")
    cfg = Fig9Config(**{k: v for k, v in raw.items() if k != "fit"})
    cfg.fit = load_fit_budget(raw["fit"], where) if "fit" in raw else FitBudget()
    for key, value in overrides.items():
        if value is not None:
            setattr(cfg, key, value)
    for key in ("trials", "folds", "physics_particles", "transfer_train_trials", "transfer_test_trials"):
        value = getattr(cfg, key)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise BadInput(f"--{key}" if key in overrides and overrides[key] is not None else where,
                           f"{key} must be a positive integer, got {value!r}")
    for key in ("objects", "transfer_train", "transfer_test"):
        value = getattr(cfg, key)
        if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
            raise BadInput(where, f"{key} must be a non-empty list of object names")
    if cfg.folds < 2:
        raise BadInput("--folds", f"must be at least 2, got {cfg.folds}")
    if cfg.folds > cfg.trials:
        raise BadInput("--folds", f"{cfg.folds} folds need at least {cfg.folds} trials, but --trials is {cfg.trials}")
    if cfg.scene is not None and not (isinstance(cfg.scene, str) and cfg.scene):
        raise BadInput(where, f"scene must be the path of a scene YAML, got {cfg.scene!r}")
    if cfg.physics_config is not None and not (isinstance(cfg.physics_config, str) and cfg.physics_config):
        raise BadInput(where, f"physics_config must be the path of a physics YAML, got {cfg.physics_config!r}")
    if not isinstance(cfg.poe, dict):
        raise BadInput(where, "poe must be a mapping of configs/predictors/poe.yaml keys")
    return cfg


def record_trials(out: Path, object_name: str, world: str, *, trials: int, seed: int, sweep: Sweep,
                  scene: str | None = None, progress: Any = None) -> list[Path]:
    """Record ``trials`` trials without video (sim.record.record_set), as pieces of ``sweep``, in ``scene``
    (a scene YAML; None: the shipped one)."""
    from sim.objects import load_object
    from sim.record import record_set
    from sim.scene import load_scene_config
    from sim.worlds import load_world

    def done(index: int, path: Path) -> None:
        if progress is not None:
            progress.advance(note=f"recorded {object_name} ({world}) {path.name}")

    return record_set(out, load_object(object_name), load_world(world), load_scene_config(scene), trials=trials,
                      seed=seed, video=False, sweep=sweep, on_trial=done)


def share_trials(sweep: Sweep, paths: list[Path]) -> list[Shared]:
    """Each trial's files (recorded without video), sent to the cluster once."""
    return sweep.share_each([pack_directory(p) for p in paths])


def predict_and_score(predictor: Any, trial: DirectoryData, entropy: tuple[int, ...]) -> tuple[dict, float]:
    """A piece: predict a trial open loop and score it (eq. 23, 24); the predictor's wall time.

    Args:
        predictor: the predictor (data: its configuration and model).
        trial: the trial's files.
        entropy: the piece's seed, ``default_rng(list(entropy))``.
    """
    from predictors.formats.trial import load_trial
    from predictors.metrics import metric_points, score_trial

    with unpacked(trial) as path:
        loaded = load_trial(path)
        truth = loaded.ground_truth()
    start = time.perf_counter()
    prediction = predictor.predict(loaded, rng=np.random.default_rng(list(entropy)))
    seconds = time.perf_counter() - start
    s = score_trial(prediction.T_world_object, truth, metric_points(loaded.mesh))
    return {"trial": loaded.name, "E_av": s.E_av, "E_f": s.E_f, "moved": s.moved}, seconds


def training_samples(trial: DirectoryData, settings: Any) -> Any:
    """A piece: the experts' training samples of one trial (predictors.poe.trial_training_data)."""
    from predictors.formats.trial import load_trial
    from predictors.poe import trial_training_data

    with unpacked(trial) as path:
        loaded = load_trial(path)
        loaded.ground_truth()  # read now: the directory goes at the end of the block
    return trial_training_data(loaded, settings)


def train_experts(trials: list[DirectoryData], data: list[Any], settings: Any,
                  entropy: tuple[int, ...]) -> tuple[Any, float]:
    """A piece: the learned experts of one fold, and the training's wall time."""
    from predictors.formats.trial import load_trial
    from predictors.poe import train

    loaded = []
    for trial in trials:  # train reads only their meta.json: the samples come as data
        with unpacked(trial) as path:
            loaded.append(load_trial(path))
    start = time.perf_counter()
    model = train(loaded, rng=np.random.default_rng(list(entropy)), settings=settings, data=data)
    return model, time.perf_counter() - start


def fit_physics(trials: list[DirectoryData], base: PhysicsConfig, budget: FitBudget,
                entropy: tuple[int, ...]) -> tuple[PhysicsConfig, dict, float]:
    """A piece: the expert's constants fitted (predictors.physics.fit.fit, both stages: the most likely
    rollout's open-loop error, eq. 23 / 24, then kT of eq. 18) on a fold's training trials of one world,
    within ``budget``; the fit's wall time.

    Args:
        trials: the fold's training trials' files.
        base: the start and the constants not fitted (``PhysicsConfig``, with fig9's particle count).
        budget: what the fit may spend: at most ``budget.trials`` of the trials that moved, evenly spaced.
        entropy: the kT stage's draws: trial i's from ``default_rng([*entropy, i])``.

    Returns:
        The fitted configuration (``fitted_object``: the trials' object), what was fitted (JSON data, no
        file paths: a worker's are its own), and seconds.
    """
    from predictors.physics.fit import fit, load_fit_trials, object_name

    start = time.perf_counter()
    with ExitStack() as stack:
        loaded = load_fit_trials([stack.enter_context(unpacked(t)) for t in trials], require_motion=False)
        name = object_name(loaded[0].trial)
        moved = [t for t in loaded if t.moved]
        if not moved:  # nothing to fit: the base's constants, and the report says so
            return (base.replace(fitted_object=name), {"trials": [], "note": "no training trial moved the object"
                                                       " 1 mm: the base's constants"}, time.perf_counter() - start)
        pick = np.unique(np.linspace(0, len(moved) - 1, min(budget.trials, len(moved))).round().astype(int))
        chosen = [moved[int(j)] for j in pick]
        result = fit(chosen, base, evaluations=budget.evaluations, samples=budget.samples,
                     kT_trials=budget.kt_trials, kT_passes=budget.kt_passes, seed=entropy, jobs=1,
                     log=lambda line: None)
    config = result.config.replace(fitted_object=name)
    summary = {"trials": [t.path.name for t in chosen], "C_f": config.C_f, "C_ff": config.C_ff, "C_a": config.C_a,
               "com_offset": list(config.com_offset), "support_rim": config.support_rim, "kT": config.kT,
               "start_value": result.start_value, "value": result.value, "evaluations": result.evaluations,
               "kT_training_coverage": result.coverage}
    return config, summary, time.perf_counter() - start


def summarise(rows: list[dict], seconds: float) -> dict:
    av = [r["E_av"] for r in rows if r["E_av"] is not None]
    f = [r["E_f"] for r in rows if r["E_f"] is not None]

    def sem(x: list[float]) -> float | None:
        return float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else None

    return {"E_av": float(np.mean(av)) if av else None, "E_f": float(np.mean(f)) if f else None,
            "E_av_sem": sem(av), "E_f_sem": sem(f), "n_trials": len(rows), "n_scored": len(av),
            "n_unmoved": sum(not r["moved"] for r in rows), "seconds_per_trial": seconds / max(len(rows), 1),
            "per_trial": rows}


def _predictors(cfg: Fig9Config, model_real: Any, model_virtual: Any, physics: PhysicsConfig | None = None,
                fitted: dict[str, PhysicsConfig] | None = None) -> dict[str, Any]:
    """Every configuration's predictor of one fold: ``physics`` (a ``PhysicsConfig`` or None, the shipped one)
    for physics and +physics, ``fitted`` the fold's fitted configurations by world."""
    from predictors.poe import PoEPredictor
    from predictors.rollout import PhysicsPredictor
    from pushtrack.registry import make_predictor

    out = {"real+multi": PoEPredictor(model_real),
           "real+physics": PoEPredictor(model_real, with_physics=True, physics_config=physics),
           "virtual+physics": PoEPredictor(model_virtual, with_physics=True, physics_config=physics),
           "virtual+multi": PoEPredictor(model_virtual),
           "physics": (make_predictor("physics", n_particles=cfg.physics_particles) if physics is None
                       else PhysicsPredictor(config=physics, n_particles=cfg.physics_particles))}
    for key, world in FITTED.items():
        if fitted is not None:
            out[key] = PhysicsPredictor(config=fitted[world], n_particles=cfg.physics_particles)
    out.update(engine=make_predictor("engine"), static=make_predictor("static"))
    return out


def count_pieces(cfg: Fig9Config) -> int:
    """How many pieces of work :func:`run_fig9` does: per object, 2 N recordings, 2 N feature extractions,
    2 K trainings, 2 K fits (none at ``fit: null``) and a prediction per configuration and trial."""
    fits = 0 if cfg.fit is None else 2 * cfg.folds
    return len(cfg.objects) * (4 * cfg.trials + 2 * cfg.folds + fits + len(cfg.configs()) * cfg.trials)


def load_experiment_physics(cfg: Fig9Config, objects: list[str]) -> PhysicsConfig | None:
    """The physics configuration of ``cfg.physics_config`` (None when it is not given), checked against the
    objects it will predict: a file fitted on another object is refused before any work.

    Raises:
        BadInput: naming the file: unreadable or invalid, or fitted on another object than one of ``objects``.
    """
    if cfg.physics_config is None:
        return None
    from predictors.physics import load_physics_config

    physics = load_physics_config(cfg.physics_config)
    for name in objects:
        if physics.fitted_object is not None and physics.fitted_object != name:
            raise BadInput(cfg.physics_config, f"was fitted on {physics.fitted_object!r} (its centre of mass and"
                                               f" support pressure are that object's), but the experiment predicts"
                                               f" {name!r}")
    return physics


def run_fig9(cfg: Fig9Config, out: Path, *, sweep: Sweep | None = None, progress: Any = None) -> dict:
    """Run Fig. 9 for every object of ``cfg`` and return the report (``fig9.json``'s content).

    Trials are recorded into ``out/sets/<object>/{real,virtual}``: trial i of both worlds has the same
    push plan; the virtual fold trains on the same indices as the real one. Every recording, feature
    extraction, training and prediction is a piece of ``sweep`` (default: in this process); the trainings
    draw from ``default_rng([seed, object, fold])``, the fits' kT stage from ``default_rng([seed, object,
    fold, 1000, world, j])`` (world 0 real, 1 virtual; j the trial) and the predictions of trial i from
    ``default_rng([seed, object, i])``, whichever worker runs them. The fits are pieces of the trainings'
    sweep, so they run beside them.

    Args:
        cfg: the experiment.
        out: where the trials go.
        sweep: where the pieces run.
        progress: its ``advance(note=...)`` is called as each piece finishes (:func:`count_pieces` of them).
    """
    from predictors.metrics import kfold_indices
    from predictors.poe import load_poe_settings

    sweep = sweep if sweep is not None else Sweep(jobs=1)

    def advance(i: int, piece: Piece, result: Any) -> None:
        if progress is not None:
            progress.advance(note=piece.name)

    settings = load_poe_settings(**cfg.poe)
    physics = load_experiment_physics(cfg, cfg.objects)
    configs = cfg.configs()
    base = None
    if cfg.fit is not None:
        from predictors.physics import load_physics_config

        # the fits start from the given constants (or the shipped ones), with the physics configuration's particles
        base = (physics if physics is not None else load_physics_config()).replace(n_particles=cfg.physics_particles)
        if base.solver != "local":
            raise BadInput(cfg.physics_config, "the fitted configurations need solver: local (deterministic"
                                               " rollouts); give a configuration with it, or fit: null")
    report: dict[str, Any] = {"experiment": "fig9", "config": cfg.echo(), "objects": {}}
    for obj_index, name in enumerate(cfg.objects):
        start = time.perf_counter()
        seed = cfg.record_seed + 100 * obj_index
        worlds = ("real", "virtual")
        sets = {world: record_trials(out / "sets" / name / world, name, world, trials=cfg.trials, seed=seed,
                                     sweep=sweep, scene=cfg.scene, progress=progress) for world in worlds}
        trials = {world: share_trials(sweep, paths) for world, paths in sets.items()}
        features = sweep.run([Piece(f"{name} ({world}) trial {i}: features", training_samples,
                                    (trials[world][i], settings)) for world in worlds for i in range(cfg.trials)],
                             on_done=advance)
        data = {world: sweep.share_each(features[k * cfg.trials:(k + 1) * cfg.trials])
                for k, world in enumerate(worlds)}
        recorded = time.perf_counter() - start
        folds = kfold_indices(cfg.trials, cfg.folds, rng=np.random.default_rng([cfg.seed, obj_index]))
        training = [Piece(f"{name} fold {fold + 1}/{cfg.folds}: trained on {world}", train_experts,
                          ([trials[world][i] for i in train_idx], [data[world][i] for i in train_idx],
                           settings, (cfg.seed, obj_index, fold)))
                    for fold, (train_idx, _) in enumerate(folds) for world in worlds]
        fitting = [] if cfg.fit is None else [
            Piece(f"{name} fold {fold + 1}/{cfg.folds}: physics fitted on {world}", fit_physics,
                  ([trials[world][i] for i in train_idx], base, cfg.fit, (cfg.seed, obj_index, fold, _FIT, w)))
            for fold, (train_idx, _) in enumerate(folds) for w, world in enumerate(worlds)]
        done = sweep.run(training + fitting, on_done=advance)
        trained, fits = done[:len(training)], done[len(training):]
        train_seconds = sum(s for _, s in trained)
        pieces, where = [], []
        for fold, (_, test_idx) in enumerate(folds):
            models = dict(zip(worlds, (model for model, _ in trained[2 * fold: 2 * fold + 2])))
            fitted = None if cfg.fit is None else dict(zip(worlds, (c for c, _, _ in fits[2 * fold: 2 * fold + 2])))
            predictors = {key: sweep.share(p) for key, p in
                          _predictors(cfg, models["real"], models["virtual"], physics, fitted).items()}
            for i in test_idx:
                for key in configs:
                    pieces.append(Piece(f"{name} fold {fold + 1}/{cfg.folds}: {key} predicted trial {int(i)}",
                                        predict_and_score, (predictors[key], trials["real"][i],
                                                            (cfg.seed, obj_index, int(i)))))
                    where.append((fold, key))
        rows: dict[str, list[dict]] = {key: [] for key in configs}
        seconds = dict.fromkeys(configs, 0.0)
        for (fold, key), (row, s) in zip(where, sweep.run(pieces, on_done=advance)):
            row["fold"] = fold
            rows[key].append(row)
            seconds[key] += s
        report["objects"][name] = {
            "n_trials": cfg.trials, "folds": cfg.folds, "record_seed": seed,
            "seconds": {"record_and_features": recorded, "training": train_seconds,
                        "total": time.perf_counter() - start},
            "configs": {key: summarise(rows[key], seconds[key]) for key in configs}}
        if cfg.fit is not None:
            report["objects"][name]["seconds"]["fitting"] = sum(s for _, _, s in fits)
            # per world, each fold's fit: its trials, constants and objective (no timing, no paths)
            report["objects"][name]["fits"] = {
                world: [{"fold": fold, **fits[2 * fold + w][1]} for fold in range(cfg.folds)]
                for w, world in enumerate(worlds)}
    report["claims"] = claims(report)
    return report


def claims(report: dict) -> dict:
    """The paper's claims (a) and (b), per object."""
    out = {}
    for name, obj in report["objects"].items():
        c = obj["configs"]
        av = {k: c[k]["E_av"] for k in LEARNED}
        ok = all(v is not None for v in av.values())
        out[name] = {
            "a_virtual_physics_below_virtual_multi": bool(ok and av["virtual+physics"] < av["virtual+multi"]),
            "b_real_multi_best_learned": bool(ok and min(av, key=lambda k: av[k]) == "real+multi"),
        }
    return out


def format_value(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def fig9_markdown(report: dict) -> str:
    """The Fig. 9 table in markdown."""
    lines = []
    for name, obj in report["objects"].items():
        lines.append(f"**{name}** — {obj['n_trials']} real trials, {obj['folds']}-fold cross-validation")
        lines.append("")
        lines.append("| configuration | what | E_av | ± sem | E_f | ± sem | s/trial |")
        lines.append("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
        for key in [k for k in CONFIGS if k in obj["configs"]]:  # (a report of fit: null has no fitted ones)
            c = obj["configs"][key]
            lines.append(f"| {key} | {LABELS[key]} | {format_value(c['E_av'])} | {format_value(c['E_av_sem'])} | {format_value(c['E_f'])} |"
                         f" {format_value(c['E_f_sem'])} | {c['seconds_per_trial']:.2f} |")
        cl = report["claims"][name]
        lines.append("")
        lines.append(f"(a) virtual+physics E_av < virtual+multi E_av: **{'holds' if cl['a_virtual_physics_below_virtual_multi'] else 'fails'}**; "
                     f"(b) real+multi is the best learned configuration: **{'holds' if cl['b_real_multi_best_learned'] else 'fails'}**")
        lines.append("")
        for world, fits in obj.get("fits", {}).items():
            done = [f for f in fits if f["trials"]]
            if done:
                most = max(len(f["trials"]) for f in done)
                lines.append(f"fitted on {world} (median over {len(done)} folds, each fit on at most {most} trials):"
                             f" C_f {np.median([f['C_f'] for f in done]):.2f}, C_ff"
                             f" {np.median([f['C_ff'] for f in done]):.2f}, C_a {np.median([f['C_a'] for f in done]):.2f},"
                             f" support_rim {np.median([f['support_rim'] for f in done]):.2f}, training objective"
                             f" {np.median([f['start_value'] for f in done]):.3f} → {np.median([f['value'] for f in done]):.3f}")
                lines.append("")
    return "\n".join(lines)


def bar_chart(path: Path, groups: dict[str, dict[str, dict]], order: tuple[str, ...], title: str) -> None:
    """Horizontal bars of E_av and E_f per group, in the style of the paper's Fig. 9, written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from predictors.io import atomic_path

    n = len(groups)
    bars = max(len([k for k in order if k in configs]) for configs in groups.values())  # (fit: null has 7)
    fig, axes = plt.subplots(n, 2, figsize=(10, 0.5 * bars * n + 1.2), squeeze=False)
    colours = {"real+multi": "#3b6fb6", "real+physics": "#7fa7de", "virtual+physics": "#e08a2c",
               "virtual+multi": "#b5482a", "physics": "#6b9e4f", "real+fitted": "#2f7d6d",
               "virtual+fitted": "#a3c95b", "engine": "#8a8a8a", "static": "#c9c9c9",
               "learned-only": "#b5482a", "with-physics": "#e08a2c"}
    for row, (name, configs) in enumerate(groups.items()):
        for col, metric in enumerate(("E_av", "E_f")):
            ax = axes[row][col]
            keys = [k for k in order if k in configs]
            values = [configs[k][metric] if configs[k][metric] is not None else 0.0 for k in keys]
            errs = [configs[k].get(f"{metric}_sem") or 0.0 for k in keys]
            y = np.arange(len(keys))[::-1]
            ax.barh(y, values, xerr=errs, color=[colours.get(k, "#888888") for k in keys], capsize=2)
            ax.set_yticks(y, [LABELS.get(k, k) for k in keys], fontsize=8)
            for yi, v, e in zip(y, values, errs):
                ax.text(v + e, yi, f"  {v:.2f}", va="center", fontsize=7)
            ax.set_xlabel(f"normalised {'average' if metric == 'E_av' else 'final'} error {metric}")
            ax.set_title(f"{name}: {metric}", fontsize=9)
            ax.set_xlim(0, max([v + e for v, e in zip(values, errs)] + [1.0]) * 1.18)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.4 / fig.get_figheight()))  # room for the title above the first row
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
