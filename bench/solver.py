"""The minimum of eq. 12 per step: the deterministic solver against differential evolution, on the same states.

Usage:  python bench/solver.py [--trials 3] [--objects box,cylinder,polyflap,tallbox] [--seed 11] [--every 5]
                               [--population 64] [--generations 100]

Records the trials (real world, no video), rolls the local solver's most likely trajectory out, and at every
``--every``-th step where a particle can reach the finger minimises that step's energy again three ways, on
the same state and particles: the local solver (configs/predictors/physics.yaml), the DE at the shipped
budget (population 24, 20 generations) and the DE at a large one (``--population`` x ``--generations``, two
polishing rounds, no early stop). Prints, per object, how often the local minimum is as low as each DE's
(within 1e-6), the mean and the worst E_local - E_DE, and the CPU milliseconds per step of each.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--objects", default="box,cylinder,polyflap,tallbox")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--every", type=int, default=5)
    parser.add_argument("--population", type=int, default=64)
    parser.add_argument("--generations", type=int, default=100)
    args = parser.parse_args()

    from predictors.formats.trial import load_trial
    from predictors.physics import PhysicsExpert, load_physics_config
    from predictors.physics.solver import LocalSolver
    from predictors.rollout import rollout_most_likely
    from sim.objects import load_object
    from sim.record import record_set
    from sim.scene import load_scene_config
    from sim.worlds import load_world

    config = load_physics_config()
    budgets = {"de": config.replace(solver="de"),
               "de_large": config.replace(solver="de", de=dataclasses.replace(
                   config.de, population=args.population, generations=args.generations, polish=2, tol=0.0))}
    print(f"{args.trials} real-world trials per object (seed {args.seed}), every {args.every}th step the finger can"
          f" reach; E_local - E_DE (energy units; kT = {config.kT})")
    print(f"{'object':<10} {'states':>6} {'<= DE':>6} {'mean':>10} {'worst':>10} {'<= large':>8} {'mean':>10}"
          f" {'worst':>10}   ms/step local / DE / large")
    with tempfile.TemporaryDirectory(prefix="pushtrack-bench-") as tmp:
        for name in args.objects.split(","):
            paths = record_set(f"{tmp}/{name}", load_object(name), load_world("real"), load_scene_config(),
                               trials=args.trials, seed=args.seed, video=False)
            diffs: dict[str, list[float]] = {key: [] for key in budgets}
            cpu = {key: 0.0 for key in ("local", *budgets)}
            states = 0
            for i, path in enumerate(paths):
                trial = load_trial(path)
                expert = PhysicsExpert(trial.mesh, trial.finger, config=config)
                T, qs = rollout_most_likely(expert, trial.T_world_object_initial, trial.T_world_finger, rng=None)
                solver = LocalSolver(expert)
                others = {key: PhysicsExpert(trial.mesh, trial.finger, config=c,
                                             p_object_particles=expert.p_object_particles)
                          for key, c in budgets.items()}
                for t in range(1, len(qs), args.every):
                    F, F_next = trial.T_world_finger[t], trial.T_world_finger[t + 1]
                    half = expert.search_window(F, F_next)
                    reach = np.linalg.norm(np.abs(qs[t - 1][:3]) + half[:3]) + np.linalg.norm(
                        np.abs(qs[t - 1][3:]) + half[3:]) * expert.radius
                    if not len(expert.relevant_particles(T[t], F_next, reach=float(reach))[1]):
                        continue
                    states += 1

                    def energy(q: np.ndarray) -> float:
                        return float(expert.energy(T[t], T[t - 1], F_next, q[None], T_world_finger=F)[0])

                    start = time.process_time()
                    q = solver.minimise(T[t], T[t - 1], F_next, q_start=qs[t - 1], T_world_finger=F)[0]
                    cpu["local"] += time.process_time() - start
                    E = energy(q)
                    for key, other in others.items():
                        start = time.process_time()
                        q_de = other.most_likely_motion(T[t], T[t - 1], F_next, q_start=qs[t - 1], T_world_finger=F,
                                                        rng=np.random.default_rng([args.seed, i, t]))
                        cpu[key] += time.process_time() - start
                        diffs[key].append(E - energy(q_de))
            d, big = np.array(diffs["de"]), np.array(diffs["de_large"])
            ms = " / ".join(f"{1e3 * cpu[key] / max(states, 1):.2f}" for key in ("local", "de", "de_large"))
            print(f"{name:<10} {states:>6} {np.mean(d <= 1e-6):>6.2f} {d.mean():>10.2e} {d.max():>10.2e}"
                  f" {np.mean(big <= 1e-6):>8.2f} {big.mean():>10.2e} {big.max():>10.2e}   {ms}")


if __name__ == "__main__":
    main()
