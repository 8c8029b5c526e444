"""The E_av / E_f table of docs/physics.md: physics, engine and static on four objects, real-world trials.

Usage:  python bench/table.py [--trials 30] [--seed 100] [--out DIR] [--objects box,...] [--before KEY=VALUE,...]

Records OUT/OBJECT (real world, no video) unless already there, runs `pushtrack evaluate` for each
predictor with --json, and prints a Markdown table. ``--before solver=de,particle_placement=random`` adds
the physics expert with those settings changed in configs/predictors/physics.yaml (written to
OUT/physics_before.yaml) as two more columns, on the same trials in the same run.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import yaml

OBJECTS = ("box", "cylinder", "polyflap", "tallbox")
PREDICTORS = ("physics", "engine", "static")


def before_config(out: Path, settings: str) -> Path:
    """The shipped physics.yaml with ``KEY=VALUE,...`` changed (values read as YAML), written to OUT."""
    from predictors.io import config_path

    config = yaml.safe_load(config_path("predictors", "physics.yaml").read_text())
    for item in settings.split(","):
        key, value = item.split("=", 1)
        if key.strip() not in config:
            raise SystemExit(f"--before: {key.strip()} is not a key of physics.yaml")
        config[key.strip()] = yaml.safe_load(value)
    path = out / "physics_before.yaml"
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--out", default="pushtrack-table")
    parser.add_argument("--objects", default=",".join(OBJECTS))
    parser.add_argument("--before", default=None, help="KEY=VALUE,... of physics.yaml for the 'before' columns")
    args = parser.parse_args()
    out = Path(args.out)
    exe = [sys.executable, "-m", "pushtrack.cli"]
    runs = [(name, name, []) for name in PREDICTORS]
    if args.before:
        runs.insert(1, ("before", "physics", ["--physics-config", str(before_config(out, args.before))]))
    objects = args.objects.split(",")
    rows = {}
    for obj in objects:
        trials = out / obj
        if not trials.is_dir():
            subprocess.run(exe + ["record", str(trials), "--object", obj, "--world", "real", "--trials",
                                  str(args.trials), "--seed", str(args.seed), "--no-video"], check=True)
        for label, name, extra in runs:
            report = out / f"{obj}_{label}.json"
            subprocess.run(exe + ["evaluate", str(trials), "--predictor", name, "--json", str(report), "--quiet",
                                  "--seed", "0"] + extra, check=True, stdout=subprocess.DEVNULL)
            rows[obj, label] = json.loads(report.read_text())
    fmt = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
    print(f"Real-world trials, seed {args.seed}, {args.trials} per object; E_av / E_f (lower is better)")
    if args.before:
        print(f"before: physics with {args.before}")
    print()
    labels = [label for label, _, _ in runs]
    print("| object | " + " | ".join(f"{p} E_av | {p} E_f" for p in labels) + " | scored |")
    print("| --- | " + " | ".join("---: | ---:" for _ in labels) + " | ---: |")
    for obj in objects:
        cells = " | ".join(f"{fmt(rows[obj, p]['E_av'])} | {fmt(rows[obj, p]['E_f'])}" for p in labels)
        r = rows[obj, "physics"]
        print(f"| {obj} | {cells} | {r['n_scored']}/{r['n_trials']} |")


if __name__ == "__main__":
    main()
