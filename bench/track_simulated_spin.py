"""Tracking accuracy with a standing symmetric object's spin simulated in a world of one's choice (diagnostic).

    python bench/track_simulated_spin.py SET... --world virtual:com-of-real [--particles 200] [--seed 0] [--jobs 2]

The silhouette cannot show a cylinder's spin about its axis. While the object stands and the finger
touches it, the shipped tracker takes that spin from one step of a pybullet simulation in the virtual
world with the centre of mass calibrated in configs/tracking.yaml (tracker/simulated_spin.py), and from
quasi-static mechanics otherwise (tracker/quasi_static.py). This runs the same tracker with the step
simulated in ``--world`` instead (see sim/step.py for the ``:com-on-axis``, ``:com-of-OTHER`` and
``:com-OBJECT=X,Y,Z`` variants). With ``virtual:com-of-real`` it is an oracle: the virtual world's wrong
friction and masses, but the real objects' hidden centres of mass — what a perfectly calibrated centre
of mass would give, not something the tracker can do. Printed per set as in bench/track_accuracy.py,
plus the spin error at the last frame of the trials that stay upright.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

LOST = 0.02  # metres


def track_one(path: str, world_spec: str, particles: int, seed: int) -> dict:
    from predictors.metrics import errors_and_ranges, metric_points
    from predictors.formats.trial import load_trial
    from sim.step import StepSimulator, world_from_spec
    from tracker.spin.quasi_static import QuasiStaticSpin
    from tracker.spin.simulated import SimulatedSpin
    from tracker.spin.symmetry import spin_between, with_spin_of
    from tracker.tracking import motion_model, track_trial

    trial = load_trial(path)
    rng = np.random.default_rng(seed)
    motion = motion_model("physics", trial.mesh, trial.finger, rng=rng)
    if not isinstance(motion.spin, QuasiStaticSpin):
        raise SystemExit(f"{path}: not a symmetric object with the quasi-static spin")
    # the shipped tracker's simulated spin (tracker/simulated_spin.py), in the world asked for
    motion.spin = SimulatedSpin(trial.mesh, motion.spin, StepSimulator(world_from_spec(world_spec), trial),
                                trial.T_world_finger, trial.joints)
    result = track_trial(trial, motion, n_particles=particles, rng=rng)
    motion.spin.close()
    T_true, T = trial.ground_truth(), result.T_world_object
    points = metric_points(trial.mesh)
    E, _ = errors_and_ranges(T, T_true, points)
    axis, centre = motion.spin.axis, motion.spin.p_object_centre
    E_seen, _ = errors_and_ranges(with_spin_of(T, T_true, axis, centre), T_true, points)
    upright = bool(np.min(np.abs((T_true[:, :3, :3] @ axis)[:, 2])) > np.cos(np.radians(10.0)))
    final_twist = abs(float(spin_between(T[-1:], T_true[-1:], axis)[0])) if upright else None
    return {"E": E, "E_seen": E_seen, "final_twist": final_twist}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sets", nargs="+")
    parser.add_argument("--world", required=True, help="e.g. virtual:com-of-real (an oracle)")
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    from predictors.errors import BadInput
    from predictors.formats.trial import trial_dirs
    from sim.step import world_from_spec
    from pushtrack.progress import collect

    try:
        world_from_spec(args.world)
        sets = {s: [str(p) for p in trial_dirs(s)] for s in args.sets}
    except (ValueError, BadInput) as exc:
        print(f"track_simulated_spin: {exc}", file=sys.stderr)
        return 2
    print(f"standing spin simulated in {args.world}; particles={args.particles} seed={args.seed}")
    print(f"{'set':<28} {'trials':>6} {'mean E_t (mm)':>14} {'worst E_t (mm)':>15} {'never lost':>11}"
          f" {'upright: final spin error (rad)':>32}")
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for s, paths in sets.items():
            results = collect(pool.map(track_one, paths, [args.world] * len(paths), [args.particles] * len(paths),
                                       [args.seed] * len(paths)), len(paths), f"track {Path(s).name}")
            E, seen = np.stack([r["E"] for r in results]), np.stack([r["E_seen"] for r in results])
            twists = [r["final_twist"] for r in results if r["final_twist"] is not None]
            print(f"{Path(s).name:<28} {len(results):>6} {E.mean() * 1000:>14.2f} {E.max() * 1000:>15.1f}"
                  f" {int(np.sum(E.max(axis=1) < LOST)):>5}/{len(results):<5}"
                  f" {np.mean(twists) if twists else float('nan'):>12.3f} ({len(twists)} trials)"
                  + _lost(paths, E), flush=True)
            print(f"{'  spin from the truth':<28} {len(results):>6} {seen.mean() * 1000:>14.2f}"
                  f" {seen.max() * 1000:>15.1f} {int(np.sum(seen.max(axis=1) < LOST)):>5}/{len(results):<5}"
                  + _lost(paths, seen), flush=True)
    return 0


def _lost(paths: list[str], E: np.ndarray) -> str:
    """The lost trials and their worst frames, as bench/track_accuracy.py lists them."""
    lost = [f"{Path(p).name}:{e.max() * 1000:.0f}" for p, e in zip(paths, E) if e.max() >= LOST]
    return f"  lost: {' '.join(lost)}" if lost else ""


if __name__ == "__main__":
    sys.exit(main())
