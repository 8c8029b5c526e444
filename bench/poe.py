"""Training and prediction seconds of the learned product of experts against the training-set size.

Usage:  python bench/poe.py [--sizes 20,100,500] [--test 3] [--object box] [--seed 21] [--data DIR]

Records max(sizes) + test real-world trials without video (into --data, reused when it already holds
them), then for each size trains the experts on the first N trials (feature extraction and bandwidth fit,
timed separately) and predicts the test trials open loop, learned-only and with the Boltzmann expert
(eq. 20). Prints wall-clock and CPU seconds (CPU: what one core spends; the machine may be shared) and, as
the baseline, the physics predictor alone on the same test trials. Target: prediction <= 5 s per
150-step trial with 500 training trials.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def _timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="20,100,500")
    parser.add_argument("--test", type=int, default=3)
    parser.add_argument("--object", default="box")
    parser.add_argument("--seed", type=int, default=21)
    parser.add_argument("--data", default=None, help="where to keep the recorded trials (default: a temp dir)")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]

    from predictors.poe import PoEPredictor, load_poe_settings, train, trial_training_data
    from pushtrack.registry import make_predictor
    from predictors.formats.trial import load_trial, trial_dirs
    from sim.objects import load_object
    from sim.record import record_set
    from sim.scene import load_scene_config
    from sim.worlds import load_world

    total = max(sizes) + args.test
    with tempfile.TemporaryDirectory(prefix="pushtrack-bench-") as tmp:
        data_dir = Path(args.data) if args.data else Path(tmp)
        have = len(trial_dirs(data_dir)) if data_dir.is_dir() and any(data_dir.iterdir()) else 0
        if have < total:
            _, wall, _ = _timed(lambda: record_set(data_dir, load_object(args.object), load_world("real"),
                                                   load_scene_config(), trials=total - have, seed=args.seed,
                                                   video=False, first_index=have))
            print(f"recorded {total - have} trials in {wall:.1f} s")
        trials = [load_trial(p) for p in trial_dirs(data_dir)[:total]]
        test, pool = trials[-args.test:], trials[:-args.test]
        settings = load_poe_settings()
        physics = make_predictor("physics", n_particles=settings.n_particles)
        base = [_timed(lambda t=t, i=i: physics.predict(t, rng=np.random.default_rng([args.seed, i])))[1:]
                for i, t in enumerate(test)]
        print(f"{args.object}, real world, {test[0].steps}-step test trials: {args.test}; "
              f"physics alone (N = {settings.n_particles}): {np.mean([b[0] for b in base]):.2f} s wall,"
              f" {np.mean([b[1] for b in base]):.2f} s cpu per trial")
        print(f"{'trials':>6} {'features s':>10} {'fit s':>8} {'samples':>8} | {'predict s/trial':>15} {'cpu':>6}"
              f" | {'+physics s/trial':>16} {'cpu':>6}")
        for n in sizes:
            data, f_wall, _ = _timed(lambda n=n: [trial_training_data(t, settings) for t in pool[:n]])
            model, t_wall, _ = _timed(lambda n=n, data=data: train(pool[:n], rng=np.random.default_rng(0),
                                                                   settings=settings, data=data))
            row = []
            for with_physics in (False, True):
                predictor = PoEPredictor(model, with_physics=with_physics)
                runs = [_timed(lambda t=t, i=i: predictor.predict(t, rng=np.random.default_rng([args.seed, i])))[1:]
                        for i, t in enumerate(test)]
                row += [np.mean([r[0] for r in runs]), np.mean([r[1] for r in runs])]
            samples = sum(k.n for k in model.experts.values())
            print(f"{n:>6} {f_wall:>10.2f} {t_wall:>8.2f} {samples:>8} | {row[0]:>15.2f} {row[1]:>6.2f}"
                  f" | {row[2]:>16.2f} {row[3]:>6.2f}", flush=True)


if __name__ == "__main__":
    main()
