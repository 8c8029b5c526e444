"""Seconds per 150-step open-loop prediction: physics (N = 256) and engine on the same trials, side by side.

Usage:  python bench/predict.py [--trials 5] [--object box] [--seed 11] [--particles 256]

Records the trials first (real world, no video), then times each predictor on each trial. Prints wall-clock
and CPU seconds (the CPU time is what one core spends; the machine may be shared), and physics / engine.
Before the timed runs each predictor predicts the first trial once, untimed: what a process pays once (the
physics expert's compiled kernels load from numba's cache, or compile on the very first run; pybullet
starts) is printed on its own line, not mixed into the per-trial figures.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--object", default="box")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--particles", type=int, default=256)
    args = parser.parse_args()

    from pushtrack.registry import make_predictor
    from predictors.formats.trial import load_trial
    from sim.objects import load_object
    from sim.record import record_set
    from sim.scene import load_scene_config
    from sim.worlds import load_world

    with tempfile.TemporaryDirectory(prefix="pushtrack-bench-") as tmp:
        paths = record_set(tmp, load_object(args.object), load_world("real"), load_scene_config(),
                           trials=args.trials, seed=args.seed, video=False)
        trials = [load_trial(p) for p in paths]
        predictors = {"physics": make_predictor("physics", n_particles=args.particles),
                      "engine": make_predictor("engine")}
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in predictors}
        once: dict[str, tuple[float, float]] = {}
        for name, predictor in predictors.items():
            wall, cpu = time.perf_counter(), time.process_time()
            predictor.predict(trials[0], rng=np.random.default_rng([args.seed, 0]))
            once[name] = (time.perf_counter() - wall, time.process_time() - cpu)
        for i, trial in enumerate(trials):
            for name, predictor in predictors.items():
                wall, cpu = time.perf_counter(), time.process_time()
                predictor.predict(trial, rng=np.random.default_rng([args.seed, i]))
                times[name].append((time.perf_counter() - wall, time.process_time() - cpu))
    print(f"{args.trials} real-world {args.object} trials of {trials[0].steps} steps (seed {args.seed});"
          f" physics with N = {args.particles} particles")
    print(f"{'trial':<12} {'physics wall':>12} {'physics cpu':>12} {'engine wall':>12} {'engine cpu':>12}"
          f" {'ratio (cpu)':>12}")
    for i, trial in enumerate(trials):
        (pw, pc), (ew, ec) = times["physics"][i], times["engine"][i]
        print(f"{trial.name:<12} {pw:>12.3f} {pc:>12.3f} {ew:>12.3f} {ec:>12.3f} {pc / ec:>12.2f}")
    pw, pc = np.mean(times["physics"], axis=0)
    ew, ec = np.mean(times["engine"], axis=0)
    print(f"{'mean':<12} {pw:>12.3f} {pc:>12.3f} {ew:>12.3f} {ec:>12.3f} {pc / ec:>12.2f}")
    print(f"seconds per 150-step prediction (CPU): physics {pc:.3f}, engine {ec:.3f}, physics/engine {pc / ec:.2f}x")
    print("first prediction in the process, untimed above (wall / CPU s): "
          + ", ".join(f"{name} {w:.3f} / {c:.3f}" for name, (w, c) in once.items()))


if __name__ == "__main__":
    main()
