"""``pushtrack import``: turn a real planar push log (MIT push dataset, Omnipush) into a trial.

The module is ``import_`` because ``import`` is a Python keyword; tracker/cli.py maps the command to it.
"""

from __future__ import annotations

import argparse
import sys

HELP = "import a real push log (MIT push dataset, Omnipush) as a trial"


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
    group.add_argument("--shape", metavar="NAME", help="rect1, rect2, rect3 or hex (built-in 12.7 mm thick meshes)")
    group.add_argument("--mesh", metavar="M.obj", help="the object's watertight mesh (ellip1-3, tri1-3, butter)")
    _common(mit)
    omni = sub.add_parser("omnipush", help="a push of Omnipush (Bauza et al. 2019), .h5",
                          description="Import one push of Omnipush (an .h5 file with object_pose and tip_pose).")
    omni.add_argument("file", metavar="FILE", help="the push log, .h5")
    omni.add_argument("--mesh", required=True, metavar="M.obj", help="the object's watertight mesh")
    _common(omni)
    return p


def run(args: argparse.Namespace) -> int:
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
