"""The novel-object transfer experiment: learned experts trained on real trials of some objects predict real
trials of other objects, learned-only against with-physics (the paper's claim (c))."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from predictors.sweep import Piece, Sweep
from pushtrack.experiments.fig9 import (Fig9Config, format_value, predict_and_score, record_trials, share_trials,
                                        summarise, train_experts, training_samples)

PREDICTORS = ("learned-only", "with-physics", "physics", "static")


def count_pieces(cfg: Fig9Config) -> int:
    """How many pieces of work :func:`run_transfer` does: each training trial recorded and its features
    extracted, one training, each test trial recorded and predicted four ways."""
    n_train = cfg.transfer_train_trials * len(cfg.transfer_train)
    n_test = cfg.transfer_test_trials * len(cfg.transfer_test)
    return 2 * n_train + 1 + n_test * (1 + len(PREDICTORS))


def run_transfer(cfg: Fig9Config, out: Path, *, sweep: Sweep | None = None, progress: Any = None) -> dict:
    """Train on real trials of ``transfer_train`` objects, predict real trials of ``transfer_test`` objects.

    Every recording, feature extraction, the training and every prediction is a piece of ``sweep``
    (default: in this process). ``cfg.physics_config`` (``--physics-config``), when given, is the constants of
    with-physics and physics; a file fitted on another object than a test object is refused first.
    """
    from predictors.poe import PoEPredictor, load_poe_settings
    from predictors.rollout import PhysicsPredictor
    from pushtrack.experiments.fig9 import load_experiment_physics
    from pushtrack.registry import make_predictor

    sweep = sweep if sweep is not None else Sweep(jobs=1)

    def advance(i: int, piece: Piece, result: Any) -> None:
        if progress is not None:
            progress.advance(note=piece.name)

    settings = load_poe_settings(**cfg.poe)
    physics = load_experiment_physics(cfg, cfg.transfer_test)
    start = time.perf_counter()
    train_paths = []
    for i, name in enumerate(cfg.transfer_train):
        train_paths += record_trials(out / "sets" / "train" / name, name, "real", trials=cfg.transfer_train_trials,
                                     seed=cfg.record_seed + 500 + 10 * i, sweep=sweep, scene=cfg.scene,
                                     progress=progress)
    train_trials = share_trials(sweep, train_paths)
    data = sweep.share_each(sweep.run([Piece(f"train trial {p.parent.name}/{p.name}: features", training_samples,
                                             (t, settings)) for p, t in zip(train_paths, train_trials)],
                                      on_done=advance))
    [(model, _)] = sweep.run([Piece("transfer: trained", train_experts,
                                    (train_trials, data, settings, (cfg.seed, 77)))],
                             on_done=advance)
    train_seconds = time.perf_counter() - start
    predictors = {"learned-only": PoEPredictor(model),
                  "with-physics": PoEPredictor(model, with_physics=True, physics_config=physics),
                  "physics": (make_predictor("physics", n_particles=cfg.physics_particles) if physics is None
                              else PhysicsPredictor(config=physics, n_particles=cfg.physics_particles)),
                  "static": make_predictor("static")}
    shared = {key: sweep.share(p) for key, p in predictors.items()}
    report: dict[str, Any] = {"experiment": "transfer", "config": cfg.echo(), "train_objects": cfg.transfer_train,
                              "n_train_trials": len(train_paths), "train_seconds": train_seconds, "objects": {}}
    for j, name in enumerate(cfg.transfer_test):
        paths = record_trials(out / "sets" / "test" / name, name, "real", trials=cfg.transfer_test_trials,
                              seed=cfg.record_seed + 700 + 10 * j, sweep=sweep, scene=cfg.scene,
                              progress=progress)
        trials = share_trials(sweep, paths)
        keys = [key for _ in paths for key in predictors]
        pieces = [Piece(f"{name}: {key} predicted {path.name}", predict_and_score,
                        (shared[key], trial, (cfg.seed, 78, j, i)))
                  for i, (path, trial) in enumerate(zip(paths, trials)) for key in predictors]
        rows: dict[str, list[dict]] = {key: [] for key in predictors}
        seconds = dict.fromkeys(predictors, 0.0)
        for key, (row, s) in zip(keys, sweep.run(pieces, on_done=advance)):
            rows[key].append(row)
            seconds[key] += s
        report["objects"][name] = {"n_trials": len(paths),
                                   "configs": {k: summarise(rows[k], seconds[k]) for k in predictors}}
    report["claims"] = {name: {"c_with_physics_below_learned_only": bool(
        o["configs"]["with-physics"]["E_av"] is not None and o["configs"]["learned-only"]["E_av"] is not None
        and o["configs"]["with-physics"]["E_av"] < o["configs"]["learned-only"]["E_av"])}
        for name, o in report["objects"].items()}
    return report


TRANSFER_ORDER = ("learned-only", "with-physics", "physics", "static")


def transfer_markdown(report: dict) -> str:
    """The transfer table in markdown."""
    lines = [f"Trained on {report['n_train_trials']} real trials of {', '.join(report['train_objects'])}.", "",
             "| test object | configuration | E_av | ± sem | E_f | ± sem | s/trial |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: |"]
    for name, obj in report["objects"].items():
        for key in TRANSFER_ORDER:
            c = obj["configs"][key]
            lines.append(f"| {name} ({obj['n_trials']} trials) | {key} | {format_value(c['E_av'])} | {format_value(c['E_av_sem'])} |"
                         f" {format_value(c['E_f'])} | {format_value(c['E_f_sem'])} | {c['seconds_per_trial']:.2f} |")
    lines.append("")
    for name, c in report["claims"].items():
        lines.append(f"(c) {name}: with physics E_av < learned-only E_av: "
                     f"**{'holds' if c['c_with_physics_below_learned_only'] else 'fails'}**")
    return "\n".join(lines) + "\n"
