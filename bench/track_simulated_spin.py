"""Tracking accuracy with a standing symmetric object's spin taken from a one-step simulation (diagnostic).

    python bench/track_simulated_spin.py SET... --world virtual:com-of-real [--particles 200] [--seed 0] [--jobs 2]

The silhouette cannot show a cylinder's spin about its axis; the tracker takes it from quasi-static
mechanics (tracker/quasi_static.py). Here, while the object stands and the finger touches it, the spin of
each step comes instead from one step of a pybullet simulation in ``--world`` (see sim/step.py for the
``:com-on-axis`` and ``:com-of-OTHER`` variants), started at the filter's estimate — levelled, set on the
table and moved to just touch the finger, since the estimate is off by millimetres — with the arm
following its recorded joints. With ``virtual:com-of-real`` this is an oracle: the virtual world's wrong
friction and masses, but the real objects' (hidden) centres of mass. It shows what the tracks would gain
from a known centre of mass, not something the tracker can do. Printed per set as in
bench/track_accuracy.py, plus the spin error at the last frame of the trials that stay upright.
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
    from predictors.se3 import transform_from_rotation_translation, turn_about_vertical
    from predictors.trial import load_trial
    from sim.step import StepSimulator, world_from_spec
    from tracker.quasi_static import QuasiStaticSpin
    from tracker.symmetry import spin_between, with_spin_of
    from tracker.tracking import motion_model, track
    from tracker.video import read_video

    class SimulatedSpin(QuasiStaticSpin):
        """QuasiStaticSpin with the standing spin from a simulated step."""

        def __init__(self, mesh, base: QuasiStaticSpin, simulator: StepSimulator, joints: np.ndarray) -> None:
            super().__init__(mesh, base.axis, base.p_object_centre, base.contact, base.fallback, mu=base.mu,
                             finger_mu=base.finger_mu, contact_gap=base.contact_gap)
            self.simulator, self.joints, self.t = simulator, joints, 0
            self._prev2 = None

        def most_likely_spin(self, T, T_prev, T_prev2, T_finger_prev, T_finger):
            self._prev2, self.t = T_prev2, self.t + 1  # called once per filter step
            return super().most_likely_spin(T, T_prev, T_prev2, T_finger_prev, T_finger)

        def _standing_spin(self, T_prev, T_world_finger_prev, T_world_finger, p_world_axis_prev, d, omega_now):
            depth, _, n_object = self.contact.contact(T_prev, T_world_finger_prev)
            if float(depth) < -self.contact_gap:
                return None
            self.steps["rolls on the finger"] += 1
            starts = []
            for T in (self._prev2, T_prev):  # levelled about the axis point, its turn about the vertical kept
                yaw = float(turn_about_vertical(T[:3, :3]))
                R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
                p_world_axis = T[:3, :3] @ self.p_object_centre + T[:3, 3]
                starts.append(transform_from_rotation_translation(R, p_world_axis - R @ self.p_object_centre))
            shift = np.zeros(3)
            shift[2] = -float((self.p_object_vertices @ starts[1][:3, :3].T + starts[1][:3, 3])[:, 2].min())
            n_world = (T_prev[:3, :3] @ n_object)[:2]
            if np.linalg.norm(n_world) > 1e-9:  # just touching the finger
                shift[:2] = -float(depth) * n_world / np.linalg.norm(n_world)
            for L in starts:
                L[:3, 3] += shift
            T_next = self.simulator.step(starts[0], starts[1], self.joints[self.t - 1], self.joints[self.t])
            return float(turn_about_vertical(T_next[:3, :3] @ starts[1][:3, :3].T))

    trial = load_trial(path)
    frames = read_video(trial.video, n_frames=len(trial.t), width=trial.camera.width, height=trial.camera.height)
    rng = np.random.default_rng(seed)
    motion = motion_model("physics", trial.mesh, trial.finger, rng=rng)
    if not isinstance(motion.spin, QuasiStaticSpin):
        raise SystemExit(f"{path}: not a symmetric object with the quasi-static spin")
    simulator = StepSimulator(world_from_spec(world_spec), trial)
    motion.spin = SimulatedSpin(trial.mesh, motion.spin, simulator, trial.joints)
    result = track(frames, camera=trial.camera, mesh=trial.mesh, finger=trial.finger,
                   T_world_finger=trial.T_world_finger, T_world_object_initial=trial.T_world_object_initial,
                   color=np.asarray(trial.meta["object"]["color"]), motion=motion, n_particles=particles, rng=rng,
                   joints=trial.joints, base_xyz=trial.meta["arm"]["base_xyz"])
    simulator.close()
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
    from predictors.trial import trial_dirs
    from sim.step import world_from_spec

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
            results = []
            for r in pool.map(track_one, paths, [args.world] * len(paths), [args.particles] * len(paths),
                              [args.seed] * len(paths)):
                results.append(r)
                print(f"{Path(s).name}: {len(results)}/{len(paths)} tracked", file=sys.stderr, flush=True)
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
