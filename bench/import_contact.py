"""Probe–object contact in an imported MIT push trial: is the probe where the mesh says it touches?

For every step of the trial it prints the distance between the probe's axis and the object's centre, that
distance measured along the normal of the side face the probe is at, the
gap between the probe's surface and the object's mesh (negative = overlap) at the probe's height, and the
force magnitude |(fx, fy)| of the source log's ``ft_wrench`` interpolated at that step. Then it summarises
the centre distance over the steps "in contact" by two definitions: force above a threshold, and gap below
a threshold.

    python bench/import_contact.py TRIAL SOURCE.json [--force 0.5] [--gap 0.001]
"""

from __future__ import annotations

import argparse

import numpy as np
import trimesh

from predictors.datasets import read_planar_push
from predictors.se3 import invert_transform, transform_points
from predictors.formats.trial import load_trial


def contact_table(trial_dir: str, source: str) -> dict[str, np.ndarray]:
    """Per step: t, centre distance, distance along the face normal, gap (m), force (N); arrays (T+1,)."""
    trial = load_trial(trial_dir)
    T_world_object = trial.ground_truth()
    p_world_probe = trial.T_world_finger[:, :3, 3]
    p_object_probe = transform_points(invert_transform(T_world_object), p_world_probe[:, None, :])[:, 0]
    centre = np.linalg.norm(p_object_probe[:, :2], axis=1)
    # distance from the probe's axis point to the mesh surface, at the probe's (mid-)height
    _, distance, _ = trimesh.proximity.closest_point(trial.mesh, p_object_probe)
    inside = trial.mesh.contains(p_object_probe)
    gap = np.where(inside, -distance, distance) - trial.finger.radius
    # distance from the object's centre along the normal of the side face the probe is nearest to (for a
    # convex prism: the largest n . p over its side faces); on a flat face this is inradius + probe radius
    side = np.abs(trial.mesh.face_normals[:, 2]) < 0.5
    along_normal = (p_object_probe[:, :2] @ trial.mesh.face_normals[side, :2].T).max(axis=1)
    push = read_planar_push(source)
    if push.ft_wrench is None:
        force = np.full(len(centre), np.nan)
    else:
        t_log = trial.meta["source"]["t0_epoch_s"] + trial.t
        w = push.ft_wrench
        force = np.hypot(np.interp(t_log, w[:, 0], w[:, 1]), np.interp(t_log, w[:, 0], w[:, 2]))
    return {"t": trial.t, "centre": centre, "normal": along_normal, "gap": gap, "force": force}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trial")
    parser.add_argument("source")
    parser.add_argument("--force", type=float, default=0.5, help="N; contact when |F| is above (default 0.5)")
    parser.add_argument("--gap", type=float, default=0.001, help="m; contact when the gap is below (default 0.001)")
    parser.add_argument("--expected", type=float, default=0.057, help="m; centre distance on a flat face")
    args = parser.parse_args()
    table = contact_table(args.trial, args.source)
    print(f"{'step':>4} {'t s':>6} {'centre m':>9} {'normal m':>9} {'gap mm':>7} {'|F| N':>6}")
    for k, (t, c, n, g, f) in enumerate(zip(*(table[key] for key in ("t", "centre", "normal", "gap", "force")))):
        print(f"{k:4d} {t:6.3f} {c:9.4f} {n:9.4f} {g * 1e3:7.2f} {f:6.2f}")
    for label, mask in ((f"|F| > {args.force} N", table["force"] > args.force),
                        (f"gap < {args.gap * 1e3:g} mm", table["gap"] < args.gap),
                        ("both", (table["force"] > args.force) & (table["gap"] < args.gap))):
        c = table["centre"][mask]
        if len(c) == 0:
            print(f"in contact ({label}): no steps")
            continue
        dev = np.abs(c - args.expected)
        print(f"in contact ({label}): {mask.sum()} of {len(mask)} steps; centre distance {c.min():.4f}..{c.max():.4f} m;"
              f" |distance - {args.expected}| max {dev.max() * 1e3:.1f} mm; within 2 mm: {(dev <= 0.002).sum()} steps;"
              f" gap {table['gap'][mask].min() * 1e3:.2f}..{table['gap'][mask].max() * 1e3:.2f} mm;"
              f" along the face normal {table['normal'][mask].min():.4f}..{table['normal'][mask].max():.4f} m")


if __name__ == "__main__":
    main()
