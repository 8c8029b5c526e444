"""The compiled surface contact and energy (predictors/physics/surface_kernels.py) against plain references."""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from predictors.formats.trial import FingerGeometry
from predictors.physics import PhysicsExpert, load_physics_config
from predictors.physics.finger_contact import FingerContact
from predictors.se3 import transform_from_exp

FINGER = FingerGeometry(shape="sphere_rod", tip_radius=0.015, rod_radius=0.0025, rod_length=0.1)
MESHES = {"box": trimesh.creation.box(extents=(0.1, 0.07, 0.05)),
          "cylinder": trimesh.creation.cylinder(radius=0.035, height=0.1, sections=48)}


def reference_contact(contact: FingerContact, T_world_object: np.ndarray, T_world_finger: np.ndarray):
    """FingerContact.contact as it was written with a k-d tree: the deepest sphere among those found within
    their bound, the tip's bound at the last sample when none is."""
    tree = cKDTree(contact.p_object_surface)
    p_world_spheres = contact.p_finger_centres @ T_world_finger[:3, :3].T + T_world_finger[:3, 3]
    n = len(T_world_object)
    best, index = np.full(n, -np.inf), np.full(n, -1)
    for j, p in enumerate(p_world_spheres):
        x = np.einsum("nji,nj->ni", T_world_object[:, :3, :3], p - T_world_object[:, :3, 3])  # object frame
        d, i = tree.query(x, distance_upper_bound=contact._bound[j])
        found = np.isfinite(d)
        i = np.minimum(i, len(contact.p_object_surface) - 1)
        outside = np.einsum("ni,ni->n", x - contact.p_object_surface[i], contact.n_object_surface[i]) >= 0
        depth = contact.radii[j] - np.where(outside, d, -d)
        deeper = found & (depth > best)
        best, index = np.where(deeper, depth, best), np.where(deeper, i, index)
    none = index < 0
    best[none], index[none] = contact.radii[0] - contact._bound[0], len(contact.p_object_surface) - 1
    return best, index


def poses_near_the_finger(rng: np.random.Generator, n: int, spread: float) -> np.ndarray:
    """Object poses about the origin, translated and turned by up to about ``spread`` (m, and rad / 10)."""
    xi = np.concatenate([rng.normal(scale=spread * 10, size=(n, 3)), rng.normal(scale=spread, size=(n, 3))], axis=1)
    return transform_from_exp(xi)


def test_the_grid_finds_the_k_d_trees_nearest_samples():
    rng = np.random.default_rng(0)
    for name, mesh in MESHES.items():
        contact = FingerContact(mesh, FINGER)
        half = float(mesh.bounds[1, 0])
        # the tip from 12 mm inside to 12 mm beyond the +x face, at two heights; the rod above it
        for x in (half + 0.003, half + 0.014, half + 0.027):
            for z in (-0.01, 0.02):
                T_world_finger = np.eye(4)
                T_world_finger[:3, 3] = (x, 0.004, z)
                T = poses_near_the_finger(rng, 40, 0.004)
                depth, p, n = contact.contact(T, T_world_finger)
                depth_ref, index_ref = reference_contact(contact, T, T_world_finger)
                np.testing.assert_array_equal(depth, depth_ref, err_msg=name)
                np.testing.assert_array_equal(p, contact.p_object_surface[index_ref], err_msg=name)
                np.testing.assert_array_equal(n, contact.n_object_surface[index_ref], err_msg=name)


def test_the_compiled_energy_is_numpys_to_rounding():
    rng = np.random.default_rng(1)
    config = dataclasses.replace(load_physics_config(), finger_model="surface", C_ff=2.0, finger_contact=0.005)
    for name in ("cylinder",):  # its grid is the contact test's (one per process and surface sample)
        mesh = MESHES[name]
        expert = PhysicsExpert(mesh, FINGER, config=config, n_particles=64)
        # the object resting on the table, the finger touching its +x face
        T0 = np.eye(4)
        T0[2, 3] = -float(mesh.bounds[0, 2])
        T_world_finger = np.eye(4)
        T_world_finger[:3, 3] = (float(mesh.bounds[1, 0]) + 0.014, 0.0, T0[2, 3])
        T_world_finger_next = T_world_finger.copy()
        T_world_finger_next[0, 3] -= 0.003
        T = T0 @ poses_near_the_finger(rng, 30, 0.002)
        T_prev = T0 @ poses_near_the_finger(rng, 30, 0.002)
        q = np.concatenate([rng.normal(scale=0.003, size=(30, 5, 3)), rng.normal(scale=0.05, size=(30, 5, 3))], -1)
        subset = expert.relevant_particles(T0, T_world_finger_next, reach=0.03)
        for kwargs in ({}, {"T_world_finger": T_world_finger}, {"T_world_finger": T_world_finger, "subset": subset}):
            E = expert.energy(T, T_prev, T_world_finger_next, q, **kwargs)
            E_numpy = expert.energy(T, T_prev, T_world_finger_next, q, compiled=False, **kwargs)
            assert E.shape == (30, 5)
            np.testing.assert_allclose(E, E_numpy, rtol=1e-12, atol=1e-12, err_msg=name)
        # the candidates span contact and no contact, and both frictions: the comparison covers every branch
        depth, _, _ = expert.surface_contact.contact(expert.apply_motion(T[:, None], q), T_world_finger_next)
        assert np.any(depth > 0) and np.any(depth < -config.finger_contact)
