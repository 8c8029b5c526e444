"""Calibrate a symmetric object's centre of mass from its pushes (issue 5; configs/tracking.yaml).

    python bench/com_fit.py SET... [--world virtual] [--poses tracked|truth] [--steps tilted|upright]
        [--grid 0.003] [--radius 0.009] [--heights -0.006 0 0.006 0.012] [--particles 200] [--seed 0] [--jobs 2]

No pixel shows a uniformly coloured cylinder's spin about its axis, and the spin a push gives it depends
mostly on where its centre of mass lies (docs/track.md). This finds the centre of mass from what the
camera does show. Each trial's poses (``tracked``: tracked from its video as bench/track_accuracy.py does,
but with the quasi-static spin of an uncalibrated object, so that the calibration does not lean on what
it calibrates; ``truth``: the ground truth, an upper bound) give its steps in contact with the finger
that moved the object: ``tilted`` ones (the axis more than 2 deg from vertical: toppling, lying,
rolling), where an off-axis centre of mass shows in the motion, or ``upright`` ones, where it barely
does. Each step is simulated from its pose in ``--world`` (sim/step.py: the arm following its recorded
joints) for every candidate — a grid of ``--grid`` metres across the axis within ``--radius``, at each
of ``--heights`` along it — and scored by the squared distance of the simulated from the next pose: the
centroid's, plus the axis's turn times the object's radius. Prints the candidates best first, the
minimum of a quadratic fitted to all scores (the calibration), and, for comparison only, the recording
world's own centre of mass, read from its profile for that line alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

TILT = np.radians(2.0)


def candidates(grid: float, radius: float, heights: list[float]) -> np.ndarray:
    """Centres of mass to try, array, shape (M, 3), in the object frame about its geometric centre,
    with the symmetry axis along z (the frame is turned onto the object's axis by the caller)."""
    n = int(np.floor(radius / grid + 1e-9))
    across = [(i * grid, j * grid) for i in range(-n, n + 1) for j in range(-n, n + 1)
              if (i * i + j * j) * grid * grid <= radius * radius + 1e-12]
    return np.array([(x, y, h) for h in heights for x, y in across])


def poses_of(path: str, source: str, particles: int, seed: int) -> np.ndarray:
    """The trial's poses, array, shape (T+1, 4, 4): tracked from its video, or the ground truth."""
    from predictors.formats.trial import load_trial

    trial = load_trial(path)
    if source == "truth":
        return trial.ground_truth()
    from tracker.settings import load_motion_settings
    from tracker.tracking import motion_model, track_trial

    rng = np.random.default_rng(seed)
    # tracked as an object with no calibrated centre of mass is (configs/tracking.yaml's quasi-static spin):
    # the calibration must not lean on what it calibrates
    uncalibrated = dataclasses.replace(load_motion_settings(), spin_model="quasi_static")
    motion = motion_model("physics", trial.mesh, trial.finger, rng=rng, settings=uncalibrated)
    return track_trial(trial, motion, n_particles=particles, rng=rng).T_world_object


def score_trial(path: str, T: np.ndarray, world_spec: str, offsets: np.ndarray, steps: str) -> tuple[np.ndarray, int]:
    """Each candidate's summed squared step error over the trial (array, shape (M,)) and the steps used."""
    from predictors.formats.trial import load_trial
    from sim.step import StepSimulator, world_from_spec
    from tracker.tracking import motion_model

    trial = load_trial(path)
    spin = motion_model("physics", trial.mesh, trial.finger, rng=np.random.default_rng(0)).spin
    axis, centre = spin.axis, spin.p_object_centre
    v = np.asarray(trial.mesh.vertices) - centre
    radius = float(np.linalg.norm(v - np.outer(v @ axis, axis), axis=1).max())
    Tf = trial.T_world_finger
    used = []
    for t in range(1, len(T) - 1):
        tilted = float(np.min(np.abs((T[t:t + 2, :3, :3] @ axis)[:, 2]))) < np.cos(TILT)
        if tilted != (steps == "tilted") or np.linalg.norm(T[t + 1, :3, 3] - T[t, :3, 3]) < 2e-4:
            continue
        if float(spin.contact.contact(T[t], Tf[t])[0]) < -spin.contact_gap:
            continue
        used.append(t)
    world = world_from_spec(world_spec)
    name = trial.meta["object"]["name"]
    # the candidates are about the axis; the object frame's own axes carry them onto it
    R_object_candidate = _rotation_between(np.array([0.0, 0.0, 1.0]), axis)
    score = np.zeros(len(offsets))
    for i, offset in enumerate(offsets):
        simulator = StepSimulator(dataclasses.replace(world, com_offsets={**world.com_offsets,
                                                                          name: R_object_candidate @ offset}), trial)
        for t in used:
            T_next = simulator.step(T[t - 1], T[t], trial.joints[t], trial.joints[t + 1])
            turn = np.arccos(np.clip((T_next[:3, :3] @ axis) @ (T[t + 1, :3, :3] @ axis), -1.0, 1.0))
            score[i] += float(np.sum((T_next[:3, :3] @ centre + T_next[:3, 3]
                                      - T[t + 1, :3, :3] @ centre - T[t + 1, :3, 3]) ** 2) + (radius * turn) ** 2)
        simulator.close()
    return score, len(used)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a onto unit vector b, array, shape (3, 3)."""
    from scipy.spatial.transform import Rotation

    u = np.cross(a, b)
    if np.linalg.norm(u) < 1e-9:  # parallel: nothing to turn; opposite: half a turn about x
        return np.eye(3) if float(a @ b) > 0 else np.diag([1.0, -1.0, -1.0])
    angle = np.arctan2(np.linalg.norm(u), float(a @ b))
    return Rotation.from_rotvec(u / np.linalg.norm(u) * angle).as_matrix()


def quadratic_minimum(offsets: np.ndarray, score: np.ndarray) -> np.ndarray | None:
    """The stationary point of a quadratic fitted to the scores by least squares (array, shape (3,)), or
    None when the fit has no minimum (a single height, or a saddle)."""
    x, y, z = offsets.T
    X = np.stack([np.ones_like(x), x, y, z, x * x, y * y, z * z, x * y, x * z, y * z], axis=1)
    c, *_ = np.linalg.lstsq(X, score, rcond=None)
    H = np.array([[2 * c[4], c[7], c[8]], [c[7], 2 * c[5], c[9]], [c[8], c[9], 2 * c[6]]])
    if np.linalg.matrix_rank(H) < 3 or np.any(np.linalg.eigvalsh(H) <= 0):
        return None
    return np.linalg.solve(H, -c[1:4])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sets", nargs="+", help="sets (or trials) with video and joints, all of one symmetric object")
    parser.add_argument("--world", default="virtual", help="the simulator the candidates are tried in")
    parser.add_argument("--poses", choices=("tracked", "truth"), default="tracked",
                        help="the trials' poses: tracked from their video, or the ground truth (an upper bound)")
    parser.add_argument("--steps", choices=("tilted", "upright"), default="tilted", help="which steps to score")
    parser.add_argument("--grid", type=float, default=0.003, help="metres between candidates across the axis")
    parser.add_argument("--radius", type=float, default=0.009, help="metres: the candidates' reach from the axis")
    parser.add_argument("--heights", type=float, nargs="+", default=[-0.006, 0.0, 0.006, 0.012],
                        help="metres along the axis from the geometric centre")
    parser.add_argument("--particles", type=int, default=200, help="the tracker's particles")
    parser.add_argument("--seed", type=int, default=0, help="the tracker's random seed")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    args = parser.parse_args()
    from predictors.errors import BadInput
    from predictors.formats.trial import load_trial, trial_dirs
    from sim.step import world_from_spec

    try:
        world_from_spec(args.world)
        paths = [str(p) for s in args.sets for p in trial_dirs(s)]
        trials = [load_trial(p) for p in paths]
    except (ValueError, BadInput) as exc:
        print(f"com_fit: {exc}", file=sys.stderr)
        return 2
    if args.grid <= 0 or args.radius < 0:
        print("com_fit: --grid must be positive and --radius not negative", file=sys.stderr)
        return 2
    names = {t.meta["object"]["name"] for t in trials}
    if len(names) != 1:
        print(f"com_fit: the sets hold several objects ({', '.join(sorted(names))}); give one object's sets",
              file=sys.stderr)
        return 2
    from tracker.spin.symmetry import symmetry_axis_from_mesh

    if symmetry_axis_from_mesh(trials[0].mesh, rng=np.random.default_rng(0)) is None:
        print(f"com_fit: {paths[0]}: object {next(iter(names))!r} has no symmetry axis, so its spin is seen and"
              " needs no calibration", file=sys.stderr)
        return 2
    missing = [p for p, t in zip(paths, trials) if t.joints is None or (args.poses == "tracked" and t.video is None)]
    if missing:
        print(f"com_fit: {missing[0]}: needs joints.txt" + (" and a video" if args.poses == "tracked" else ""),
              file=sys.stderr)
        return 2
    from pushtrack.progress import collect

    offsets = candidates(args.grid, args.radius, args.heights)
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        poses = collect(pool.map(poses_of, paths, [args.poses] * len(paths), [args.particles] * len(paths),
                                 [args.seed] * len(paths)), len(paths), f"com_fit: poses ({args.poses})")
        results = collect(pool.map(score_trial, paths, poses, [args.world] * len(paths), [offsets] * len(paths),
                                   [args.steps] * len(paths)),
                          len(paths), f"com_fit: {len(offsets)} candidates simulated in {args.world}")
    score = np.sum([r[0] for r in results], axis=0)
    n_steps = sum(r[1] for r in results)
    name = names.pop()
    truth = world_from_spec(trials[0].meta.get("world", "real")).com_offset(name)
    print(f"{name}: {len(paths)} trials, {n_steps} {args.steps} steps in contact, poses {args.poses}, "
          f"simulated in {args.world}")
    print(f"{'centre of mass (mm, axis along z)':<36} {'score (mm^2 per step)':>22}")
    for i in np.argsort(score):
        print(f"{np.array2string(offsets[i] * 1000, precision=1, sign='+', floatmode='fixed'):<36}"
              f" {score[i] / max(n_steps, 1) * 1e6:>22.4f}")
    best = quadratic_minimum(offsets, score)
    print("quadratic fit's minimum (mm):", "none" if best is None else np.round(best * 1000, 2))
    print(f"the recording world's own (mm, its object frame): {np.round(truth * 1000, 2)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
