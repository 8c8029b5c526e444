"""One-step diagnosis of the learned experts (docs/poe.md, "Diagnosis"), and their open-loop E_av.

    python bench/experts.py --data DIR [--object box] [--record-seed 600] [--sizes 20,40,100,300] [--test 10]
        [--every 5] [--rollout-size 40 | --no-rollout] [--samples 2048] [--seed 0] [--jobs N] [--set KEY=VALUE ...]
        [--json OUT.json]

DIR holds real-world trials (recorded there without video with ``--record-seed`` when it holds too few); the
last ``--test`` of them are held out, and each training-set size N trains the experts on the first N. Every
``--every``-th step of the held-out trials is judged alone: the true poses at t (and t − 1) are the
conditioning, so an expert's error there is its own, not what an open-loop rollout accumulated. For each of

    global, local, environment   one learned expert alone (the environment's factors at exponent 1)
    product                      their product (eq. 11, the environment's factors at environment_weight)
    boltzmann                    the Boltzmann expert, −E/(kT · temperature) (eq. 18, as it enters eq. 20)
    product+boltzmann            eq. 20: the Boltzmann expert × local × environment

it prints the mean log-likelihood of the true motion (nats, w.r.t. Lebesgue measure on translation and the
Haar probability measure on rotation; unnormalised densities are normalised by importance sampling, and
the learned experts' own normalisers, which should be 1, are printed as a check), and the error of the most
likely motion — found as the rollout finds it (predictors.poe.predictor.maximise, warm-started at the true
previous motion) — as the centroid's translation error, the rotation error and the one-step E_t (eq. 21:
mean displacement of the metric points from their true next positions). Zero motion and the previous
motion repeated are the baselines. Steps are split into moving (the object moved, as the environment
expert's training counts it) and resting ones. Then, at ``--rollout-size``, every configuration (and the
``physics`` predictor of Fig. 9) predicts the held-out trials open loop: E_av and E_f (eq. 23, 24).
``--set KEY=VALUE`` overrides configs/predictors/poe.yaml (values in YAML), for the ablation.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import yaml

CONFIGS = ("global", "local", "environment", "product", "boltzmann", "product+boltzmann")
LEARNED = ("global", "local", "environment", "product", "product+boltzmann")
ROLLOUT = CONFIGS + ("physics",)
SCALES = ((3e-4, 0.005), (1e-3, 0.02), (3e-3, 0.06))  # (m, rad): the importance proposal's components


def _settings_for(settings, name: str):
    """The settings that make a PoEPredictor score one configuration."""
    if name in ("global", "local"):
        return settings.replace(experts=(name,))
    if name == "environment":
        return settings.replace(experts=("environment",), environment_weight=1.0)
    if name == "boltzmann":
        return settings.replace(experts=())
    if name == "product+boltzmann":
        return settings.replace(experts=tuple(e for e in settings.experts if e != "global"))
    return settings


def _log_haar(r: np.ndarray) -> np.ndarray:
    """log density of the Haar probability measure on SO(3) in rotation-vector coordinates, array, shape (...)."""
    theta = np.linalg.norm(r, axis=-1)
    small = theta < 1e-4
    value = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(theta)) / np.maximum(theta, 1e-300) ** 2)
    return np.log(value) - 2.0 * math.log(2.0 * math.pi)


TEMPERATURES = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)  # the Boltzmann factor's temperature, judged by likelihood


def _importance_samples(centres: np.ndarray, *, samples: int, rng: np.random.Generator
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Draws q from Gaussians about ``centres`` at the SCALES, and log(Haar density / proposal density) of each:
    log ∫ exp(f) dt dHaar ≈ logsumexp(f(q) + that) − log ``samples``."""
    sig = np.array([[s_t] * 3 + [s_r] * 3 for s_t, s_r in SCALES])  # (C, 6)
    comp_centre = np.repeat(centres, len(SCALES), axis=0)
    comp_sigma = np.tile(sig, (len(centres), 1))
    k = rng.integers(0, len(comp_centre), size=samples)
    q = comp_centre[k] + rng.normal(size=(samples, 6)) * comp_sigma[k]
    q = q[np.linalg.norm(q[:, 3:], axis=1) < math.pi]
    z = (q[:, None, :] - comp_centre[None]) / comp_sigma[None]
    log_g = (-0.5 * (z**2).sum(-1) - np.log(comp_sigma).sum(-1)[None] - 3.0 * math.log(2.0 * math.pi))
    m = log_g.max(axis=1, keepdims=True)
    log_g = (m[:, 0] + np.log(np.exp(log_g - m).sum(axis=1))) - math.log(len(comp_centre))
    return q, _log_haar(q[:, 3:]) - log_g


def _log_mean_exp(w: np.ndarray, samples: int) -> float:
    wm = w.max()
    return float(wm + math.log(np.exp(w - wm).sum() / samples))


def one_step(trial_data, model, settings, names: tuple[str, ...], entropy: tuple[int, ...], every: int,
             samples: int) -> dict:
    """A piece: judge the configurations ``names`` on every ``every``-th step of one held-out trial."""
    from scipy.spatial.transform import Rotation

    from predictors.formats.trial import load_trial
    from predictors.metrics import metric_points
    from predictors.physics import PhysicsExpert, load_physics_config
    from predictors.poe import PoEPredictor
    from predictors.poe.predictor import StepExperts
    from predictors.se3 import (apply_motion_about_centre, inertial_motion_from_poses, invert_transform, motion_from_poses,
                                rotation_angle)
    from predictors.sweep import unpacked

    with unpacked(trial_data) as path:
        trial = load_trial(path)
        truth = trial.ground_truth()
    rng = np.random.default_rng(list(entropy))
    physics = PhysicsExpert(trial.mesh, trial.finger, rng=rng, n_particles=settings.n_particles,
                            config=load_physics_config().replace(finger_margin=settings.physics_finger_margin))
    c_obj = physics.p_object_centroid
    points = metric_points(trial.mesh)
    Tf = trial.T_world_finger
    predictors = {name: PoEPredictor(model, settings=_settings_for(settings, name)) if model is not None
                  else None for name in names}
    T_object_patch = PoEPredictor(model, settings=settings).patches(trial.mesh) if model is not None else \
        np.zeros((0, 4, 4))
    q_true_all = motion_from_poses(truth[:-1], truth[1:], c_obj)
    T_in = inertial_motion_from_poses(truth[:-1], truth[1:])
    moving_all = (np.linalg.norm(truth[1:, :3, 3] - truth[:-1, :3, 3], axis=1) + 0.1 * rotation_angle(T_in)) > 2e-4
    steps = list(range(1, len(truth) - 1, every))
    out = {name: {k: [] for k in ("ll", "log_z", "err_t", "err_r", "E1")} for name in names}
    base = {k: {m: [] for m in ("err_t", "err_r", "E1")} for k in ("zero", "previous", "physics")}

    def errors(T, q_hat, q_true, T_next):
        R_err = Rotation.from_rotvec(q_hat[3:]).inv() * Rotation.from_rotvec(q_true[3:])
        T_hat = apply_motion_about_centre(T, q_hat, c_obj)
        p_hat, p_true = points @ T_hat[:3, :3].T + T_hat[:3, 3], points @ T_next[:3, :3].T + T_next[:3, 3]
        return (1e3 * float(np.linalg.norm(q_hat[:3] - q_true[:3])), math.degrees(float(R_err.magnitude())),
                1e3 * float(np.linalg.norm(p_hat - p_true, axis=1).mean()))

    for t in steps:
        T, T_prev, T_next = truth[t], truth[t - 1], truth[t + 1]
        q_true, q_prev = q_true_all[t], q_true_all[t - 1]
        c = T[:3, :3] @ c_obj + T[:3, 3]
        q_phys = physics.most_likely_motion(T, T_prev, Tf[t + 1], rng=rng, q_start=q_prev, T_world_finger=Tf[t])
        for key, q_b in (("zero", np.zeros(6)), ("previous", q_prev), ("physics", q_phys)):
            for m, v in zip(("err_t", "err_r", "E1"), errors(T, q_b, q_true, T_next)):
                base[key][m].append(v)
        for name in names:
            with_b = name in ("boltzmann", "product+boltzmann")
            predictor = predictors[name]
            step = None
            if predictor is not None:
                step = predictor.experts_at(T, Tf[t, :3, 3], Tf[t + 1, :3, 3], mesh=trial.mesh, finger=trial.finger,
                                            T_object_patch=T_object_patch, T_in_prev=T @ invert_transform(T_prev))

            if step is None:
                step = StepExperts(np.zeros((0, 4, 4)), [])
            judge = predictor if predictor is not None else PoEPredictor(model, settings=settings)
            kwargs = dict(physics=physics if with_b else None, T_world_object=T, T_world_object_prev=T_prev,
                          T_world_finger=Tf[t], T_world_finger_next=Tf[t + 1])
            f = judge.objective(step, c, **kwargs)
            if not step.slots and not with_b:  # e.g. no patch touches the ground: the expert has no opinion here
                for k in out[name]:
                    out[name][k].append(np.nan)
                continue
            seeds = judge._seeds(step, c)
            X, fx = judge.search(step, c, q_prev=q_prev, rng=rng, **kwargs)
            q_hat = X[int(np.argmax(fx))]
            centres = np.vstack([q_true, q_hat, np.zeros(6), q_prev, seeds])
            if step is not None:
                for slot in range(1, len(step.slots)):
                    centres = np.vstack([centres, _slot_seeds(predictor, step, slot, c)])
            q_is, log_ratio = _importance_samples(centres, samples=samples, rng=rng)
            if with_b:  # the learned part and the energy apart, for the likelihood against the temperature
                learned = step.log_density(np.vstack([q_true[None], q_is]), c) if step is not None \
                    else np.zeros(len(q_is) + 1)
                energy = physics.log_density(T, T_prev, Tf[t + 1], np.vstack([q_true[None], q_is]),
                                             T_world_finger=Tf[t] if judge.settings.finger_friction else None)
                out[name].setdefault("ll_temperature", []).append(
                    [float(learned[0] + energy[0] / tau) - _log_mean_exp(learned[1:] + energy[1:] / tau + log_ratio, samples)
                     for tau in TEMPERATURES])
                log_z = _log_mean_exp(learned[1:] + energy[1:] / settings.temperature + log_ratio, samples)
                f_true = float(learned[0] + energy[0] / settings.temperature)
            else:
                log_z = _log_mean_exp(f(q_is) + log_ratio, samples)
                f_true = float(f(q_true[None])[0])
            out[name]["ll"].append(f_true - log_z)
            out[name]["log_z"].append(log_z)
            for m, v in zip(("err_t", "err_r", "E1"), errors(T, q_hat, q_true, T_next)):
                out[name][m].append(v)
    moving = moving_all[steps]
    true_step = {"t_mm": [1e3 * float(np.linalg.norm(q_true_all[t, :3])) for t in steps],
                 "r_deg": [math.degrees(float(np.linalg.norm(q_true_all[t, 3:]))) for t in steps]}
    return {"trial": trial.name, "moving": moving.tolist(), "configs": out, "baselines": base, "true": true_step}


def _slot_seeds(predictor, step, slot: int, c: np.ndarray) -> np.ndarray:
    """The heaviest neighbours' motions of another slot than the first, as candidates (proposal centres)."""
    from predictors.poe.predictor import StepExperts

    kde, index, log_w, cols = step.slots[slot]
    previous = None if step.previous is None else (step.previous[0][cols], step.previous[1][cols])
    sub = StepExperts(step.frames[cols], [(kde, index, log_w, slice(0, cols.stop - cols.start))], previous=previous)
    return predictor._seeds(sub, c)


def rollout(trial_data, predictor, entropy: tuple[int, ...]) -> dict:
    """A piece: one open-loop prediction of a held-out trial, scored (eq. 23, 24)."""
    from predictors.formats.trial import load_trial
    from predictors.metrics import metric_points, score_trial
    from predictors.sweep import unpacked

    with unpacked(trial_data) as path:
        trial = load_trial(path)
        truth = trial.ground_truth()
    start = time.process_time()
    T = predictor.predict(trial, rng=np.random.default_rng(list(entropy))).T_world_object
    cpu = time.process_time() - start
    s = score_trial(T, truth, metric_points(trial.mesh))
    return {"trial": trial.name, "E_av": s.E_av, "E_f": s.E_f, "cpu": cpu,
            "penetration_mm": _finger_penetration(trial, T), "true_penetration_mm": _finger_penetration(trial, truth)}


def _finger_penetration(trial, T_world_object: np.ndarray) -> float:
    """How deep the fingertip sphere sinks into the object along a trajectory: the mean over the steps of
    max(0, radius − its centre's signed distance outside the mesh), in mm (the contact experts know
    non-penetration only from their data; the Boltzmann expert enforces it)."""
    import trimesh

    from predictors.poe.model import contact_radius
    from predictors.se3 import invert_transform

    T_object_world = invert_transform(T_world_object)
    p = np.einsum("nij,nj->ni", T_object_world[:, :3, :3], trial.T_world_finger[:, :3, 3]) + T_object_world[:, :3, 3]
    inside = trimesh.proximity.signed_distance(trial.mesh, p)  # positive inside
    depth = np.maximum(0.0, contact_radius(trial.finger) + inside)
    return 1e3 * float(depth.mean())


def features(trial_data, settings):
    from predictors.formats.trial import load_trial
    from predictors.poe import trial_training_data
    from predictors.sweep import unpacked

    with unpacked(trial_data) as path:
        trial = load_trial(path)
        trial.ground_truth()
        return trial_training_data(trial, settings)


def fit(trials, data, settings, entropy: tuple[int, ...]):
    from predictors.formats.trial import load_trial
    from predictors.poe import train
    from predictors.sweep import unpacked

    loaded = []
    for t in trials:
        with unpacked(t) as path:
            loaded.append(load_trial(path))
    return train(loaded, rng=np.random.default_rng(list(entropy)), settings=settings, data=data)


def _mean(values) -> float:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else float("nan")


def summarise(results: list[dict], names: tuple[str, ...], moving: bool) -> dict:
    """Means over the steps of all held-out trials (moving or resting ones)."""
    rows = {}
    for name in names:
        pick = lambda k: [v for r in results for v, m in zip(r["configs"][name][k], r["moving"]) if m == moving]  # noqa: E731
        rows[name] = {k: _mean(pick(k)) for k in ("ll", "log_z", "err_t", "err_r", "E1")}
        rows[name]["n"] = int(np.isfinite(np.asarray(pick("ll"), dtype=float)).sum())
    for key in ("zero", "previous", "physics"):
        pick = lambda k: [v for r in results for v, m in zip(r["baselines"][key][k], r["moving"]) if m == moving]  # noqa: E731
        rows[{"zero": "zero motion", "previous": "previous motion", "physics": "physics (its solver)"}[key]] = {"ll": float("nan"), "log_z": float("nan"),
                                 **{k: _mean(pick(k)) for k in ("err_t", "err_r", "E1")},
                                 "n": len(pick("E1"))}
    return rows


def print_one_step(title: str, rows: dict) -> None:
    print(f"\n{title}\n")
    print("| expert | steps | log-lik [nats] | log Z | transl. err [mm] | rot. err [deg] | one-step E_t [mm] |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name, r in rows.items():
        fmt = lambda x, d=2: "—" if not math.isfinite(x) else f"{x:.{d}f}"  # noqa: E731
        print(f"| {name} | {r['n']} | {fmt(r['ll'])} | {fmt(r['log_z'])} | {fmt(r['err_t'], 3)} | "
              f"{fmt(r['err_r'], 3)} | {fmt(r['E1'], 3)} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="a set of real trials (recorded there when too few)")
    parser.add_argument("--object", default="box")
    parser.add_argument("--record-seed", type=int, default=600)
    parser.add_argument("--sizes", default="20,40,100,300")
    parser.add_argument("--test", type=int, default=10)
    parser.add_argument("--every", type=int, default=5, help="judge every this-many-th step of a held-out trial")
    parser.add_argument("--rollout-size", type=int, default=40)
    parser.add_argument("--no-rollout", action="store_true")
    parser.add_argument("--no-one-step", action="store_true")
    parser.add_argument("--samples", type=int, default=2048, help="importance samples per normaliser")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=None)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a configs/predictors/poe.yaml setting (YAML value)")
    parser.add_argument("--configs", default=",".join(ROLLOUT),
                        help="the configurations to judge, of " + ", ".join(ROLLOUT) + " (physics: open loop only)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    chosen = tuple(c for c in ROLLOUT if c in args.configs.split(","))
    if args.no_one_step:
        sizes = [args.rollout_size]

    from predictors.formats.trial import trial_dirs
    from predictors.poe import PoEPredictor, load_poe_settings
    from predictors.rollout import PhysicsPredictor
    from predictors.sweep import Piece, Sweep, pack_directory

    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = yaml.safe_load(value)
    settings = load_poe_settings(**overrides)
    data_dir = Path(args.data)
    need = max(sizes + [args.rollout_size]) + args.test
    with Sweep(jobs=args.jobs) as sweep:
        have = len(trial_dirs(data_dir)) if data_dir.is_dir() and any(data_dir.iterdir()) else 0
        if have < need:
            from sim.objects import load_object
            from sim.record import record_set
            from sim.scene import load_scene_config
            from sim.worlds import load_world

            record_set(data_dir, load_object(args.object), load_world("real"), load_scene_config(),
                       trials=need - have, seed=args.record_seed, video=False, first_index=have, sweep=sweep)
        paths = trial_dirs(data_dir)
        test_paths, pool = paths[-args.test:], paths[:-args.test]
        shared = sweep.share_each([pack_directory(p) for p in paths])
        test, train_pool = shared[-args.test:], shared[:-args.test]
        n_train = max(sizes + ([] if args.no_rollout else [args.rollout_size]))
        data = sweep.share_each(sweep.run([Piece(f"features {p.name}", features, (s, settings))
                                           for p, s in zip(pool[:n_train], train_pool[:n_train])]))
        fit_sizes = sorted(set(sizes + ([] if args.no_rollout else [args.rollout_size])))
        start = time.perf_counter()
        models = dict(zip(fit_sizes, sweep.run([Piece(f"train on {n}", fit, (train_pool[:n], data[:n], settings,
                                                                               (args.seed, n))) for n in fit_sizes])))
        print(f"{args.object}: trained on {fit_sizes} trials in {time.perf_counter() - start:.0f} s wall; "
              f"held out: {len(test_paths)} trials ({test_paths[0].name} … {test_paths[-1].name}), every "
              f"{args.every}th step; settings overrides: {overrides or 'none'}", flush=True)
        report = {"sizes": sizes, "settings": overrides, "one_step": {}, "rollout": None}
        learned = tuple(n for n in CONFIGS if n != "boltzmann" and n in chosen)
        judged = tuple(n for n in CONFIGS if n in chosen)
        pieces = [Piece(f"boltzmann {p.name}", one_step, (s, models[fit_sizes[0]], settings, ("boltzmann",),
                                                          (args.seed, 1, i), args.every, args.samples))
                  for i, (p, s) in enumerate(zip(test_paths, test)) if "boltzmann" in chosen]
        n_b = len(pieces)
        for n in sizes:
            model = sweep.share(models[n])
            pieces += [Piece(f"N={n} {p.name}", one_step, (s, model, settings, learned, (args.seed, 2, n, i),
                                                           args.every, args.samples))
                       for i, (p, s) in enumerate(zip(test_paths, test))]
        if not args.no_one_step:
            results = sweep.run(pieces)
            boltzmann = results[:n_b]
            for k, n in enumerate(sizes):
                part = results[n_b + len(test) * k: n_b + len(test) * (k + 1)]
                for r, b in zip(part, boltzmann):
                    r["configs"]["boltzmann"] = b["configs"]["boltzmann"]
                report["one_step"][n] = {"moving": summarise(part, judged, True),
                                         "resting": summarise(part, judged, False), "per_trial": part}
            first = results[n_b: n_b + len(test)]
            moving_t = [v for r in first for v, m in zip(r["true"]["t_mm"], r["moving"]) if m]
            moving_r = [v for r in first for v, m in zip(r["true"]["r_deg"], r["moving"]) if m]
            print(f"true motion on the moving steps: translation {np.mean(moving_t):.3f} mm, rotation "
                  f"{np.mean(moving_r):.3f} deg per step (mean)")
            for n in sizes:
                print_one_step(f"**{n} training trials, moving steps**", report["one_step"][n]["moving"])
            print_one_step(f"**{sizes[-1]} training trials, resting steps**", report["one_step"][sizes[-1]]["resting"])
            print("\n**Against the training-set size (moving steps): log-likelihood [nats] / one-step E_t [mm]**\n")
            print("| expert | " + " | ".join(f"N = {n}" for n in sizes) + " |")
            print("| --- | " + " | ".join("---:" for _ in sizes) + " |")
            for name in judged:
                cells = [report["one_step"][n]["moving"][name] for n in sizes]
                print(f"| {name} | " + " | ".join(f"{c['ll']:.2f} / {c['E1']:.3f}" for c in cells) + " |")
            print("\n**Log-likelihood [nats] against the Boltzmann factor's temperature (moving steps; kT × it)**\n")
            print("| expert | N | " + " | ".join(f"{tau:g}" for tau in TEMPERATURES) + " |")
            print("| --- | ---: | " + " | ".join("---:" for _ in TEMPERATURES) + " |")
            for n in sizes:
                part = report["one_step"][n]["per_trial"]
                for name in ("boltzmann", "product+boltzmann"):
                    if name not in judged:
                        continue
                    rows_t = [v for r in part for v, m in zip(r["configs"][name].get("ll_temperature", []),
                                                              r["moving"]) if m]
                    if rows_t:
                        means = np.nanmean(np.asarray(rows_t, dtype=float), axis=0)
                        print(f"| {name} | {n} | " + " | ".join(f"{v:.2f}" for v in means) + " |")
        if not args.no_rollout:
            model = sweep.share(models[args.rollout_size])
            predictors = {name: PoEPredictor(models[args.rollout_size], settings=_settings_for(settings, name),
                                             with_physics=name in ("boltzmann", "product+boltzmann"))
                          for name in CONFIGS if name in chosen}
            if "physics" in chosen:
                predictors["physics"] = PhysicsPredictor(n_particles=128)
            shared_p = {k: sweep.share(v) for k, v in predictors.items()}
            pieces = [Piece(f"rollout {name} {p.name}", rollout, (s, shared_p[name], (args.seed, 3, i)))
                      for name in predictors for i, (p, s) in enumerate(zip(test_paths, test))]
            rows = sweep.run(pieces)
            del model
            report["rollout"] = {}
            print(f"\n**Open loop, {args.rollout_size} training trials, {len(test)} held-out trials**\n")
            print("| predictor | E_av | E_f | finger depth [mm] | CPU s/trial |")
            print("| --- | ---: | ---: | ---: | ---: |")
            for k, name in enumerate(predictors):
                part = rows[k * len(test):(k + 1) * len(test)]
                av = _mean([r["E_av"] for r in part if r["E_av"] is not None])
                ef = _mean([r["E_f"] for r in part if r["E_f"] is not None])
                cpu = _mean([r["cpu"] for r in part])
                depth = _mean([r["penetration_mm"] for r in part])
                report["rollout"][name] = {"E_av": av, "E_f": ef, "finger_depth_mm": depth, "per_trial": part}
                print(f"| {name} | {av:.3f} | {ef:.3f} | {depth:.2f} | {cpu:.2f} |")
            truth_depth = _mean([r["true_penetration_mm"] for r in rows[:len(test)]])
            print(f"| (ground truth) | 0 | 0 | {truth_depth:.2f} | — |")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
