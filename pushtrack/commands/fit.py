"""``pushtrack fit``: fit the minimum-energy expert's constants to recorded pushes (docs/physics.md)."""

from __future__ import annotations

import argparse

HELP = "fit the physics expert's constants to recorded pushes"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "fit", help=HELP, description=(
            "Fit the minimum-energy expert to the pushes of one object: C_f, C_ff, C_a, the centre of mass and"
            " the table's support pressure by minimising the open-loop error of the most likely rollout (E_av"
            " where every pose is known, E_f where only the first and last are), then kT so that the samples'"
            " central 90 % region holds the true final position in 90 % of the trials. Writes a physics"
            " configuration for --physics-config that records what it was fitted on; it applies to that"
            " object only."))
    p.add_argument("sets", nargs="+", metavar="SET", help="sets (directories of trials) or single trials")
    p.add_argument("--out", required=True, metavar="FITTED.yaml", help="the fitted physics configuration")
    p.add_argument("--physics-config", default=None, metavar="YAML",
                   help="where to start and the constants not fitted (default: configs/predictors/physics.yaml); a"
                        " file fitted on the same object is a warm start (with --evaluations 1, kT alone is fitted"
                        " again)")
    p.add_argument("--resolution", choices=("base", "fine"), default="base",
                   help="the particle sample fitted with: base, the base configuration's; fine, 1024 particles, 80 %%"
                        " on the surface, the finger inflated by 0.7 mm (about three times the time per rollout;"
                        " docs/physics.md)")
    p.add_argument("--evaluations", type=int, default=50, metavar="N",
                   help="objective evaluations of the first stage at most (default: 50: 60 pushes in about 6 minutes"
                        " on 2 cores; more fit better, docs/physics.md)")
    p.add_argument("--method", choices=("nelder-mead", "compass"), default="nelder-mead",
                   help="the search of the first stage (default: nelder-mead; compass: a compass search, each"
                        " constant stepped both ways in turn, docs/physics.md)")
    p.add_argument("--fit-friction-norm", action="store_true",
                   help="also fit the table friction's power mean (friction_norm) between 1 (Coulomb's sum over the"
                        " support, eq. 16) and 2 (the quadratic limit surface's form); default: keep the base's")
    p.add_argument("--validation", type=float, default=0.0, metavar="F",
                   help="hold out this share of the moved trials (at most 0.5; within toppled and not alike) and keep"
                        " the constants of the search's successive bests that they score best, the start among"
                        " them (early stopping; default: 0, none held out)")
    p.add_argument("--samples", type=int, default=16, metavar="K",
                   help="trajectories per trial for kT (default: 16; 0 keeps the base's kT)")
    p.add_argument("--kt-trials", type=int, default=20, metavar="N",
                   help="moved trials used for kT at most (default: 20)")
    p.add_argument("--kt-passes", type=int, default=8, metavar="N", help="passes of the kT fit (default: 8)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="worker processes for the rollouts (default: one per core); 1 runs here")
    p.add_argument("--seed", type=int, default=0, help="random seed of the kT fit's draws (default: 0)")
    return p


def run(args: argparse.Namespace) -> int:
    import os
    import time
    from pathlib import Path

    from predictors.errors import BadInput
    from predictors.formats.trial import trial_dirs
    from predictors.io import atomic_write_text, check_output_files, config_path, read_yaml_mapping
    from predictors.physics import load_physics_config
    from predictors.physics.fit import FINE_SAMPLE, fit, fitted_yaml, load_fit_trials, object_name

    out = Path(args.out)
    for flag, value, least in (("--evaluations", args.evaluations, 1), ("--samples", args.samples, 0),
                               ("--kt-trials", args.kt_trials, 1), ("--kt-passes", args.kt_passes, 1)):
        if value < least:
            raise BadInput(flag, f"must be at least {least}, got {value}")
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if jobs < 1:
        raise BadInput("--jobs", f"must be at least 1, got {jobs}")
    base_path = Path(args.physics_config) if args.physics_config else config_path("predictors", "physics.yaml")
    sample = FINE_SAMPLE if args.resolution == "fine" else {}
    base = load_physics_config(base_path, overrides=sample)
    if base.solver != "local":
        raise BadInput(base_path, "fitting needs solver: local (deterministic rollouts)")
    base_raw = {**read_yaml_mapping(base_path, what="physics configuration"), **sample}
    paths = [p for s in args.sets for p in trial_dirs(s)]
    check_output_files([out], inputs=[base_path, *paths])  # before the fit: not a directory, not one of the inputs
    trials = load_fit_trials(paths)
    name = object_name(trials[0].trial)
    if base.fitted_object is not None and base.fitted_object != name:  # a fitted file of the same one: a warm start
        raise BadInput(base_path, f"was fitted on {base.fitted_object!r}, but the training pushes are of {name!r}")
    start = time.perf_counter()
    result = fit(trials, base, evaluations=args.evaluations, samples=args.samples, kT_trials=args.kt_trials,
                 kT_passes=args.kt_passes, seed=args.seed, jobs=min(jobs, sum(t.moved for t in trials)),
                 method=args.method, friction_norm=args.fit_friction_norm, validation=args.validation)
    text = fitted_yaml(base_raw, result, object_name=name, sets=args.sets, trials=trials, seed=args.seed,
                       samples=args.samples, base_source=str(args.physics_config or "configs/predictors/physics.yaml")
                       + (" with --resolution fine" if sample else ""))
    atomic_write_text(out, text)  # a write error is bad input naming the file
    cfg = result.config
    com = ", ".join(f"{v * 1000:.1f}" for v in cfg.com_offset)
    cover = "-" if result.coverage is None else f"{result.coverage:.2f}"
    print(f"fitted {name} on {len(trials)} trials ({sum(t.moved for t in trials)} moved) in"
          f" {time.perf_counter() - start:.1f} s: objective {result.start_value:.4f} -> {result.value:.4f}"
          f" ({result.evaluations} evaluations)")
    if result.held_out:
        print(f"held-out trials ({len(result.held_out)}): objective {result.held_out_start:.4f} ->"
              f" {result.held_out_value:.4f} (kept evaluation {result.chosen_evaluation}'s constants)")
    print(f"C_f {cfg.C_f:.3f}  C_ff {cfg.C_ff:.3f}  C_a {cfg.C_a:.3f}  centre of mass [{com}] mm  support_rim"
          f" {cfg.support_rim:.2f}  friction_norm {cfg.friction_norm:.3g}  kT {cfg.kT:.4g} (training coverage {cover})")
    print(f"wrote {out}")
    return 0
