"""Real pushes: every push of Zhou et al.'s evaluation logs of the MIT push dataset, predictors side by side.

Usage:  python bench/zhou.py LOG.mat... [--limit N] [--columns physics,limit_surface,engine,static]
                             [--engine-hz 1000] [--engine-variant "KEY=VALUE ..."]
                             [--physics-variant "KEY=VALUE ..."] [--penetration shift|keep]
                             [--fit [--fit-from DIR] [--fit-friction-norm]|--fitted DIR [--coverage K [--coverage-every M]]]
                             [--experts]
                             [--jobs J] [--seed S] [--out DIR] [--save R.json]

Imports each log with ``pushtrack import zhou`` (into DIR, or a temporary directory), predicts every push with
every column, and prints markdown tables: per file and over all pushes, each column's mean final position
error of the object frame's origin (mm) and mean absolute yaw error (deg); E_f (eq. 24) over the pushes that
moved 1 mm; CPU seconds per push; how far each column turns the object against the truth. The logs know the pose at the start and the end of a push only, so there
is no E_av. ``limit_surface`` is the log's own prediction (``final_pose_sim``, Zhou et al.'s quadratic limit
surface fitted on other pushes of the same object and surface), ``static`` predicts no motion; a check
table compares our scoring of both with the means the log itself states. ``--engine-hz`` / ``--engine-variant``
add engine columns with other constants, each compared push by push with the engine;
``--physics-variant`` physics columns with other constants (``"solver=de particle_placement=random"`` is the
expert as it was before the deterministic solver: the same final poses as that commit's code, checked on 3 pushes). A column is an entry of COLUMNS:
a label and a picklable function that makes a predictor (anything with ``predict(trial, rng=...)``).
``--fit`` (physics fitted per file, from the shipped constants at the resolution of ``FIT_VARIANT`` by 40
evaluations of a compass search, or, ``--fit-from DIR``, from an earlier ``--fit``'s files; ``--fitted DIR`` reuses an earlier ``--fit``'s files as they are) and ``--experts`` (the
learned experts trained per file, with and without physics) train on every fifth push of each file, the first,
the sixth, ..., and every column is scored on the other pushes.

Trial i of file f is predicted with ``default_rng([seed, f, i])``. Each push is a piece of a
:class:`predictors.sweep.Sweep` (``--jobs N``: a local Dask cluster of N workers; default 1, in this process;
``--scheduler ADDRESS``: an existing cluster); CPU seconds are measured where the push runs, per push.
"""

from __future__ import annotations

import argparse
import functools
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from predictors.physics.fit import FINE_SAMPLE

# --fit's default change to each start: `pushtrack fit --resolution fine`'s particle sample (why: FINE_SAMPLE)
FIT_VARIANT = " ".join(f"{key}={value}" for key, value in FINE_SAMPLE.items())


class LoggedLimitSurface:
    """The log's own limit-surface prediction (meta.json ``baselines.limit_surface``) at the last step."""

    name = "limit_surface"

    def predict(self, trial, *, rng: np.random.Generator, samples: int = 0):
        from predictors.predictor import Prediction
        from predictors.se3 import transform_from_pq

        baseline = trial.meta["baselines"]["limit_surface"]
        pose = np.asarray(baseline["final_pose"], dtype=float)
        T = np.repeat(trial.T_world_object_initial[None], trial.steps + 1, axis=0)
        T[baseline["step"]] = transform_from_pq(pose[:3], pose[3:])  # known at that step only
        return Prediction(T)


def registered(name: str, **options) -> object:
    """A predictor of pushtrack's registry (what ``--predictor NAME`` makes)."""
    from pushtrack.registry import make_predictor

    return make_predictor(name, **options)


#: column name -> (label, a picklable function making its predictor). Add a column here.
COLUMNS: dict[str, tuple[str, Callable[[], object]]] = {
    "physics": ("physics", functools.partial(registered, "physics")),
    "limit_surface": ("limit surface (log)", LoggedLimitSurface),
    "engine": ("engine", functools.partial(registered, "engine")),
    "static": ("no motion", functools.partial(registered, "static")),
}

_PREDICTORS: dict[str, object] = {}  # per worker process


def _pairs(variant: str, option: str) -> list[list[str]]:
    """The [KEY, VALUE] pairs of a "KEY=VALUE ..." variant (exits naming ``option`` when it is not one)."""
    pairs = [item.split("=", 1) for item in variant.split()]
    if not pairs or any(len(pair) != 2 for pair in pairs):
        sys.exit(f"bench/zhou.py: {option} wants KEY=VALUE pairs, got {variant!r}")
    return pairs


def _engine_variant(variant: str, config_dir: Path, index: int) -> tuple[str, Callable[[], object]]:
    """An engine column whose --engine-config sets ``variant``'s "KEY=VALUE ..." (the imported world's keys)."""
    pairs = _pairs(variant, "--engine-variant")
    path = config_dir / f"engine_variant_{index}.yaml"
    path.write_text("".join(f"{key}: {value}\n" for key, value in pairs))
    return f"engine {variant}", functools.partial(registered, "engine", engine_config=str(path))


def _physics_variant(variant: str, config_dir: Path, index: int) -> tuple[str, Callable[[], object]]:
    """A physics column whose configuration is the shipped physics.yaml with ``variant``'s "KEY=VALUE ..."
    (top-level keys; YAML values) in place, e.g. "solver=de particle_placement=random"."""
    from predictors.io import config_path

    path = _physics_with(config_path("predictors", "physics.yaml"), variant, "--physics-variant",
                         config_dir / f"physics_variant_{index}.yaml")
    return f"physics {variant}", functools.partial(registered, "physics", config_path=str(path))


def _physics_with(source: Path, variant: str, option: str, path: Path) -> Path:
    """Write to ``path`` the physics configuration ``source`` with ``variant``'s "KEY=VALUE ..." (top-level
    keys; YAML values) in place."""
    import yaml

    from predictors.io import read_yaml_mapping

    raw = dict(read_yaml_mapping(source, what="physics configuration"))
    raw.update({key: yaml.safe_load(value) for key, value in _pairs(variant, option)})
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def predict_push(columns: dict[str, Callable[[], object]], trial_data, seed: list[int]) -> dict[str, tuple]:
    """A piece: every column's prediction of one push (its files as data, predictors.sweep.pack_directory):
    name -> (the final pose (4, 4), wall seconds, CPU seconds)."""
    from predictors.formats.trial import load_trial
    from predictors.sweep import unpacked

    with unpacked(trial_data) as path:
        trial = load_trial(path)
        trial.known_ground_truth()  # read now: the files go when the block ends
    out = {}
    for name, make in columns.items():
        if name not in _PREDICTORS:
            _PREDICTORS[name] = make()
        wall, cpu = time.perf_counter(), time.process_time()
        T = _PREDICTORS[name].predict(trial, rng=np.random.default_rng(seed)).T_world_object
        out[name] = (T[trial.ground_truth_steps[-1]], time.perf_counter() - wall, time.process_time() - cpu)
    return out


class PerFile:
    """A column whose predictor was trained on the training pushes of the push's own file (meta.json
    ``source.file``): ``make(value)`` for each file's value, made once per worker."""

    def __init__(self, make: Callable[[object], object], values: dict) -> None:
        self.predictors = {f: make(v) for f, v in values.items()}

    def predict(self, trial, *, rng: np.random.Generator, samples: int = 0):
        return self.predictors[trial.meta["source"]["file"]].predict(trial, rng=rng, samples=samples)


def earlier_fit(directory: Path, log: Path, train: list[Path]) -> Path:
    """An earlier ``--fit``'s file for one log (``--fitted``, ``--fit-from``), checked to have been fitted on
    the same pushes, every fifth; exits with a message otherwise."""
    from predictors.errors import BadInput
    from predictors.io import read_yaml_mapping

    path = directory / f"fitted_{log.stem}.yaml"
    try:
        sets_fitted = read_yaml_mapping(path, what="fitted physics").get("fitted", {}).get("sets", [])
    except BadInput as e:  # a missing or malformed file: one line
        sys.exit(f"bench/zhou.py: {e}")
    if [Path(q).name for q in sets_fitted] != [q.name for q in train]:
        sys.exit(f"bench/zhou.py: {path} was not fitted on every fifth push of {log.name}")
    return path


def fitted_physics(config) -> object:
    """``--fit``'s and ``--fitted``'s column for one file: physics with the constants fitted there."""
    from predictors.rollout import PhysicsPredictor

    return PhysicsPredictor(config=config)


def learned_experts(model, *, with_physics: bool) -> object:
    """``--experts``' columns for one file: the experts trained there (the steady motion between each push's
    first and last pose, predictors.poe.gaps), with physics (eq. 20) or alone (eq. 11)."""
    from predictors.poe import PoEPredictor

    return PoEPredictor(model, with_physics=with_physics)


def coverage_push(configs: dict, trial_data, seed: list[int], samples: int) -> dict[str, tuple[float, float]]:
    """A piece of ``--coverage K``: K trajectories of one push per configuration (a PhysicsConfig, or one per
    file as ``--fit`` fitted them): name -> (the true final position's distance from the samples'
    median, the central 90 % disc's radius), metres (predictors.physics.fit.central_region)."""
    from predictors.physics.fit import central_region, load_fit_trials, trial_samples
    from predictors.physics.particles import object_particles
    from predictors.sweep import unpacked

    out = {}
    with unpacked(trial_data) as path:
        [ft] = load_fit_trials([path], require_motion=False)
        for name, config in configs.items():
            if isinstance(config, dict):
                config = config[ft.trial.meta["source"]["file"]]
            particles = object_particles(ft.trial.mesh, config.n_particles, surface_fraction=config.surface_fraction,
                                         placement="even", rng=None)
            centre, radius = central_region(trial_samples(config, ft, particles, samples, seed))
            out[name] = (float(np.linalg.norm(ft.T_world_object_known[-1, :2, 3] - centre)), radius)
    return out


def _turn(T_from: np.ndarray, T_to: np.ndarray) -> float:
    from predictors.se3 import turn_about_vertical

    return float(np.angle(np.exp(1j * (turn_about_vertical(T_to[:3, :3]) - turn_about_vertical(T_from[:3, :3])))))


def _xyyaw(T: np.ndarray) -> list[float]:
    from predictors.se3 import turn_about_vertical

    return [float(T[0, 3]), float(T[1, 3]), float(turn_about_vertical(T[:3, :3]))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", metavar="LOG.mat", help="the evaluation logs")
    parser.add_argument("--limit", type=int, default=None, metavar="N", help="the first N pushes of each file")
    parser.add_argument("--columns", default="physics,limit_surface,engine,static",
                        help=f"comma-separated, of {', '.join(COLUMNS)} (default: all)")
    parser.add_argument("--engine-hz", type=float, nargs="+", default=[], metavar="HZ",
                        help="also the engine at these physics rates (its default: 240 Hz)")
    parser.add_argument("--engine-variant", action="append", default=[], metavar='"KEY=VALUE ..."',
                        help="also the engine with these keys of configs/predictors/engine_imported.yaml changed"
                             " (repeatable); each is compared push by push with the engine")
    parser.add_argument("--physics-variant", action="append", default=[], metavar='"KEY=VALUE ..."',
                        help="also physics with these keys of configs/predictors/physics.yaml changed (repeatable),"
                             ' e.g. "solver=de particle_placement=random" (the expert before the local solver)')
    parser.add_argument("--penetration", choices=("shift", "keep"), default="shift",
                        help="pushtrack import zhou --penetration (default: shift)")
    parser.add_argument("--jobs", type=int, default=1, help="workers of a local Dask cluster (default: 1, in this process)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask cluster instead")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, metavar="DIR", help="import into DIR/<log name>/ (default: a temporary directory)")
    parser.add_argument("--save", default=None, metavar="R.json", help="also write every push's predictions and errors")
    parser.add_argument("--fit", action="store_true",
                        help="per file: fit physics (pushtrack fit) on every fifth push, the first, the sixth, ..."
                             " (after --limit), add a 'fitted physics' column and score every column on the"
                             " other pushes only; the fitted files go to DIR/fitted_<log name>.yaml")
    parser.add_argument("--fit-from", default=None, metavar="DIR",
                        help="with --fit: start each file's fit from the fitted_<log name>.yaml an earlier --fit wrote"
                             " into DIR (on the same pushes) instead of the shipped constants; with"
                             " --fit-evaluations 1 only kT is fitted again")
    parser.add_argument("--fit-variant", default=None, metavar='"KEY=VALUE ..."',
                        help="with --fit: these top-level keys changed in each file's start (the shipped constants"
                             f" or --fit-from's); default {FIT_VARIANT!r}, the particle sample's resolution for"
                             ' these thin plates and their probe (docs/physics.md); "" keeps the start\'s')
    parser.add_argument("--fit-evaluations", type=int, default=40, metavar="N",
                        help="pushtrack fit --evaluations (default: 40)")
    parser.add_argument("--fit-method", choices=("nelder-mead", "compass"), default="compass",
                        help="pushtrack fit --method (default: compass)")
    parser.add_argument("--fit-friction-norm", action="store_true", help="pushtrack fit --fit-friction-norm")
    parser.add_argument("--fit-samples", type=int, default=16, metavar="K", help="pushtrack fit --samples")
    parser.add_argument("--fit-kt-trials", type=int, default=20, metavar="N", help="pushtrack fit --kt-trials")
    parser.add_argument("--fit-kt-passes", type=int, default=8, metavar="N", help="pushtrack fit --kt-passes")
    parser.add_argument("--fit-jobs", type=int, default=1, metavar="N", help="pushtrack fit --jobs (default: 1)")
    parser.add_argument("--coverage-every", type=int, default=1, metavar="M",
                        help="--coverage on every M-th scored push only (default: 1, all)")
    parser.add_argument("--fitted", default=None, metavar="DIR",
                        help="instead of --fit, the fitted_<log name>.yaml files an earlier --fit wrote into DIR"
                             " (its --out); each must have been fitted on every fifth push of its file")
    parser.add_argument("--experts", action="store_true",
                        help="train the learned experts on every fifth push of each file (the steady motion"
                             " between its first and last pose) and add their columns, with and without physics;"
                             " every column is then scored on the other pushes")
    parser.add_argument("--coverage", type=int, default=0, metavar="K",
                        help="with --fit or --fitted: also draw K trajectories of each scored push with the shipped and the"
                             " fitted constants and report how often the samples' central 90 %% disc holds the"
                             " true final position")
    args = parser.parse_args()

    from predictors.formats.trial import load_trial
    from predictors.metrics import metric_points, score_endpoints
    from predictors.zhou import import_zhou, read_zhou_log
    from predictors.sweep import Piece, Sweep, pack_directory
    from pushtrack.progress import Progress

    files = [Path(f) for f in args.files]
    names = [c for c in args.columns.split(",") if c]
    unknown = [c for c in names if c not in COLUMNS]
    if unknown:
        sys.exit(f"bench/zhou.py: unknown column(s) {', '.join(unknown)}; known: {', '.join(COLUMNS)}")
    if args.fit_variant is not None and not args.fit:
        sys.exit("bench/zhou.py: --fit-variant changes --fit's starts; give --fit too")
    if args.fit_friction_norm and not args.fit:
        sys.exit("bench/zhou.py: --fit-friction-norm is an option of --fit; give --fit too")
    if args.fit_from and not args.fit:
        sys.exit("bench/zhou.py: --fit-from DIR starts --fit's fits; give --fit too (--fitted DIR reuses fits as they are)")
    if args.fit_from and args.out and Path(args.fit_from).resolve() == Path(args.out).resolve():
        sys.exit("bench/zhou.py: --out would overwrite the fits --fit-from starts from; give another directory")
    with tempfile.TemporaryDirectory(prefix="pushtrack-zhou-") as tmp:
        root = Path(args.out) if args.out else Path(tmp)
        columns = {name: COLUMNS[name] for name in names}
        variants = [f"physics_hz={hz:g}" for hz in args.engine_hz] + args.engine_variant
        for k, variant in enumerate(variants):
            columns[f"engine {variant}"] = _engine_variant(variant, Path(tmp), k)
        for k, variant in enumerate(args.physics_variant):
            columns[f"physics {variant}"] = _physics_variant(variant, Path(tmp), k)
        logs, sets = [], []
        for f in files:
            log = read_zhou_log(f)
            paths = import_zhou(log, root / f.stem, penetration=args.penetration)
            logs.append(log)
            sets.append(paths[: args.limit] if args.limit else paths)
        fitted = {}
        train_sets = [paths[0::5] for paths in sets]  # --fit, --experts: every fifth push trains, the others score
        from predictors.io import config_path

        if args.fit:
            from predictors.errors import BadInput
            from predictors.io import atomic_write_text, read_yaml_mapping
            from predictors.physics import load_physics_config
            from predictors.physics.fit import fit, fitted_yaml, load_fit_trials, object_name

            shipped = config_path("predictors", "physics.yaml")
            base = load_physics_config(shipped)  # the coverage's shipped column
            # every file's start checked before the first fit (a fit of seven files takes an hour or more)
            starts = [earlier_fit(Path(args.fit_from), f, train) if args.fit_from else shipped
                      for f, train in zip(files, train_sets)]
            variant = FIT_VARIANT if args.fit_variant is None else args.fit_variant
            if variant:  # each start with the keys changed, checked before the first fit too
                varied = []
                for f, start in zip(files, starts):
                    path = _physics_with(start, variant, "--fit-variant", Path(tmp) / f"start_{f.stem}.yaml")
                    try:
                        load_physics_config(path)
                    except BadInput as e:
                        sys.exit(f"bench/zhou.py: --fit-variant {variant!r}: {e}")
                    varied.append(path)
                sources = [f"{start} with {variant}" for start in starts]
                starts = varied
            else:
                sources = [str(start) for start in starts]
            for f, train, start, source in zip(files, train_sets, starts, sources):
                start_config = load_physics_config(start)
                base_raw = read_yaml_mapping(start, what="physics configuration")
                trials = load_fit_trials(train)
                print(f"bench/zhou: fitting physics on {len(train)} pushes of {f.name}", file=sys.stderr, flush=True)
                result = fit(trials, start_config, evaluations=args.fit_evaluations, samples=args.fit_samples,
                             kT_trials=args.fit_kt_trials, kT_passes=args.fit_kt_passes, seed=args.seed,
                             jobs=args.fit_jobs, method=args.fit_method, friction_norm=args.fit_friction_norm)
                atomic_write_text(root / f"fitted_{f.stem}.yaml", fitted_yaml(
                    base_raw, result, object_name=object_name(trials[0].trial), sets=[str(p) for p in train],
                    trials=trials, seed=args.seed, samples=args.fit_samples, base_source=source))
                fitted[f.name] = result.config
        elif args.fitted:  # an earlier --fit's files, each checked to have been fitted on this split
            from predictors.physics import load_physics_config

            base = load_physics_config(config_path("predictors", "physics.yaml"))
            for f, train in zip(files, train_sets):
                fitted[f.name] = load_physics_config(earlier_fit(Path(args.fitted), f, train))
        if fitted:
            columns["fitted"] = ("fitted physics", functools.partial(PerFile, fitted_physics, fitted))
        if args.experts:
            from predictors.poe import load_poe_settings, train

            settings = load_poe_settings()
            models = {}
            for f, train_paths in zip(files, train_sets):
                print(f"bench/zhou: training the experts on {len(train_paths)} pushes of {f.name} (steady motion"
                      " between each push's first and last pose)", file=sys.stderr, flush=True)
                models[f.name] = train([load_trial(p) for p in train_paths], rng=np.random.default_rng(args.seed),
                                       settings=settings)
            columns["experts+physics"] = ("experts + physics", functools.partial(
                PerFile, functools.partial(learned_experts, with_physics=True), models))
            columns["experts"] = ("experts alone", functools.partial(
                PerFile, functools.partial(learned_experts, with_physics=False), models))
        if args.fit or args.fitted or args.experts:
            sets = [[p for k, p in enumerate(paths) if k % 5] for paths in sets]
        makers = {name: make for name, (_, make) in columns.items()}
        tasks = [(str(p), [args.seed, fi, i]) for fi, paths in enumerate(sets) for i, p in enumerate(paths)]
        covered_tasks = tasks[::args.coverage_every]
        bar = Progress(len(tasks) + (len(covered_tasks) if fitted and args.coverage > 0 else 0), "bench/zhou")
        with Sweep(jobs=None if args.scheduler else args.jobs, scheduler=args.scheduler) as sweep:
            shared = sweep.share(makers)
            pieces = [Piece(f"bench/zhou {path}", predict_push, (shared, pack_directory(path), seed))
                      for path, seed in tasks]
            results = sweep.run(pieces, on_done=lambda i, piece, result: bar.advance())
            covered = None
            if fitted and args.coverage > 0:
                configs = {"physics": base, "fitted": fitted}
                pieces = [Piece(f"bench/zhou coverage {path}", coverage_push,
                                (sweep.share(configs), pack_directory(path), seed, args.coverage))
                          for path, seed in covered_tasks]
                covered = sweep.run(pieces, on_done=lambda i, piece, result: bar.advance())
        bar.close()
        # per column and file: (position error, yaw error, E_f or None, CPU seconds, |turn|) of each push
        scores: dict[str, list[list[tuple]]] = {name: [[] for _ in sets] for name in columns}
        true_turn: list[list[float]] = [[] for _ in sets]
        saved = []
        points = [metric_points(load_trial(paths[0]).mesh) for paths in sets]  # one shape per file
        for (path, (_, fi, i)), result in zip(tasks, results):
            _, T_true = load_trial(path).known_ground_truth()
            true_turn[fi].append(abs(_turn(T_true[0], T_true[-1])))
            row = {"file": files[fi].name, "push": i, "truth": _xyyaw(T_true[-1])}
            for name, (T_final, wall, cpu) in result.items():
                s = score_endpoints(T_final, T_true[0], T_true[-1], points[fi])
                scores[name][fi].append((s.final_position_error, s.final_yaw_error, s.E_f, cpu,
                                         abs(_turn(T_true[0], T_final))))
                row[name] = {"final_xyyaw": _xyyaw(T_final), "position_error_m": s.final_position_error,
                             "yaw_error_rad": s.final_yaw_error, "E_f": s.E_f, "wall_s": wall, "cpu_s": cpu}
            saved.append(row)
        if args.save:
            from predictors.io import atomic_write_json

            atomic_write_json(args.save, {"penetration": args.penetration, "seed": args.seed, "pushes": saved})

    deg = 180 / np.pi
    labels = [columns[name][0] for name in columns]
    n_total = sum(len(p) for p in sets)
    print(f"Zhou et al.'s evaluation logs of the MIT push dataset: {n_total} pushes of {len(files)} files"
          f"{f' (the first {args.limit} of each)' if args.limit else ''}; probe start: {args.penetration};"
          f" seed {args.seed}, {args.jobs} job(s)\n")
    print("Mean final position error (mm) / mean absolute yaw error (deg) of the object frame's origin:\n")
    print("| file | pushes | " + " | ".join(labels) + " |")
    print("| --- | ---: | " + " | ".join("---:" for _ in labels) + " |")

    def cell(rows: list[tuple]) -> str:
        a = np.array([r[:2] for r in rows], dtype=float)
        return f"{1000 * a[:, 0].mean():.2f} / {deg * a[:, 1].mean():.2f}"

    for fi, f in enumerate(files):
        print(f"| {f.stem.replace('_quadratic_v10', '')} | {len(sets[fi])} | "
              + " | ".join(cell(scores[name][fi]) for name in columns) + " |")
    pooled = {name: [r for rows in scores[name] for r in rows] for name in columns}
    print(f"| **all** | {n_total} | " + " | ".join(f"**{cell(pooled[name])}**" for name in columns) + " |")
    print("| CPU s/push | | " + " | ".join(f"{np.mean([r[3] for r in pooled[name]]):.3f}" for name in columns) + " |")
    print("\n'all' is the mean over every push (not of the files' means). E_f (eq. 24) over the pushes whose object"
          " moved at least 1 mm (no E_av: the logs know the start and the end of a push only):\n")
    print("| file | moved | " + " | ".join(labels) + " |")
    print("| --- | ---: | " + " | ".join("---:" for _ in labels) + " |")
    for fi, f in enumerate(files):
        first = scores[names[0] if names else next(iter(columns))][fi]
        moved = sum(r[2] is not None for r in first)
        print(f"| {f.stem.replace('_quadratic_v10', '')} | {moved} | " + " | ".join(
            f"{np.mean([r[2] for r in scores[name][fi] if r[2] is not None]):.3f}" for name in columns) + " |")
    print("\nHow far each column turns the object: mean absolute turn over the push (deg), and its ratio to the"
          " true one (below 1: it turns too little):\n")
    print("| file | truth | " + " | ".join(labels) + " |")
    print("| --- | ---: | " + " | ".join("---:" for _ in labels) + " |")
    for fi, f in enumerate(files + [Path("**all**")]):
        rows = {name: (scores[name][fi] if fi < len(files) else pooled[name]) for name in columns}
        truth = np.mean(true_turn[fi]) if fi < len(files) else np.mean([t for ts in true_turn for t in ts])
        print(f"| {f.stem.replace('_quadratic_v10', '')} | {deg * truth:.2f} | " + " | ".join(
            f"{deg * np.mean([r[4] for r in rows[name]]):.2f} ({np.mean([r[4] for r in rows[name]]) / truth:.2f})"
            for name in columns) + " |")
    engine_variants = [name for name in columns if name.startswith("engine ")]
    if "engine" in columns and engine_variants:
        print("\nEngine variants against the engine, push by push: |difference of the final positions| (mm), mean and"
              " largest; difference of the mean position / yaw error (variant - engine):\n")
        print("| variant | file | mean | largest | mean position error | mean yaw error |")
        print("| --- | --- | ---: | ---: | ---: | ---: |")
        for name in engine_variants:
            for fi, f in enumerate(files + [Path("**all**")]):
                keep = [r for r in saved if fi == len(files) or r["file"] == f.name]
                d = [1000 * np.hypot(*np.subtract(r[name]["final_xyyaw"][:2], r["engine"]["final_xyyaw"][:2]))
                     for r in keep]
                dp = 1000 * np.mean([r[name]["position_error_m"] - r["engine"]["position_error_m"] for r in keep])
                dy = deg * np.mean([r[name]["yaw_error_rad"] - r["engine"]["yaw_error_rad"] for r in keep])
                print(f"| {name[len('engine '):]} | {f.stem.replace('_quadratic_v10', '')} | {np.mean(d):.3f} |"
                      f" {np.max(d):.3f} | {dp:+.3f} | {dy:+.3f} |")
    if "limit_surface" in columns or "static" in columns:
        print("\nCheck: the log's own means (avg_diff_disp, avg_diff_angle; avg_disp_change_norm_gt,"
              " avg_angle_change_gt) against ours, over all of record_all:\n")
        print("| file | limit surface, log | limit surface, ours | no motion, log | no motion, ours |")
        print("| --- | ---: | ---: | ---: | ---: |")
        for fi, (f, log) in enumerate(zip(files, logs)):
            s = log.summary
            log_ls = (f"{1000 * s['avg_diff_disp']:.2f} / {deg * s['avg_diff_angle']:.2f}"
                      if "avg_diff_disp" in s and "avg_diff_angle" in s else "-")
            log_static = (f"{1000 * s['avg_disp_change_norm_gt']:.2f} / {deg * s['avg_angle_change_gt']:.2f}"
                          if "avg_disp_change_norm_gt" in s and "avg_angle_change_gt" in s else "-")
            whole = (args.limit is None or args.limit >= len(log)) and not (args.fit or args.fitted or args.experts)
            ours_ls = cell(scores["limit_surface"][fi]) if "limit_surface" in columns and whole else "-"
            ours_static = cell(scores["static"][fi]) if "static" in columns and whole else "-"
            print(f"| {f.stem.replace('_quadratic_v10', '')} | {log_ls} | {ours_ls} | {log_static} | {ours_static} |")
    if "fitted" in columns and "limit_surface" in columns:
        rows = []
        for fi in range(len(files)):
            fit_p, fit_y = np.mean([r[:2] for r in scores["fitted"][fi]], axis=0)
            ls_p, ls_y = np.mean([r[:2] for r in scores["limit_surface"][fi]], axis=0)
            rows.append((fit_p <= ls_p and fit_y <= ls_y, fit_p / ls_p, fit_y / ls_y))
        means = {name: np.mean([np.mean([r[:2] for r in scores[name][fi]], axis=0) for fi in range(len(files))],
                               axis=0) for name in ("fitted", "limit_surface")}
        print(f"\nFitted physics (each file's every fifth push) against the log's limit surface on the other pushes:"
              f" at or below it in both position and yaw on {sum(r[0] for r in rows)} of {len(files)} files;"
              f" mean over the files' means {1000 * means['fitted'][0]:.2f} mm / {deg * means['fitted'][1]:.2f} deg"
              f" against {1000 * means['limit_surface'][0]:.2f} mm / {deg * means['limit_surface'][1]:.2f} deg"
              f" (ratios {means['fitted'][0] / means['limit_surface'][0]:.2f} / "
              f"{means['fitted'][1] / means['limit_surface'][1]:.2f}); per file, fitted / limit surface:"
              " " + ", ".join(f"{f.stem.replace('_quadratic_v10', '')} {p:.2f} / {y:.2f}"
                              for f, (_, p, y) in zip(files, rows)))
    if fitted:
        print("\nFitted constants per file (centre of mass: mm from the footprint's volume centroid):\n")
        print("| file | C_f | C_ff | C_a | support_rim | centre of mass | kT |")
        print("| --- | ---: | ---: | ---: | ---: | --- | ---: |")
        for f in files:
            c = fitted[f.name]
            print(f"| {f.stem.replace('_quadratic_v10', '')} | {c.C_f:.2f} | {c.C_ff:.2f} | {c.C_a:.2f} |"
                  f" {c.support_rim:.2f} | [{', '.join(f'{1000 * v:.1f}' for v in c.com_offset)}] | {c.kT:.4g} |")
    if covered is not None:
        print(f"\nCoverage: how often the true final position lies in the samples' central 90 % disc ({args.coverage}"
              " trajectories per push; the disc about their median holding ceil(0.9 K) of them), and the median"
              f" disc radius (mm){f'; one scored push in {args.coverage_every}' if args.coverage_every > 1 else ''}:\n")
        print("| file | pushes | shipped kT | fitted kT |")
        print("| --- | ---: | ---: | ---: |")
        by_file = [[c for (path, (_, fj, _)), c in zip(covered_tasks, covered) if fj == fi] for fi in range(len(files))]
        for f, rows in list(zip([f.stem.replace('_quadratic_v10', '') for f in files], by_file)) + [
                ("**all**", [c for rows in by_file for c in rows])]:
            cells = []
            for name in ("physics", "fitted"):
                inside = np.mean([d <= r for d, r in (c[name] for c in rows)])
                cells.append(f"{inside:.2f} ({1000 * np.median([c[name][1] for c in rows]):.1f})")
            print(f"| {f} | {len(rows)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
