"""Fitted physics on our own worlds (docs/physics.md, "Fitting the constants"): fit on 20 trials per object
and world, evaluate on the README's 30-trial real-world seed-100 sets, side by side with the shipped
constants and the engine; the fitted centre of mass against configs/worlds/real.yaml (which the fit never
reads); the samples' 90 % coverage of the true final position with the fitted and the shipped kT.

Usage:  python bench/fit.py --out DIR [--objects box cylinder polyflap tallbox] [--worlds real virtual]
                         [--coverage box] [--samples 16] [--jobs 2] [--evaluations 60] [--method compass]
                         [--resolution fine] ...

Records DIR/train_{real,virtual}_OBJECT (seed 500, 20 trials) and DIR/eval_real_OBJECT (seed 100, 30
trials) with `pushtrack record --no-video` unless there, fits DIR/fitted_WORLD_OBJECT.yaml with `pushtrack
fit` unless there (the budget below), and runs `pushtrack evaluate --json` for each predictor. With
``--resolution fine`` the fits are ``pushtrack fit --resolution fine``'s, and a column scores the shipped
constants with that particle sample (DIR/shipped_fine.yaml), beside the shipped ones.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

OBJECTS = ("box", "cylinder", "polyflap", "tallbox")


def run(cmd: list[str]) -> None:
    print("$ pushtrack " + " ".join(cmd), file=sys.stderr, flush=True)
    subprocess.run([sys.executable, "-m", "pushtrack.cli", *cmd], check=True, stdout=subprocess.DEVNULL)


def evaluate(out: Path, trials: Path, name: str, predictor: str, config: Path | None, jobs: int) -> dict:
    report = out / f"eval_{name}.json"
    if not report.exists():
        run(["evaluate", str(trials), "--predictor", predictor, "--json", str(report), "--quiet", "--seed", "0",
             "--jobs", str(jobs)] + (["--physics-config", str(config)] if config else []))
    return json.loads(report.read_text())


def shipped_fine(out: Path) -> Path:
    """The shipped constants with ``pushtrack fit --resolution fine``'s particle sample, as a file in ``out``."""
    import yaml

    from predictors.io import atomic_write_text, config_path, read_yaml_mapping
    from predictors.physics.fit import FINE_SAMPLE

    path = out / "shipped_fine.yaml"
    if not path.exists():
        shipped = read_yaml_mapping(config_path("predictors", "physics.yaml"), what="physics configuration")
        atomic_write_text(path, yaml.safe_dump({**shipped, **FINE_SAMPLE}, sort_keys=False))
    return path


def coverage(trials: Path, config_path: Path | None, *, samples: int, seed: int, jobs: int) -> dict:
    """How often the true final position lies in the samples' central 90 % disc (predictors.physics.fit)."""
    from predictors.formats.trial import trial_dirs
    from predictors.physics import load_physics_config
    from predictors.physics.fit import Rollouts, _samples_task, central_region, load_fit_trials

    config = load_physics_config(config_path)
    fts = load_fit_trials(trial_dirs(trials))
    moved = [i for i, t in enumerate(fts) if t.moved]
    start = time.perf_counter()
    with Rollouts(fts, jobs=jobs) as pool:
        finals = pool.map(_samples_task, [(i, config, samples, (seed, i)) for i in moved])
    inside, ratio, radius = [], [], []
    for i, final in zip(moved, finals):
        centre, r = central_region(final)
        d = float(np.linalg.norm(fts[i].T_world_object_known[-1, :2, 3] - centre))
        inside.append(d <= r)
        ratio.append(d / max(r, 1e-9))
        radius.append(r)
    return {"coverage": float(np.mean(inside)), "trials": len(moved),
            "median_radius_mm": 1000 * float(np.median(radius)),
            "median_ratio": float(np.median(ratio)), "kT": config.kT, "wall_s": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS))
    parser.add_argument("--train-trials", type=int, default=20)
    parser.add_argument("--eval-trials", type=int, default=30)
    parser.add_argument("--evaluations", type=int, default=60, help="pushtrack fit --evaluations")
    parser.add_argument("--fit-samples", type=int, default=16, help="pushtrack fit --samples")
    parser.add_argument("--kt-trials", type=int, default=20)
    parser.add_argument("--kt-passes", type=int, default=8)
    parser.add_argument("--method", choices=("nelder-mead", "compass"), default="nelder-mead",
                        help="pushtrack fit --method")
    parser.add_argument("--validation", type=float, default=0.0, help="pushtrack fit --validation")
    parser.add_argument("--coverage", nargs="*", default=["box"], help="objects whose coverage is measured")
    parser.add_argument("--samples", type=int, default=16, help="trajectories per trial for the coverage")
    parser.add_argument("--worlds", nargs="+", default=["real", "virtual"], help="the fits' training worlds")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes of each fit and evaluation")
    parser.add_argument("--no-engine", action="store_true", help="leave the engine's column out")
    parser.add_argument("--resolution", choices=("base", "fine"), default="base", help="pushtrack fit --resolution")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = {}
    for obj in args.objects:
        for world, seed, n, prefix in [(w, 500, args.train_trials, f"train_{w}") for w in args.worlds] + [
                ("real", 100, args.eval_trials, "eval_real")]:
            if not (out / f"{prefix}_{obj}").is_dir():
                run(["record", str(out / f"{prefix}_{obj}"), "--object", obj, "--world", world, "--trials", str(n),
                     "--seed", str(seed), "--no-video", "--jobs", "1"])
        for world in args.worlds:
            fitted = out / f"fitted_{world}_{obj}.yaml"
            if not fitted.exists():
                run(["fit", str(out / f"train_{world}_{obj}"), "--out", str(fitted), "--evaluations",
                     str(args.evaluations), "--samples", str(args.fit_samples), "--kt-trials", str(args.kt_trials),
                     "--kt-passes", str(args.kt_passes), "--method", args.method, "--jobs", str(args.jobs),
                     "--validation", str(args.validation), "--resolution", args.resolution, "--seed", "0"])
        trials = out / f"eval_real_{obj}"
        rows[obj] = {"shipped": evaluate(out, trials, f"{obj}_shipped", "physics", None, args.jobs)}
        if args.resolution == "fine":
            rows[obj]["shipped, fine"] = evaluate(out, trials, f"{obj}_shipped_fine", "physics",
                                                  shipped_fine(out), args.jobs)
        for world in args.worlds:
            rows[obj][f"{world}+fitted"] = evaluate(out, trials, f"{obj}_{world}_fitted", "physics",
                                                    out / f"fitted_{world}_{obj}.yaml", args.jobs)
        if not args.no_engine:
            rows[obj]["engine"] = evaluate(out, trials, f"{obj}_engine", "engine", None, args.jobs)
    fmt = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
    names = ("shipped", *(("shipped, fine",) if args.resolution == "fine" else ()),
             *(f"{w}+fitted" for w in args.worlds), *(() if args.no_engine else ("engine",)))
    print(f"Real-world check trials (seed 100, {args.eval_trials} per object); physics fitted on {args.train_trials}"
          " trials per object (seed 500) of the real or the virtual world; E_av / E_f (lower is better)\n")
    print("| object | " + " | ".join(names) + " | real+fitted vs shipped (E_av, E_f) | scored |")
    print("| --- | " + " | ".join("---:" for _ in names) + " | ---: | ---: |")
    for obj, r in rows.items():
        cells = " | ".join(f"{fmt(r[n]['E_av'])} / {fmt(r[n]['E_f'])}" for n in names)
        gain = " / ".join(f"{100 * (r['real+fitted'][k] / r['shipped'][k] - 1):+.0f} %" for k in ("E_av", "E_f"))
        print(f"| {obj} | {cells} | {gain} | {r['shipped']['n_scored']}/{r['shipped']['n_trials']} |")

    import yaml

    real = yaml.safe_load((Path(__file__).resolve().parents[1] / "configs" / "worlds" / "real.yaml").read_text())
    print("\nFitted constants and centre of mass (mm from the volume centroid; 'true': configs/worlds/real.yaml, never"
          " read by the fit)\n")
    print("| object | world | C_f | C_ff | C_a | support_rim | kT | centre of mass | true | distance (xy) |"
          " objective |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | --- | --- | ---: | --- |")
    for obj in rows:
        for world in args.worlds:
            f = yaml.safe_load((out / f"fitted_{world}_{obj}.yaml").read_text())
            com = np.array(f["com_offset"])
            true = np.array(real["com_offsets"][obj]) if world == "real" else np.zeros(3)
            d = np.linalg.norm(com - true) * 1000
            dxy = np.linalg.norm((com - true)[:2]) * 1000
            print(f"| {obj} | {world} | {f['C_f']:.2f} | {f['C_ff']:.2f} | {f['C_a']:.2f} | {f['support_rim']:.2f} |"
                  f" {f['kT']:.4g} | [{', '.join(f'{v * 1000:.1f}' for v in com)}] |"
                  f" [{', '.join(f'{v * 1000:.1f}' for v in true)}] | {d:.1f} ({dxy:.1f}) |"
                  f" {f['fitted']['start_value']:.3f} -> {f['fitted']['value']:.3f} |")
    if args.coverage:
        print(f"\nCoverage of the true final position by the samples' central 90 % disc ({args.samples} samples per"
              " trial, seed 0; the disc about their median holding ceil(0.9 K) of them)\n")
        print("| object | constants | kT | coverage | trials | median radius (mm) | median distance / radius |"
              " wall s |")
        print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
        for obj in args.coverage:
            for name, config in (("shipped", None), ("real+fitted", out / f"fitted_real_{obj}.yaml")):
                c = coverage(out / f"eval_real_{obj}", config, samples=args.samples, seed=0, jobs=args.jobs)
                print(f"| {obj} | {name} | {c['kT']:.4g} | {c['coverage']:.2f} | {c['trials']} |"
                      f" {c['median_radius_mm']:.1f} | {c['median_ratio']:.2f} | {c['wall_s']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
