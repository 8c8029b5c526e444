"""A flat object's collision shape for Bullet: the corners it stands on, and the walls the probe touches.

A flat object stands on a plane at more than three points, so which point carries how much of its weight
is not fixed by statics. Bullet's rigid contacts leave that share to its iterative solver: a rectangle at
rest put 1.68 and 2.24 N on its diagonal pairs of corners, a hexagon 0.0-1.8 N on its corners, and how
much of the weight a corner carries sets how much friction it resists turning with — so a push turned the
object differently at each step size (a file's mean error moved 0.1-0.3 mm between 240 and 1000 Hz on the
rectangles and ellipses, 0.01 mm on the statically determinate triangles; docs/import.md). So the object
stands on one small sphere at each support corner, and the ground is compliant (sim/imported.py: a stiff
spring and damper per contact), which makes the share determinate: every corner's spring compresses as the
rigid object's pose says, equal loads at rest on a symmetric outline, at any step size. Every corner of an
outline of at most six supports it (the MIT shapes' rectangles, triangles and hexagon; a non-convex outline
on all its corners); a sampled smooth outline (the ellipses' 128 corners) on four of them, evenly spread by
arc length, as a ring of 128 contacts is slow (27x) for no gain. The walls the probe touches are the
outline's convex parts (one for a convex outline; Hertel–Mehlhorn over an ear-clipping triangulation for a
non-convex one), just clear of the ground. Either way the object stands on a few corners of its outline,
not on its whole bottom face as a real flat object does: it turns too little (docs/import.md measures it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

#: Relative tolerance of "flat" and "vertical": a fraction of the object's size.
TOLERANCE = 1e-6
#: A convex outline of at most this many corners stands on all of them (the MIT shapes' rectangles,
#: triangles and hexagon) ...
MAX_SUPPORT_CORNERS = 6
#: ... one of more corners (a sampled smooth outline: the ellipses' 128) on this many, evenly spread along it.
SMOOTH_SUPPORT_CORNERS = 4


class NotAPrism(ValueError):
    """The mesh is not a vertical prism with one outline (the message says why)."""


@dataclass(frozen=True)
class Footprint:
    """A vertical prism: a simple outline extruded between two heights.

    Attributes:
        outline: array, shape (N, 2), the corners counter-clockwise, no collinear ones.
        z_min, z_max: the bottom and top heights in the object frame.
    """

    outline: np.ndarray
    z_min: float
    z_max: float

    @property
    def convex(self) -> bool:
        return bool(np.all(_turns(self.outline) > 0))


def _turns(xy: np.ndarray) -> np.ndarray:
    """The cross product at each corner, array, shape (N,): > 0 where a counter-clockwise outline turns left."""
    a, b = np.roll(xy, 1, axis=0), np.roll(xy, -1, axis=0)
    return (xy[:, 0] - a[:, 0]) * (b[:, 1] - xy[:, 1]) - (xy[:, 1] - a[:, 1]) * (b[:, 0] - xy[:, 0])


def _signed_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _loops(edges: np.ndarray) -> list[list[int]]:
    """Chain undirected boundary edges (array, shape (E, 2)) into closed loops of vertex indices."""
    neighbours: dict[int, list[int]] = {}
    for a, b in edges:
        neighbours.setdefault(int(a), []).append(int(b))
        neighbours.setdefault(int(b), []).append(int(a))
    if any(len(n) != 2 for n in neighbours.values()):
        raise NotAPrism("its bottom face's outline touches itself")
    loops, seen = [], set()
    for start in neighbours:
        if start in seen:
            continue
        loop, previous, current = [start], None, start
        seen.add(start)
        while True:
            a, b = neighbours[current]
            following = b if a == previous else a
            if following == start:
                break
            loop.append(following)
            seen.add(following)
            previous, current = current, following
        loops.append(loop)
    return loops


def _face_outline(mesh: trimesh.Trimesh, at_level: np.ndarray) -> np.ndarray:
    """The one outline of the faces whose three corners are all ``at_level`` (counter-clockwise, simplified)."""
    faces = mesh.faces[np.all(at_level[mesh.faces], axis=1)]
    if len(faces) == 0:
        raise NotAPrism("it has no flat bottom or top face")
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    loops = _loops(unique[counts == 1])
    if len(loops) != 1:
        raise NotAPrism(f"its bottom face has {len(loops)} outlines (holes or several parts)")
    xy = mesh.vertices[loops[0], :2]
    if _signed_area(xy) < 0:
        xy = xy[::-1]
    scale = float(np.ptp(xy, axis=0).max())
    keep = np.abs(_turns(xy)) > TOLERANCE * scale ** 2
    return xy[keep]


def footprint_of(mesh: trimesh.Trimesh) -> Footprint:
    """The outline of a mesh that is a vertical prism (a flat footprint extruded along z).

    Raises:
        NotAPrism: vertices at more than two heights, no single outline, or top and bottom differ.
    """
    z = mesh.vertices[:, 2]
    z_min, z_max = float(z.min()), float(z.max())
    scale = float(np.ptp(mesh.vertices, axis=0).max())
    bottom, top = np.abs(z - z_min) <= TOLERANCE * scale, np.abs(z - z_max) <= TOLERANCE * scale
    if z_max - z_min <= TOLERANCE * scale or not np.all(bottom | top):
        raise NotAPrism("its vertices are not all on two heights")
    lower, upper = _face_outline(mesh, bottom), _face_outline(mesh, top)
    same = len(lower) == len(upper) and np.allclose(np.sort(lower, axis=0), np.sort(upper, axis=0),
                                                    atol=TOLERANCE * scale)
    if not same:
        raise NotAPrism("its top and bottom outlines differ (the sides are not vertical)")
    return Footprint(outline=lower, z_min=z_min, z_max=z_max)


def _inside_triangle(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    def side(u, v, w):
        return (v[0] - u[0]) * (w[..., 1] - u[1]) - (v[1] - u[1]) * (w[..., 0] - u[0])

    return (side(a, b, p) >= 0) & (side(b, c, p) >= 0) & (side(c, a, p) >= 0)


def ear_clipping(xy: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangles (indices into ``xy``, counter-clockwise) of a simple counter-clockwise polygon."""
    index = list(range(len(xy)))
    triangles = []
    while len(index) > 3:
        for k in range(len(index)):
            i, j, l = index[k - 1], index[k], index[(k + 1) % len(index)]
            a, b, c = xy[i], xy[j], xy[l]
            if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) <= 0:
                continue  # a reflex corner is no ear
            others = [m for m in index if m not in (i, j, l)]
            if others and _inside_triangle(xy[others], a, b, c).any():
                continue
            triangles.append((i, j, l))
            del index[k]
            break
        else:
            raise NotAPrism("its outline intersects itself")
    triangles.append(tuple(index))
    return triangles


def convex_parts(xy: np.ndarray) -> list[list[int]]:
    """Hertel–Mehlhorn: an ear-clipping triangulation with every diagonal removed that leaves both sides
    convex. At most four times the fewest convex parts; each part's indices counter-clockwise."""
    parts = [list(t) for t in ear_clipping(xy)]
    merged = True
    while merged:
        merged = False
        for a in range(len(parts)):
            for b in range(a + 1, len(parts)):
                joined = _join(parts[a], parts[b])
                if joined is not None and np.all(_turns(xy[joined]) > 0):
                    parts[a] = joined
                    del parts[b]
                    merged = True
                    break
            if merged:
                break
    return parts


def _join(p: list[int], q: list[int]) -> list[int] | None:
    """Two counter-clockwise polygons sharing one edge, as one (or None when they share none)."""
    for i in range(len(p)):
        u, v = p[i], p[(i + 1) % len(p)]
        for j in range(len(q)):
            if q[j] == v and q[(j + 1) % len(q)] == u:
                # walk p from v round to u, then q from u round to v
                rest_p = p[i + 1:] + p[:i + 1]  # starts at v, ends at u
                rest_q = q[j + 1:] + q[:j + 1]  # starts at u, ends at v
                return rest_p + rest_q[1:-1]
    return None


def wall_pieces(footprint: Footprint) -> list[np.ndarray]:
    """The footprint as convex pieces (the whole outline when it is convex), each array, shape (K, 2)."""
    xy = footprint.outline
    return [xy] if footprint.convex else [xy[part] for part in convex_parts(xy)]


def support_corners(footprint: Footprint, smooth_corners: int = SMOOTH_SUPPORT_CORNERS) -> np.ndarray:
    """The corners the object stands on, array, shape (K, 2): all of them, except that a convex outline of more
    than MAX_SUPPORT_CORNERS corners stands on ``smooth_corners`` of them (on all if it has no more), evenly
    spread by arc length from its first corner (an ellipse sampled from +x: the ends of its axes)."""
    xy = footprint.outline
    n = len(xy)
    if not (footprint.convex and n > MAX_SUPPORT_CORNERS and smooth_corners < n):
        return xy
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    perimeter = arc[-1] + float(np.linalg.norm(xy[0] - xy[-1]))
    wanted = np.arange(smooth_corners) * perimeter / smooth_corners
    return xy[np.unique(np.abs(arc[None, :] - wanted[:, None]).argmin(axis=1))]
