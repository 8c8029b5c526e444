"""What learning from a push's first and last poses costs, on a set where every pose is known (docs/poe.md,
"Learning from the first and last poses").

    python bench/gaps.py SET [--train N] [--test K] [--seed S]

Trains the learned experts twice on the first N trials of SET (default 100): on every recorded pose, and on
each trial's first and last pose alone with the steady motion between them (predictors.poe.gaps, what
``pushtrack learn`` does with an imported Zhou log). Prints how far the filled poses are from the true ones
(per step and over a trial), then E_av and E_f (eq. 23, 24) on the last K trials (default 20) of the experts
with physics (eq. 20) and alone (eq. 11) from both trainings, and of physics alone, predicted open loop with
``default_rng([seed, i])`` for test trial i.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np


def endpoints_only(trial):
    """The same trial as a log that knows its first and last poses only."""
    T = trial.ground_truth()
    return dataclasses.replace(trial, meta={**trial.meta, "ground_truth_steps": [0, trial.steps]},
                               _ground_truth=T[[0, -1]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("set", metavar="SET", help="trials that know every pose (pushtrack record)")
    parser.add_argument("--train", type=int, default=100, metavar="N", help="train on the first N trials")
    parser.add_argument("--test", type=int, default=20, metavar="K", help="score the last K trials")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from predictors.formats.trial import load_trial, trial_dirs
    from predictors.metrics import metric_points, score_trial
    from predictors.poe import PoEPredictor, load_poe_settings, train, trial_training_poses
    from predictors.rollout import PhysicsPredictor
    from predictors.se3 import inertial_motion_from_poses, rotation_angle

    paths = trial_dirs(args.set)
    if args.train + args.test > len(paths):
        raise SystemExit(f"bench/gaps.py: {args.set} holds {len(paths)} trials, fewer than {args.train} + {args.test}")
    settings = load_poe_settings()
    full = [load_trial(p) for p in paths[: args.train]]
    thinned = [endpoints_only(t) for t in full]
    tests = [load_trial(p) for p in paths[-args.test:]]

    step_error, pose_error = [], []
    for trial, thin in zip(full, thinned):
        T_true, T_fill = trial.ground_truth(), trial_training_poses(thin, settings)
        p_true, p_fill = np.diff(T_true[:, :3, 3], axis=0), np.diff(T_fill[:, :3, 3], axis=0)
        step_error.append(np.linalg.norm(p_true - p_fill, axis=1).mean())
        pose_error.append(np.linalg.norm(T_true[:, :3, 3] - T_fill[:, :3, 3], axis=1).mean())
    step = np.mean([np.linalg.norm(np.diff(t.ground_truth()[:, :3, 3], axis=0), axis=1).mean() for t in full])
    turn = np.mean([rotation_angle(inertial_motion_from_poses(t.ground_truth()[:-1], t.ground_truth()[1:])).mean()
                    for t in full])
    print(f"filled poses of {len(full)} training trials against the recorded ones: per-step motion off by"
          f" {1000 * np.mean(step_error):.3f} mm (mean step {1000 * step:.3f} mm, {np.degrees(turn):.3f} deg),"
          f" the pose off by {1000 * np.mean(pose_error):.2f} mm on average over a trial\n", flush=True)

    models = {}
    for name, trials in (("every pose", full), ("first and last", thinned)):
        start = time.perf_counter()
        models[name] = train(trials, rng=np.random.default_rng(args.seed), settings=settings)
        print(f"trained on {name}: {time.perf_counter() - start:.0f} s", flush=True)
    columns = {"physics alone": PhysicsPredictor()}
    for name, model in models.items():
        columns[f"experts + physics, {name}"] = PoEPredictor(model, with_physics=True, settings=settings)
        columns[f"experts alone, {name}"] = PoEPredictor(model, with_physics=False, settings=settings)
    print(f"\n| on the last {len(tests)} trials | E_av | E_f | CPU s/trial |")
    print("| --- | ---: | ---: | ---: |")
    for name, predictor in columns.items():
        scores, cpu = [], time.process_time()
        for i, trial in enumerate(tests):
            T = predictor.predict(trial, rng=np.random.default_rng([args.seed, i])).T_world_object
            scores.append(score_trial(T, trial.ground_truth(), metric_points(trial.mesh)))
        moved = [s for s in scores if s.E_av is not None]  # a trial whose object never moved 1 mm scores neither
        print(f"| {name} | {np.mean([s.E_av for s in moved]):.3f} | {np.mean([s.E_f for s in moved]):.3f} |"
              f" {(time.process_time() - cpu) / len(tests):.2f} |", flush=True)


if __name__ == "__main__":
    main()
