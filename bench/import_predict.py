"""The physics expert on an imported real push: final position error against the object's travel.

Usage:
    python bench/import_predict.py TRIAL --prediction P.txt          # score one `pushtrack predict` output
    python bench/import_predict.py TRIAL [--seeds 20] [--variant "n_particles=1024 C_a=0"]...

With ``--prediction`` it scores that TUM file. Otherwise it runs the physics predictor (shipped constants,
configs/predictors/physics.yaml) with seeds 0..S-1, once per variant (space-separated ``name=value`` changes
of the constants; the empty variant is the shipped set), and prints the mean and the range over the seeds.
The seed draws the particles and drives differential evolution, so on one short push the spread is large.

Printed per run: the final position error |p_pred(T) - p_true(T)| of the object frame's origin, the object's
travel |p_true(T) - p_true(0)|, their ratio, the final yaw error, and E_av, E_f (eq. 23, 24).
"""

from __future__ import annotations

import argparse

import numpy as np


def yaw(T: np.ndarray) -> np.ndarray:
    return np.arctan2(T[..., 1, 0], T[..., 0, 0])


def final_errors(T_pred: np.ndarray, T_true: np.ndarray, mesh) -> dict[str, float]:
    """Final position error, travel, final yaw error (rad), E_av and E_f of one prediction."""
    from predictors.metrics import metric_points, score_trial

    error = float(np.linalg.norm(T_pred[-1, :3, 3] - T_true[-1, :3, 3]))
    travel = float(np.linalg.norm(T_true[-1, :3, 3] - T_true[0, :3, 3]))
    turn_error = float(np.angle(np.exp(1j * (yaw(T_pred[-1]) - yaw(T_true[-1])))))
    score = score_trial(T_pred, T_true, metric_points(mesh))
    return {"error": error, "travel": travel, "ratio": error / travel, "yaw_error": turn_error,
            "turn_pred": float(yaw(T_pred[-1]) - yaw(T_pred[0])), "turn_true": float(yaw(T_true[-1]) - yaw(T_true[0])),
            "E_av": score.E_av, "E_f": score.E_f}


def parse_variant(text: str, config):
    changes = {}
    for item in text.split():
        key, value = item.split("=", 1)
        current = getattr(config, key)
        changes[key] = (value.lower() == "true") if isinstance(current, bool) else type(current)(value)
    return changes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trial")
    parser.add_argument("--prediction", default=None, metavar="P.txt")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--variant", action="append", default=None, metavar="'k=v k=v'")
    args = parser.parse_args()

    from predictors.physics import load_physics_config
    from predictors.rollout import PhysicsPredictor
    from predictors.formats.trial import load_trial
    from predictors.formats.tum import read_tum

    trial = load_trial(args.trial)
    T_true = trial.ground_truth()
    if args.prediction is not None:
        _, T_pred = read_tum(args.prediction)
        r = final_errors(T_pred, T_true, trial.mesh)
        print(f"{trial.name}: final position error {r['error'] * 1e3:.1f} mm against a travel of {r['travel'] * 1e3:.1f} mm"
              f" (ratio {r['ratio']:.2f}); turn predicted {np.degrees(r['turn_pred']):.1f} deg, true"
              f" {np.degrees(r['turn_true']):.1f} deg; E_av {r['E_av']:.3f}, E_f {r['E_f']:.3f}")
        return
    base = load_physics_config()
    variants = args.variant or [""]
    print(f"{trial.name}: {trial.steps} steps, travel {np.linalg.norm(T_true[-1, :3, 3] - T_true[0, :3, 3]) * 1e3:.1f} mm,"
          f" turn {np.degrees(yaw(T_true[-1]) - yaw(T_true[0])):.1f} deg; seeds 0..{args.seeds - 1}")
    print(f"{'variant':<34} {'final err mm':>12} {'(min..max)':>13} {'err/travel':>10} {'|yaw err| deg':>13}"
          f" {'E_av':>6} {'E_f':>6}")
    for text in variants:
        config = base.replace(**parse_variant(text, base))
        rows = [final_errors(PhysicsPredictor(config=config).predict(trial, rng=np.random.default_rng(seed)).T_world_object,
                             T_true, trial.mesh) for seed in range(args.seeds)]
        e = np.array([r["error"] for r in rows]) * 1e3
        print(f"{text or 'shipped constants':<34} {e.mean():>12.1f} {f'({e.min():.1f}..{e.max():.1f})':>13}"
              f" {np.mean([r['ratio'] for r in rows]):>10.2f} {np.degrees(np.mean([abs(r['yaw_error']) for r in rows])):>13.1f}"
              f" {np.mean([r['E_av'] for r in rows]):>6.3f} {np.mean([r['E_f'] for r in rows]):>6.3f}")


if __name__ == "__main__":
    main()
