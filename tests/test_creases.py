"""The internal-edge (crease) term of the observation model (tracker/observation/creases.py)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import trimesh

from predictors.se3 import rotation_from_rotvec
from predictors.formats.trial import load_trial
from tracker.observation.creases import CreaseLikelihood, crease_samples_from_mesh, edge_distance_from_rgb
from predictors.formats.video import read_video

SAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "sample" / "trial_0000"
# the term as configs/tracking.yaml's creases section ships it (the assertions below use weight 4, cap 4)
CREASES = dict(weight=4.0, cap=4.0, prior_samples=4.0, min_angle=np.radians(30.0), spacing=0.002, canny_low=20,
               canny_high=50)


def test_a_box_creases_are_its_twelve_edges_and_a_cylinder_only_its_rims():
    half = np.array([0.05, 0.035, 0.025])
    p, na, nb = crease_samples_from_mesh(trimesh.creation.box(extents=2 * half), min_angle=np.radians(30.0),
                                         spacing=0.002)
    # on an edge: two of the three coordinates at a face (the triangulation's diagonals are flat, left out)
    on_faces = np.isclose(np.abs(p), half, atol=1e-9).sum(axis=1)
    assert np.all(on_faces >= 2)
    assert len(p) == 4 * sum(int(np.ceil(2 * h / 0.002)) for h in half)
    assert np.allclose(np.einsum("si,si->s", na, nb), 0.0, atol=1e-9)  # faces at right angles

    p, _, _ = crease_samples_from_mesh(trimesh.creation.cylinder(radius=0.035, height=0.1, sections=32),
                                       min_angle=np.radians(30.0), spacing=0.002)
    assert len(p) > 0
    assert np.allclose(np.abs(p[:, 2]), 0.05)  # the two rims; the side's facets meet at 11.25°, left out
    r = np.linalg.norm(p[:, :2], axis=1)
    assert np.all((r > 0.035 * np.cos(np.pi / 32) - 1e-9) & (r < 0.035 + 1e-9))


def test_the_edge_distance_is_zero_on_an_edge_and_truncated_far_from_it():
    rgb = np.full((60, 80, 3), 40, np.uint8)
    cv2.rectangle(rgb, (20, 15), (59, 44), (200, 200, 200), thickness=-1)
    d = edge_distance_from_rgb(rgb, low=20, high=50, cap=4.0)
    assert d.dtype == np.float32 and d.shape == (60, 80)
    assert d[15, 40] <= 1.0 and d[30, 20] <= 1.0  # on the rectangle's border
    assert d[30, 40] == 4.0 and d[2, 2] == 4.0  # its middle and the corner of the image: no edge near


def test_the_true_pose_of_a_recorded_box_fits_the_frame_s_edges_best():
    trial = load_trial(SAMPLE)
    frame = read_video(trial.video, n_frames=1, width=trial.camera.width, height=trial.camera.height)[0]
    T = trial.ground_truth()[0]
    creases = CreaseLikelihood(trial.mesh, trial.camera, **CREASES)
    distance = creases.edge_distance(frame)
    # tilting along the line of sight changes the silhouette little; it moves the box's top edges
    view = T[:3, 3] - trial.camera.T_world_camera[:3, 3]
    view[2] = 0.0
    view /= np.linalg.norm(view)
    poses = [T]
    for degrees in (4.0, 8.0):
        tilted = T.copy()
        tilted[:3, :3] = rotation_from_rotvec(np.radians(degrees) * np.cross([0.0, 0.0, 1.0], view)) @ T[:3, :3]
        poses.append(tilted)
    shifted = T.copy()
    shifted[:3, 3] += 0.003 * view
    poses.append(shifted)
    d = creases.mean_distance(np.stack(poses), distance, np.zeros(distance.shape, bool))
    assert d[0] < 0.6
    assert d[0] < d[1] < d[2] and d[0] < d[3]
    assert np.allclose(creases.log_likelihood(np.stack(poses), distance, np.zeros(distance.shape, bool)), -4.0 * d)


def test_hidden_pixels_are_not_counted():
    trial = load_trial(SAMPLE)
    frame = read_video(trial.video, n_frames=1, width=trial.camera.width, height=trial.camera.height)[0]
    T = trial.ground_truth()[0]
    creases = CreaseLikelihood(trial.mesh, trial.camera, **CREASES)
    far = np.full((trial.camera.height, trial.camera.width), 4.0, np.float32)  # no edge anywhere
    everything = np.ones(far.shape, bool)
    # with every pixel hidden only the prior remains: half the cap, whatever the pose
    assert np.isclose(creases.mean_distance(T[None], far, everything)[0], 2.0)
    assert np.isclose(creases.mean_distance(T[None], creases.edge_distance(frame), everything)[0], 2.0)
    # with nothing hidden and no edge, the visible samples pull it towards the cap
    assert creases.mean_distance(T[None], far, ~everything)[0] > 3.5
