"""``pushtrack import``: turn a real planar push log (MIT push dataset, Omnipush) into a trial.

The module is ``import_`` because ``import`` is a Python keyword; tracker/cli.py maps the command to it.
"""

from __future__ import annotations

import argparse
import sys

HELP = "import a real push log (MIT push dataset, Omnipush, Zhou et al.'s evaluation logs) as trials"


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="TRIAL", help="the trial directory to write (replaced if it exists)")
    p.add_argument("--rate", type=float, default=15.0, metavar="HZ", help="sample rate of the trial (default: 15)")
    p.add_argument("--probe-radius", type=float, default=None, metavar="M",
                   help="radius of the vertical cylindrical pusher, metres (default: the MIT probe's 0.004745)")
    p.add_argument("--mass", type=float, default=None, metavar="KG",
                   help="the object's mass (default: an estimate from the mesh's volume, for steel)")
    p.add_argument("--seed", type=int, default=0,
                   help="taken by every pushtrack command; an import draws nothing random, so it changes nothing")


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "import", help=HELP, description=(
            "Convert one planar push log (rows [t, x, y, yaw] of the object and of the pusher) into a trial"
            " directory: 3-D poses on the table (z = the height that rests the mesh on z = 0), resampled to"
            " --rate Hz over the span where both logs have data (positions interpolated, rotations slerped),"
            " the pusher as a vertical cylinder, world \"imported\", no video. Written atomically."))
    sub = p.add_subparsers(dest="dataset", required=True, metavar="DATASET")
    mit = sub.add_parser("mitpush", help="a push of the MIT push dataset (Yu et al. 2016), .json or .h5",
                         description="Import one push of the MIT push dataset (a .json or .h5 file with"
                                     " object_pose, tip_pose and optionally ft_wrench).")
    mit.add_argument("file", metavar="FILE", help="the push log, .json or .h5")
    group = mit.add_mutually_exclusive_group(required=True)
    group.add_argument("--shape", metavar="NAME",
                       help="rect1-3, tri1-3, ellip1-3 or hex (built-in 12.7 mm thick meshes, docs/import.md)")
    group.add_argument("--mesh", metavar="M.obj", help="the object's watertight mesh (e.g. butter)")
    _common(mit)
    omni = sub.add_parser("omnipush", help="a push of Omnipush (Bauza et al. 2019), .h5",
                          description="Import one push of Omnipush (an .h5 file with object_pose and tip_pose).")
    omni.add_argument("file", metavar="FILE", help="the push log, .h5")
    omni.add_argument("--mesh", required=True, metavar="M.obj", help="the object's watertight mesh")
    _common(omni)
    zhou = sub.add_parser(
        "zhou", help="Zhou et al.'s evaluation log of the MIT push dataset (.mat): one trial per push",
        description="Import every push of record_all of one of Zhou et al.'s (IJRR 2018) evaluation logs as a"
                    " set of trials OUT/push_0000 ...: the shape's built-in footprint extruded 12.7 mm, the probe a"
                    " vertical cylinder of radius 4.75 mm on its straight path at the log's speed, sampled at --rate"
                    " Hz until it arrives; the object's pose is known at the first and the last step only"
                    " (meta.json ground_truth_steps), and the log's limit-surface prediction is kept in meta.json"
                    " (baselines.limit_surface). Written atomically.")
    zhou.add_argument("file", metavar="LOG.mat", help="the evaluation log")
    zhou.add_argument("--out", required=True, metavar="SET", help="the set directory to write (replaced if it exists)")
    zhou.add_argument("--rate", type=float, default=15.0, metavar="HZ", help="sample rate of the trials (default: 15)")
    zhou.add_argument("--penetration", choices=("shift", "keep"), default="shift",
                      help="a probe that starts inside the outline: shift its path out along the outline's normal"
                           " until it just touches (default), or keep the logged path")
    zhou.add_argument("--seed", type=int, default=0,
                      help="taken by every pushtrack command; an import draws nothing random, so it changes nothing")
    return p


def _run_zhou(args: argparse.Namespace) -> int:
    import json

    from predictors.formats.trial import load_trial
    from predictors.zhou import import_zhou, read_zhou_log

    log = read_zhou_log(args.file)
    paths = import_zhou(log, args.out, rate=args.rate, penetration=args.penetration)
    load_trial(paths[0]).known_ground_truth()  # read back through the one loader: what we wrote is a valid trial
    sources = [json.loads((p / "meta.json").read_text()) for p in paths]
    steps = [m["steps"] for m in sources]
    gap = [m["source"]["initial_gap_m"] for m in sources]
    inside = [-g for g in gap if g < 0]
    what = "moved out until they touch" if args.penetration == "shift" else "kept as logged"
    print(f"wrote {args.out}: {len(paths)} pushes of {log.shape} on {log.surface}, {min(steps)}-{max(steps)} steps"
          f" at {args.rate:g} Hz; {len(inside)} probes started inside the outline"
          f" ({1000 * sum(inside) / max(len(inside), 1):.2f} mm deep on average): {what}", file=sys.stdout)
    return 0


def run(args: argparse.Namespace) -> int:
    if args.dataset == "zhou":
        return _run_zhou(args)
    from predictors.datasets import MITPUSH_PROBE_RADIUS, import_push, mesh_for, read_planar_push

    push = read_planar_push(args.file)
    mesh, name = mesh_for(getattr(args, "shape", None), args.mesh)
    probe_radius = MITPUSH_PROBE_RADIUS if args.probe_radius is None else args.probe_radius
    out = import_push(push, mesh, args.out, rate=args.rate, dataset=args.dataset, object_name=name,
                      source=args.file, probe_radius=probe_radius, mass=args.mass)
    from predictors.formats.trial import load_trial

    trial = load_trial(out)  # read back through the one loader: what we wrote is a valid trial
    print(f"wrote {out}: {trial.steps} steps at {1 / trial.dt:g} Hz ({trial.steps * trial.dt:.3f} s)", file=sys.stdout)
    return 0
