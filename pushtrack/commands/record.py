"""``pushtrack record``: simulate random push trials into a set."""

from __future__ import annotations

import argparse
import sys

from pushtrack.commands._sweep_options import add_sweep_options, open_sweep
from pushtrack.progress import Progress

HELP = "simulate random push trials into a set"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "record", help=HELP, description=(
            "Simulate random pushes of one object by the Katana's finger in a pybullet world and write each as a"
            " trial directory OUT/trial_NNNN (meta.json, finger.txt, object.txt, joints.txt, object.obj and,"
            " unless --no-video, video.mp4 from the fixed camera). Each trial is written atomically; the same"
            " --seed gives the same files, however many --jobs or whichever --scheduler record them."))
    p.add_argument("out", metavar="OUT", help="the set's directory (created if needed)")
    p.add_argument("--object", required=True, metavar="NAME|MESH",
                   help="box, cylinder, polyflap, tallbox, an object YAML, or a watertight OBJ/STL mesh (needs --mass)")
    p.add_argument("--mass", type=float, default=None, help="kg; required with a mesh file")
    p.add_argument("--world", default="real", metavar="real|virtual|YAML", help="world profile (default: real)")
    p.add_argument("--trials", type=int, required=True, metavar="N", help="how many trials")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--first-index", type=int, default=0, metavar="I",
                   help="index of the first trial, to extend a set (default: 0)")
    p.add_argument("--no-video", action="store_true", help="do not render the camera")
    p.add_argument("--scene", default=None, metavar="YAML", help="scene configuration (default: configs/scene.yaml)")
    add_sweep_options(p)
    return p


def run(args: argparse.Namespace) -> int:
    from predictors.errors import BadInput
    from sim.objects import load_object
    from predictors.io import output_directory
    from sim.record import check_set_matches, is_set, record_set
    from sim.scene import load_scene_config
    from sim.worlds import load_world

    if args.trials < 1:
        raise BadInput("--trials", f"must be at least 1, got {args.trials}")
    obj = load_object(args.object, mass=args.mass)
    world = load_world(args.world)
    cfg = load_scene_config(args.scene)
    # OUT is locked while it is written; a set of other trials or a directory of other files is refused
    with output_directory(args.out, ours=is_set, what="set of trials") as out:
        check_set_matches(out, obj=obj, world=world, cfg=cfg, seed=args.seed, video=not args.no_video)
        with open_sweep(args) as sweep, Progress(args.trials, f"record {obj.name} ({world.name})") as bar:
            paths = record_set(out, obj, world, cfg, trials=args.trials, seed=args.seed, video=not args.no_video,
                               first_index=args.first_index, on_trial=lambda i, p: bar.advance(note=p.name),
                               sweep=sweep)
    print(f"wrote {len(paths)} trials to {args.out}", file=sys.stdout)
    return 0
