"""The novel-object transfer experiment: learned experts trained on real trials of some objects predict real
trials of other objects, learned-only against with-physics (the paper's claim (c))."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from pushtrack.experiments.fig9 import Fig9Config, format_value, record_trials, score_prediction, summarise


def run_transfer(cfg: Fig9Config, out: Path, *, progress: Any = None) -> dict:
    """Train on real trials of ``transfer_train`` objects, predict real trials of ``transfer_test`` objects."""
    from predictors.poe import PoEPredictor, load_poe_settings, train
    from pushtrack.registry import make_predictor
    from predictors.formats.trial import load_trial

    settings = load_poe_settings(**cfg.poe)
    start = time.perf_counter()
    train_trials = []
    for i, name in enumerate(cfg.transfer_train):
        paths = record_trials(out / "sets" / "train" / name, name, "real", trials=cfg.transfer_train_trials,
                              seed=cfg.record_seed + 500 + 10 * i)
        train_trials += [load_trial(p) for p in paths]
    model = train(train_trials, rng=np.random.default_rng([cfg.seed, 77]), settings=settings)
    train_seconds = time.perf_counter() - start
    predictors = {"learned-only": PoEPredictor(model), "with-physics": PoEPredictor(model, with_physics=True),
                  "physics": make_predictor("physics", n_particles=cfg.physics_particles),
                  "static": make_predictor("static")}
    report: dict[str, Any] = {"experiment": "transfer", "config": cfg.__dict__, "train_objects": cfg.transfer_train,
                              "n_train_trials": len(train_trials), "train_seconds": train_seconds, "objects": {}}
    for j, name in enumerate(cfg.transfer_test):
        paths = record_trials(out / "sets" / "test" / name, name, "real", trials=cfg.transfer_test_trials,
                              seed=cfg.record_seed + 700 + 10 * j)
        rows: dict[str, list[dict]] = {key: [] for key in predictors}
        seconds = dict.fromkeys(predictors, 0.0)
        for i, path in enumerate(paths):
            trial = load_trial(path)
            for key, predictor in predictors.items():
                row, s = score_prediction(predictor, trial, np.random.default_rng([cfg.seed, 78, j, i]))
                rows[key].append(row)
                seconds[key] += s
            if progress is not None:
                progress.advance(note=name)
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
