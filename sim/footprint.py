"""A flat object's collision shape for Bullet: its footprint cut into convex pieces of at most four corners.

Bullet touches a flat object down at the corners of its contact manifold, and a manifold keeps at most four
points. A convex mesh collides by GJK, one new point per step: a hexagon on the ground rested on three
collinear points; with separating-axis (SAT) features a hexagon keeps 4 of its 6 corners, unevenly loaded,
and a 128-cornered ellipse 4 arbitrary ones (measured, docs/import.md). So a footprint is cut into pieces of
at most four corners each — a "ladder" of chords across a convex outline, after an ear-clipping
triangulation merged into convex parts (Hertel–Mehlhorn) for a non-convex one — and every corner of the
outline supports the object. A sampled smooth outline (more than six corners) would stand on a ring of
dozens of redundant contacts whose loads Bullet's solver shares out differently at each step size (on the
ellipses' 128 corners a file's mean error moved 0.6 mm between 240 and 1000 Hz); it stands on four of its
corners instead, and a separate piece of its whole outline, just clear of the ground, is the wall the probe
touches. Either way the object stands on a few corners of its outline, not on its whole bottom face as a
real flat object does: it turns too little (docs/import.md measures it).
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


def ladder(corners: np.ndarray) -> list[np.ndarray]:
    """A convex polygon (array, shape (N, 2), counter-clockwise) cut by chords into pieces of at most four
    corners: chord k joins corner k and corner N-1-k, so every corner of the polygon is a piece's corner."""
    n = len(corners)
    if n <= 4:
        return [corners]
    pieces = []
    k = 0
    while True:
        i, j = k, n - 1 - k  # this chord's ends; the next chord is (k+1, n-2-k)
        if j - i <= 3:
            pieces.append(corners[list(range(i, j + 1))])
            return pieces
        pieces.append(corners[[i, i + 1, j - 1, j]])
        k += 1


def convex_pieces(footprint: Footprint) -> list[np.ndarray]:
    """The footprint cut into convex pieces of at most four corners, each array, shape (K, 2), K ≤ 4."""
    xy = footprint.outline
    parts = [xy] if footprint.convex else [xy[part] for part in convex_parts(xy)]
    return [piece for part in parts for piece in ladder(part)]


def rectangle(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """A four-cornered piece that is a rectangle as (centre (2,), half extents (2,), yaw), else None."""
    if len(corners) != 4:
        return None
    edges = np.roll(corners, -1, axis=0) - corners
    scale = float(np.linalg.norm(edges, axis=1).max())
    if np.abs(np.einsum("ij,ij->i", edges, np.roll(edges, -1, axis=0))).max() > TOLERANCE * scale ** 2:
        return None
    yaw = float(np.arctan2(edges[0, 1], edges[0, 0]))
    half = np.array([np.linalg.norm(edges[0]), np.linalg.norm(edges[1])]) / 2
    return corners.mean(axis=0), half, yaw


def stands_on_some_corners(footprint: Footprint, smooth_corners: int = SMOOTH_SUPPORT_CORNERS) -> bool:
    """Whether :func:`support_pieces` stands the footprint on some of its corners only (then the object needs a
    separate wall piece)."""
    n = len(footprint.outline)
    return footprint.convex and n > MAX_SUPPORT_CORNERS and smooth_corners < n


def support_pieces(footprint: Footprint, smooth_corners: int = SMOOTH_SUPPORT_CORNERS) -> list[np.ndarray]:
    """The pieces the object stands on, each array, shape (K, 2), K ≤ 4: :func:`convex_pieces`, except that a
    convex outline of more than MAX_SUPPORT_CORNERS corners stands on ``smooth_corners`` of them (on all if it has
    no more),
    evenly spread by arc length from its first corner (an ellipse sampled from +x: the ends of its axes)."""
    xy = footprint.outline
    if not stands_on_some_corners(footprint, smooth_corners):
        return convex_pieces(footprint)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    perimeter = arc[-1] + float(np.linalg.norm(xy[0] - xy[-1]))
    wanted = np.arange(smooth_corners) * perimeter / smooth_corners
    keep = np.unique(np.abs(arc[None, :] - wanted[:, None]).argmin(axis=1))
    return ladder(xy[keep])
