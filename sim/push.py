"""Random push trials as in the paper (section IV-A): a random object pose and a straight ~0.25 m push.

A plan is drawn from an explicit generator from geometry alone, so the same seed gives the same push in
every world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from predictors.se3 import transform_from_rotation_translation
from sim import katana
from sim.objects import ObjectSpec


@dataclass(frozen=True)
class PushPlan:
    """One planned push.

    Attributes:
        T_world_object: array, shape (4, 4), where the object is placed (resting, random yaw).
        start, end: array, shape (3,), the fingertip's straight path in the world.
        pitch: the forearm's elevation (−π/2: finger straight down).
        contact_distance: how far along the path the tip's surface first meets the object's footprint.
    """

    T_world_object: np.ndarray
    start: np.ndarray
    end: np.ndarray
    pitch: float
    contact_distance: float

    def to_meta(self) -> dict:
        return {"start": self.start.tolist(), "end": self.end.tolist(), "pitch": self.pitch,
                "length": float(np.linalg.norm(self.end - self.start)), "height": float(self.start[2]),
                "contact_distance": self.contact_distance}


def progress_profile(s: np.ndarray, ramp: float = 0.05) -> np.ndarray:
    """Fraction of the path covered at normalised time s ∈ [0, 1]: constant speed with smooth ramps.

    Args:
        s: array, normalised time.
        ramp: fraction of the time spent accelerating (and decelerating).

    Returns:
        array, same shape, in [0, 1].
    """
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    v = 1.0 / (1.0 - ramp)  # cruise speed so that the area under the speed profile is 1
    up = v * (s**2 / (2 * ramp))
    cruise = v * (ramp / 2 + (s - ramp))
    down = 1.0 - v * ((1.0 - s) ** 2 / (2 * ramp))
    return np.where(s < ramp, up, np.where(s > 1.0 - ramp, down, cruise))


def _ray_exit_distance(hull_xy: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> float | None:
    """Distance from ``origin`` along ``direction`` to the first edge of a convex polygon, or None."""
    best = None
    n = len(hull_xy)
    for i in range(n):
        a, b = hull_xy[i], hull_xy[(i + 1) % n]
        edge = b - a
        M = np.array([direction, -edge]).T
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        s, u = np.linalg.solve(M, a - origin)
        if s >= 0 and 0 <= u <= 1 and (best is None or s < best):
            best = s
    return best


def sample_push(rng: np.random.Generator, obj: ObjectSpec, cfg: dict, finger: katana.FingerSpec,
                *, base_xyz: np.ndarray) -> PushPlan:
    """Draw a random reachable push.

    The object rests at a random position within the arm's reach with a random yaw. The tip aims at a
    random point of the object (random lateral offset and height) along a random horizontal direction,
    starting a few cm before contact. Paths the arm cannot follow within its joint limits are drawn again.

    Args:
        rng: the generator.
        obj: the object.
        cfg: configs/scene.yaml as a dict.
        finger: the finger.
        base_xyz: array, shape (3,), the arm base's position in the world.

    Raises:
        RuntimeError: no reachable push in ``max_draws`` draws (the scene configuration is wrong).
    """
    push = cfg["push"]
    base_xyz = np.asarray(base_xyz, dtype=float)
    verts = obj.mesh.vertices
    top = float(verts[:, 2].max() - verts[:, 2].min())
    low = finger.tip_radius + push["height_margin"]
    high = max(low, top - push["height_margin"] - 0.25 * finger.tip_radius)
    pitches = [math.radians(p) for p in push["pitches_deg"]]
    samples = np.linspace(0.0, 1.0, 41)
    reach_ahead = float(np.max(np.hypot(verts[:, 0], verts[:, 1]))) * 2
    for _ in range(int(push["max_draws"])):
        radius = rng.uniform(*push["object_radius"])
        bearing = math.radians(rng.uniform(*push["object_bearing_deg"]))
        yaw = rng.uniform(-math.pi, math.pi)
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        position = base_xyz + np.array([radius * math.cos(bearing), radius * math.sin(bearing), obj.rest_height])
        T_world_object = transform_from_rotation_translation(R, position)
        footprint = (verts @ R.T + position)[:, :2]
        hull = footprint[ConvexHull(footprint).vertices]
        centre = footprint.mean(axis=0)
        heading = rng.uniform(-math.pi, math.pi)
        direction = np.array([math.cos(heading), math.sin(heading)])
        lateral = np.array([-direction[1], direction[0]])
        half_width = float(np.max(np.abs((hull - centre) @ lateral)))
        offset = rng.uniform(-1, 1) * push["lateral_fraction"] * half_width
        height = rng.uniform(low, high)
        length = push["length"] * (1 + rng.uniform(-push["length_spread"], push["length_spread"]))
        gap = rng.uniform(*push["approach_gap"])
        aim = centre + offset * lateral
        # walk back from the aim point out of the footprint: that is where the tip's surface meets it
        back = _ray_exit_distance(hull, aim, -direction)
        if back is None:
            continue
        start_xy = aim - direction * (back + finger.tip_radius + gap)
        start = np.array([*start_xy, height])
        end = start + length * np.array([*direction, 0.0])
        path = start + np.outer(samples, end - start) - base_xyz
        # keep the tip, and the object it drives ahead of it, clear of the arm's own base
        ahead = end[:2] + direction * reach_ahead - base_xyz[:2]
        if np.min(np.hypot(path[:, 0], path[:, 1])) < push["min_radius"] or np.hypot(*ahead) < push["min_radius"]:
            continue
        for pitch in pitches:
            q, ok = katana.joints_from_tip(path, pitch, finger)
            if ok.all() and np.max(np.abs(np.diff(q, axis=0))) < 0.5:
                return PushPlan(T_world_object, start, end, pitch, float(gap))
    raise RuntimeError(f"no reachable push for {obj.name} in {push['max_draws']} draws; check configs/scene.yaml")
