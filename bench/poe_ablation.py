"""Open-loop E_av of the product of experts under settings switched one by one (docs/poe.md, "Ablation").

    python bench/poe_ablation.py SET N_TRAIN TEST_INDICES VARIANTS

SET holds real trials (a development set, never a check set); the experts are trained on its first N_TRAIN
trials (default_rng(0)), and the trials at TEST_INDICES (comma-separated) are predicted open loop
(default_rng(5)). VARIANTS is a JSON mapping of a name to ``[overrides of configs/predictors/poe.yaml,
with_physics]``; the name ``physics`` is the physics predictor alone (128 particles). One model is trained
per distinct set of training-relevant overrides. Prints each variant's mean E_av and the per-trial values.

Example (the docs' ablation):

    python bench/poe_ablation.py DEV 40 300,303,306,309 \
        '{"physics": [{}, false], "real+physics": [{}, true], "unseeded": [{"physics_seed": false}, true]}'
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

TRAINING_KEYS = ("previous_motion", "residual", "per_dimension_bandwidths", "local_lever", "neighbours")


def main() -> int:
    from predictors.formats.trial import load_trial, trial_dirs
    from predictors.metrics import metric_points, score_trial
    from predictors.poe import PoEPredictor, load_poe_settings, train
    from predictors.rollout import PhysicsPredictor

    if len(sys.argv) != 5:
        print(__doc__, file=sys.stderr)
        return 2
    paths = trial_dirs(sys.argv[1])
    n_train, tests = int(sys.argv[2]), [int(x) for x in sys.argv[3].split(",")]
    variants = json.loads(sys.argv[4])
    train_trials = [load_trial(p) for p in paths[:n_train]]
    test_trials = [load_trial(paths[i]) for i in tests]
    models = {}
    for name, (overrides, with_physics) in variants.items():
        settings = load_poe_settings(**overrides)
        if name == "physics":
            predictor = PhysicsPredictor(n_particles=128)
        else:
            key = json.dumps({k: v for k, v in overrides.items() if k in TRAINING_KEYS}, sort_keys=True)
            if key not in models:
                start = time.time()
                models[key] = train(train_trials, rng=np.random.default_rng(0), settings=settings)
                print(f"trained {key} in {time.time() - start:.0f} s", flush=True)
            predictor = PoEPredictor(models[key], with_physics=with_physics, settings=settings)
        start = time.time()
        scores = []
        for trial in test_trials:
            T = predictor.predict(trial, rng=np.random.default_rng(5)).T_world_object
            scores.append(score_trial(T, trial.ground_truth(), metric_points(trial.mesh)).E_av)
        print(f"{name}: E_av {np.mean(scores):.3f} per trial {[round(float(x), 3) for x in scores]} "
              f"({time.time() - start:.0f} s wall)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
