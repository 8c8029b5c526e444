"""How well each spin model explains the real world's spin of pushed upright symmetric objects.

    python bench/spin_models.py SET... [--seed 0] [--finger-mu MU]

The silhouette cannot show a cylinder's spin about its axis, so the tracker takes it from a model
(tracker/quasi_static.py, tracker/symmetry.py). Here every model is given the *true* poses of each step
in which the object stands upright (axis within 2° of the vertical at both ends of the step), moves at
least 0.2 mm, and touches the finger; it returns the spin it would give the step, and the spins are summed
over the trial. Printed per model: the per-step RMS error and the mean and worst error of the summed spin
per trial (radians), and how many trials end more than 0.6 rad off (about 14 mm of E_t on our cylinder).
The models, all the tracker's own classes:

- ``tracker``: the tracker's, as configs/tracking.yaml sets it (``spin_limits``);
- ``friction cone``: rolls on the finger when the push fits its friction cone, else zero table moment
  about the contact (pressure shifted by the push); ``mean of the limits``: the mean of those two spins;
- ``rolling``: always rolls on the finger; ``moment``: always the zero-moment spin (shifted pressure);
  ``moment, even pressure``: the same with the pressure spread evenly round the rim;
- ``expert``: the Boltzmann expert's most likely spin given the rest of the step (``spin_model: energy``);
- ``none``: no spin.

With ``--simulate WORLD`` (``real``, ``virtual`` or a profile's path) a row ``pybullet WORLD`` is added: one
step of a rigid-body simulation in that world, started at the true pose and velocity with the arm
following its recorded joints, and its spin taken. A diagnostic, not a tracker model: with the real world's
own (hidden) parameters it shows how much of the spin a model *could* get from the pose and the finger
alone; ``WORLD:com-on-axis`` does the same with the centre of mass moved to the geometric centre, and
``WORLD:com-of-OTHER`` with OTHER's centres of mass (``virtual:com-of-real``: the mis-tuned world, but
the real objects' centres of mass).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sets", nargs="+")
    parser.add_argument("--seed", type=int, default=0, help="draws the expert's points")
    parser.add_argument("--finger-mu", type=float, default=None, help="instead of configs/tracking.yaml's finger_mu")
    parser.add_argument("--simulate", nargs="*", default=[], metavar="WORLD",
                        help="add one-step pybullet simulations in these worlds (diagnostic)")
    args = parser.parse_args()

    from predictors.errors import BadInput
    from predictors.se3 import turn_about_vertical
    from predictors.formats.trial import load_trial, trial_dirs
    from sim.step import StepSimulator, world_from_spec
    from tracker.settings import load_motion_settings
    from tracker.spin.quasi_static import QuasiStaticSpin
    from tracker.spin.symmetry import spin_transforms
    from tracker.tracking import motion_model

    settings = load_motion_settings()
    if args.finger_mu is not None:
        settings = dataclasses.replace(settings, finger_mu=args.finger_mu)
    try:
        for w in args.simulate:
            world_from_spec(w)
    except (ValueError, BadInput) as exc:
        print(f"spin_models: --simulate: {exc}", file=sys.stderr)
        return 2
    simulated = [f"pybullet {w}" for w in args.simulate]
    names = ["tracker", "friction cone", "mean of the limits", "rolling", "moment", "moment, even pressure", "expert",
             "none", *simulated]
    step_errors: dict[str, list[float]] = {k: [] for k in names}
    trial_errors: dict[str, list[float]] = {k: [] for k in names}
    for s in args.sets:
        for path in trial_dirs(s):
            trial = load_trial(path)
            model = motion_model("physics", trial.mesh, trial.finger, rng=np.random.default_rng(args.seed),
                                 settings=settings)
            final = model.spin
            if not isinstance(final, QuasiStaticSpin):
                print(f"{path}: not a symmetric object with the quasi-static spin; skipped", file=sys.stderr)
                continue

            def variant(**changes) -> QuasiStaticSpin:
                kw = dict(mu=final.mu, finger_mu=final.finger_mu, limits="cone", contact_gap=final.contact_gap)
                kw.update(changes)
                return QuasiStaticSpin(trial.mesh, final.axis, final.p_object_centre, final.contact, final.fallback, **kw)

            spins = {"tracker": final, "friction cone": variant(), "mean of the limits": variant(limits="mean"),
                     "rolling": variant(finger_mu=np.inf), "moment": variant(finger_mu=-1.0),
                     "moment, even pressure": variant(finger_mu=-1.0, mu=0.0), "expert": final.fallback}
            T, Tf = trial.ground_truth(), trial.T_world_finger
            simulators = {f"pybullet {w}": StepSimulator(world_from_spec(w), trial) for w in args.simulate}
            total = {k: 0.0 for k in names}
            used = 0
            for t in range(1, len(T) - 1):
                up = T[t:t + 2, :3, :3] @ final.axis
                moved = np.linalg.norm(T[t + 1, :2, 3] - T[t, :2, 3])
                if np.min(np.abs(up[:, 2])) < np.cos(np.radians(2.0)) or moved < 2e-4:
                    continue
                depth, _, _ = final.contact.contact(T[t], Tf[t])
                if float(depth) < -final.contact_gap:
                    continue
                used += 1
                true = float(turn_about_vertical(T[t + 1, :3, :3] @ T[t, :3, :3].T))
                for name in names:
                    if name == "none":
                        predicted = 0.0
                    elif name in simulators:
                        T_next = simulators[name].step(T[t - 1], T[t], trial.joints[t], trial.joints[t + 1])
                        predicted = float(turn_about_vertical(T_next[:3, :3] @ T[t, :3, :3].T))
                    else:
                        # the spin the model would give the true pose: the truth's plus the model's turn
                        turn = spins[name].most_likely_spin(T[t + 1], T[t], T[t - 1], Tf[t], Tf[t + 1])
                        T_turned = T[t + 1] @ spin_transforms(final.axis, final.p_object_centre, np.array([turn]))[0]
                        predicted = float(turn_about_vertical(T_turned[:3, :3] @ T[t, :3, :3].T))
                    step_errors[name].append(predicted - true)
                    total[name] += predicted - true
            for simulator in simulators.values():
                simulator.close()
            if used:
                for name in names:
                    trial_errors[name].append(abs(total[name]))
    n = len(trial_errors["none"])
    print(f"{n} trials, {len(step_errors['none'])} upright steps in contact")
    print(f"{'model':<24} {'step RMS (rad)':>15} {'trial mean |sum| (rad)':>23} {'worst':>7} {'> 0.6 rad':>10}")
    for name in names:
        e, a = np.asarray(step_errors[name]), np.asarray(trial_errors[name])
        print(f"{name:<24} {np.sqrt(np.mean(e ** 2)):>15.4f} {a.mean():>23.3f} {a.max():>7.2f} {int(np.sum(a > 0.6)):>6}/{n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
