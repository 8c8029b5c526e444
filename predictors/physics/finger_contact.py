"""The finger's contact with the object measured on the object's surface, not on its particles.

E_r (eq. 17) and friction with the finger, written over the expert's particles, depend on where those
particles happen to lie: with 128–256 particles the finger's tip (r 1.5 cm) covers less than one surface
particle at a time, so a candidate that merely spins an upright cylinder about its axis — which moves no
surface — changes E_r by moving particles out of the finger (on a seed-100 cylinder trial, at its true
translation, by 1.7–2.6 over ±6° of spin, i.e. 170–260 kT, against 0.01 for the friction terms). Here the finger is a few spheres and
the object a dense surface sample with normals: the contact is the finger sphere that reaches deepest,
its depth the penetration, and the object's surface point nearest it the material point that slides
against the finger. Both are then the same for any motion that leaves the surface where it was.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import trimesh

from predictors.geometry import points_on_surface
from predictors.formats.trial import FingerGeometry
from predictors.physics import surface_kernels


def spheres_from_finger(finger: FingerGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The finger as spheres in its own frame.

    ``sphere_rod``: the tip, and the rod as spheres of its radius every rod radius along +z.
    ``cylinder``: spheres of the probe's radius every half radius along its axis (its flat ends are
    rounded; it pushes with its side).

    Returns:
        p_finger_centres: array, shape (J, 3). radii: array, shape (J,). pushes: array, shape (J,), bool:
        the spheres that push (the tip, or the whole probe), as against the rod, which only must not cut in.
    """
    if finger.shape == "sphere_rod":
        z = np.arange(finger.rod_radius, finger.rod_length + 1e-9, finger.rod_radius)
        centres = np.concatenate([[[0.0, 0.0, 0.0]], np.stack([0 * z, 0 * z, z], axis=1)])
        radii = np.concatenate([[finger.tip_radius], np.full(len(z), finger.rod_radius)])
        return centres, radii, np.arange(len(radii)) == 0
    half = max(finger.length / 2.0 - finger.radius, 0.0)
    z = np.arange(-half, half + 1e-9, finger.radius / 2.0) if half > 0 else np.zeros(1)
    return np.stack([0 * z, 0 * z, z], axis=1), np.full(len(z), finger.radius), np.ones(len(z), bool)


def surface_samples(mesh: trimesh.Trimesh, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A dense, fixed surface sample (by area) and the mesh's vertices, with outward normals.

    Drawn from its own fixed seed: the contact geometry is part of the object, not of a run.

    Returns:
        p_object_surface: array, shape (n + V, 3). n_object_surface: array, shape (n + V, 3).
    """
    points, face = points_on_surface(mesh, n, rng=np.random.default_rng(0))
    # the mesh's own vertices too, so edges and corners are where the mesh puts them
    return (np.concatenate([points, np.asarray(mesh.vertices, dtype=float)]),
            np.concatenate([np.asarray(mesh.face_normals, dtype=float)[face],
                            np.asarray(mesh.vertex_normals, dtype=float)]))


class FingerContact:
    """Depth and sliding of the finger against the object's surface.

    Args:
        mesh: the object's watertight mesh, in its frame.
        finger: the finger.
        n_surface: surface samples (spacing about sqrt(area / n)).
        max_gap: metres: farther from the surface than this, a finger sphere is reported at this gap
            (it only matters whether it is in contact).
        rod_gap: the same for the rod's spheres (the rod only has to stay out of the object).
    """

    def __init__(self, mesh: trimesh.Trimesh, finger: FingerGeometry, *, n_surface: int = 6000,
                 max_gap: float = 0.01, rod_gap: float = 0.001) -> None:
        self.p_finger_centres, self.radii, pushes = spheres_from_finger(finger)
        self.p_object_surface, self.n_object_surface = surface_samples(mesh, n_surface)
        self.max_gap = float(max_gap)
        self.rod_gap = float(rod_gap)
        self._bound = self.radii + np.where(pushes, self.max_gap, self.rod_gap)
        # the compiled look-up's grid (predictors/physics/surface_kernels.py), shared by every contact of the
        # same surface sample and bounds in this process
        self.grid = _grid_for(self.p_object_surface, float(self._bound.max()))

    def grid_arguments(self) -> tuple:
        """The look-up's arguments of the compiled kernels, after the finger's spheres (world, (J, 3)):
        radii, bounds, the grid's arrays, the samples and their normals."""
        g = self.grid
        return (self.radii, self._bound, g.origin, g.cell, g.dims, g.lower, g.box, g.starts, g.members, g.reach,
                self.p_object_surface, self.n_object_surface)

    def contact(self, T_world_object_next: np.ndarray, T_world_finger_next: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The deepest finger sphere's contact for each candidate pose.

        Args:
            T_world_object_next: array, shape (..., 4, 4), the object after each candidate motion.
            T_world_finger_next: array, shape (4, 4), the finger then.

        Returns:
            depth: array, shape (...), metres, positive when the finger is inside the object.
            p_object_contact: array, shape (..., 3), the object's surface point nearest that sphere.
            n_object_contact: array, shape (..., 3), its outward normal, object frame.
        """
        T = np.asarray(T_world_object_next, dtype=float)
        Tf = np.asarray(T_world_finger_next, dtype=float)
        if Tf.ndim > 2:  # one finger pose broadcast over many object poses (a particle filter's chunks)
            flat = Tf.reshape(-1, 16)
            if not np.all(flat == flat[0]):
                raise ValueError("FingerContact.contact takes one finger pose")
            Tf = flat[0].reshape(4, 4)
        p_world_spheres = self.p_finger_centres @ Tf[:3, :3].T + Tf[:3, 3]  # (J, 3)
        # Each sphere is looked up only within its radius plus a gap (beyond, only "not touching" matters):
        # the tip within max_gap, so friction can act on poses off by millimetres; the thin rod within
        # rod_gap, as a constraint only. Compiled (predictors/physics/surface_kernels.py): the same nearest
        # samples as a k-d tree query with that distance bound.
        T_flat = T.reshape(-1, 4, 4)
        depth = np.empty(len(T_flat))
        index = np.empty(len(T_flat), dtype=np.int64)
        surface_kernels.contacts(np.ascontiguousarray(T_flat[:, :3, :3]), np.ascontiguousarray(T_flat[:, :3, 3]),
                                 np.ascontiguousarray(p_world_spheres), *self.grid_arguments(), depth, index)
        lead = T.shape[:-2]
        return (depth.reshape(lead), self.p_object_surface[index].reshape(lead + (3,)),
                self.n_object_surface[index].reshape(lead + (3,)))


@lru_cache(maxsize=8)
def _cached_grid(key: bytes, shape: tuple[int, int], bound: float) -> surface_kernels.SurfaceGrid:
    return surface_kernels.SurfaceGrid(np.frombuffer(key, dtype=float).reshape(shape), bound=bound)


def _grid_for(p_surface: np.ndarray, bound: float) -> surface_kernels.SurfaceGrid:
    """The look-up grid of these samples (made once per process for each object: about 0.5 s)."""
    p = np.ascontiguousarray(p_surface, dtype=float)
    return _cached_grid(p.tobytes(), p.shape, bound)


def finger_contact_energy(contact: FingerContact, T_world_object: np.ndarray, T_world_object_next: np.ndarray,
                          T_world_finger: np.ndarray | None, T_world_finger_next: np.ndarray, *, C_r: float,
                          C_ff: float, contact_distance: float) -> np.ndarray:
    """E_r against the finger (eq. 17, one contact) plus friction with the finger.

    ``C_r · depth`` of the deepest finger sphere; and, within ``contact_distance`` of touching,
    ``C_ff ·`` the tangential slide of the object's contact point relative to the finger's translation
    (the "two objects in contact moving in tangential direction" of section III-A).

    Args:
        contact: the finger and surface geometry.
        T_world_object: array, shape (..., 4, 4), the object now (broadcast against the next poses).
        T_world_object_next: array, shape (..., S, 4, 4), after each candidate.
        T_world_finger: array, shape (4, 4), the finger now; None leaves friction out.
        T_world_finger_next: array, shape (4, 4).

    Returns:
        array, shape (..., S).
    """
    depth, s, n = contact.contact(T_world_object_next, T_world_finger_next)
    E = C_r * np.maximum(depth, 0.0)
    if T_world_finger is None or C_ff <= 0:
        return E
    T0 = np.asarray(T_world_object, dtype=float)[..., None, :, :]
    T1 = np.asarray(T_world_object_next, dtype=float)
    p_now = np.einsum("...ij,...j->...i", T0[..., :3, :3], s) + T0[..., :3, 3]
    p_next = np.einsum("...ij,...j->...i", T1[..., :3, :3], s) + T1[..., :3, 3]
    n_world = np.einsum("...ij,...j->...i", T1[..., :3, :3], n)
    step = np.asarray(T_world_finger_next, dtype=float)[..., :3, 3] - np.asarray(T_world_finger, dtype=float)[..., :3, 3]
    rel = (p_next - p_now) - step.reshape(-1, 3)[0]
    tangential = rel - np.einsum("...i,...i->...", rel, n_world)[..., None] * n_world
    slide = np.sqrt(np.einsum("...i,...i->...", tangential, tangential))
    return E + C_ff * np.where(depth > -contact_distance, slide, 0.0)
