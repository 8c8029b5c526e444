"""The shading term of the observation model (tracker/observation/shading.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from predictors.formats.trial import load_trial
from predictors.formats.video import read_video
from predictors.se3 import rotation_from_rotvec
from tracker.observation.segmentation import object_mask_from_rgb
from tracker.observation.shading import ShadingLikelihood, brightness_from_rgb, surface_samples_from_mesh

SAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "sample" / "trial_0000"
SHADING = dict(weight=0.3, cap=30.0, prior_samples=4.0, spacing=0.004)


def test_surface_samples_cover_each_face_by_its_area_and_are_deterministic():
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.15))
    p, n = surface_samples_from_mesh(box, spacing=0.005)
    q, _ = surface_samples_from_mesh(box, spacing=0.005)
    np.testing.assert_array_equal(p, q)
    # on the surface, with their face's outward normal
    assert np.abs(np.abs(p) - [0.025, 0.025, 0.075]).min(axis=1).max() < 1e-12
    np.testing.assert_allclose(np.einsum("si,si->s", p, n), np.abs(p @ np.abs(n).T).diagonal(), atol=1e-12)
    # a long side holds three times a square end's samples
    side, end = np.sum(n[:, 0] > 0.5), np.sum(n[:, 2] > 0.5)
    assert abs(side / end - 3.0) < 0.1


def _sample_frame():
    trial = load_trial(SAMPLE)
    frame = read_video(trial.video, n_frames=1, width=trial.camera.width, height=trial.camera.height)[0]
    mask = object_mask_from_rgb(frame, np.asarray(trial.meta["object"]["color"]), max_chroma_distance=0.18,
                                min_saturation=40, min_value=25, min_neighbours=3)
    return trial, frame, mask


def test_the_true_pose_of_a_recorded_box_is_the_most_evenly_lit():
    trial, frame, mask = _sample_frame()
    T = trial.ground_truth()[0]
    shading = ShadingLikelihood(trial.mesh, trial.camera, **SHADING)
    poses = [T]
    for rotvec in ([0.0, 0.0, np.pi / 4], [0.3, 0.0, 0.0], [0.0, 0.3, 0.0]):
        turned = T.copy()
        turned[:3, :3] = rotation_from_rotvec(np.asarray(rotvec)) @ T[:3, :3]
        poses.append(turned)
    d = shading.mean_deviation(np.stack(poses), brightness_from_rgb(frame), mask, np.zeros(mask.shape, bool))
    assert d[0] < 3.0
    assert np.all(d[1:] > d[0] + 1.0)
    ll = shading.log_likelihood(np.stack(poses), brightness_from_rgb(frame), mask, np.zeros(mask.shape, bool))
    np.testing.assert_allclose(ll, -0.3 * d)


def test_an_evenly_lit_frame_costs_nothing_and_hidden_pixels_leave_the_prior():
    trial, frame, mask = _sample_frame()
    T = trial.ground_truth()[0]
    shading = ShadingLikelihood(trial.mesh, trial.camera, **SHADING)
    flat = np.full(mask.shape, 80.0, np.float32)
    nothing_hidden = np.zeros(mask.shape, bool)
    # every plane equally bright: no deviation, only the prior's samples at half the cap
    d = shading.mean_deviation(T[None], flat, mask, nothing_hidden)[0]
    counted = shading._seen(T[None], flat, mask, nothing_hidden)[0].sum()
    assert counted > 50
    assert np.isclose(d, 15.0 * 4.0 / (counted + 4.0))
    # everything hidden: the prior alone, whatever the frame
    assert np.isclose(shading.mean_deviation(T[None], brightness_from_rgb(frame), mask, ~nothing_hidden)[0], 15.0)
