"""The E_av / E_f table of docs/physics.md: physics, engine and static on four objects, real-world trials.

Usage:  python bench/table.py [--trials 30] [--seed 100] [--out DIR]

Records OUT/OBJECT (real world, no video) unless already there, runs `pushtrack evaluate` for each
predictor with --json, and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

OBJECTS = ("box", "cylinder", "polyflap", "tallbox")
PREDICTORS = ("physics", "engine", "static")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--out", default="pushtrack-table")
    args = parser.parse_args()
    out = Path(args.out)
    exe = [sys.executable, "-m", "pushtrack.cli"]
    rows = {}
    for obj in OBJECTS:
        trials = out / obj
        if not trials.is_dir():
            subprocess.run(exe + ["record", str(trials), "--object", obj, "--world", "real", "--trials",
                                  str(args.trials), "--seed", str(args.seed), "--no-video"], check=True)
        for name in PREDICTORS:
            report = out / f"{obj}_{name}.json"
            subprocess.run(exe + ["evaluate", str(trials), "--predictor", name, "--json", str(report), "--quiet",
                                  "--seed", "0"], check=True, stdout=subprocess.DEVNULL)
            rows[obj, name] = json.loads(report.read_text())
    fmt = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
    print(f"Real-world trials, seed {args.seed}, {args.trials} per object; E_av / E_f (lower is better)\n")
    print("| object | " + " | ".join(f"{p} E_av | {p} E_f" for p in PREDICTORS) + " | scored |")
    print("| --- | " + " | ".join("---: | ---:" for _ in PREDICTORS) + " | ---: |")
    for obj in OBJECTS:
        cells = " | ".join(f"{fmt(rows[obj, p]['E_av'])} | {fmt(rows[obj, p]['E_f'])}" for p in PREDICTORS)
        r = rows[obj, "physics"]
        print(f"| {obj} | {cells} | {r['n_scored']}/{r['n_trials']} |")


if __name__ == "__main__":
    main()
