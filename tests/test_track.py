"""Tracking: silhouettes, segmentation, likelihood under occlusion, the filter's weights, the motion
models, and ``pushtrack track`` end to end with its bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from predictors.errors import BadInput
from predictors.metrics import errors_and_ranges, metric_points
from predictors.formats.confidence import confidence_path, read_confidence
from predictors.formats.particle_log import read_particle_log
from predictors.formats.tum import read_tum
from predictors.formats.trial import load_trial, trial_dirs
from sim.camera import camera_from_config
from sim.objects import load_object
from tests.conftest import run_cli
from predictors.sampling import effective_sample_size, normalise_log_weights, systematic_resample
from predictors.se3 import apply_motion_about_centre, motion_from_poses
from tracker.observation.likelihood import SilhouetteLikelihood
from tracker.motion import ConstantVelocityMotion, Particles, PhysicsMotion
from tracker.observation.segmentation import Observation, OccluderRenderer, Segmenter, object_mask_from_rgb
from tracker.observation.silhouette import SilhouetteRenderer
from tracker.settings import load_tracking_settings
from predictors.formats.video import read_video, write_video

OBSERVATION = load_tracking_settings().observation  # the shipped segmentation and likelihood
COLOUR = dict(max_chroma_distance=OBSERVATION.max_chroma_distance, min_saturation=OBSERVATION.min_saturation,
              min_value=OBSERVATION.min_value, min_neighbours=OBSERVATION.min_neighbours)


def _frames(trial):
    return read_video(trial.video, n_frames=len(trial.t), width=trial.camera.width, height=trial.camera.height)


@pytest.fixture(scope="module")
def box_trial(box_video_set):
    return load_trial(trial_dirs(box_video_set)[0])


# -- rendering ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["box", "cylinder", "polyflap"])
def test_silhouettes_match_pybullet_tinyrenderer(name, scene_cfg):
    from sim.silhouette_baseline import PybulletSilhouetteRenderer

    obj = load_object(name)
    camera = camera_from_config(scene_cfg["camera"])
    rng = np.random.default_rng(0)
    from predictors.se3 import transform_from_exp

    T = np.stack([transform_from_exp(np.concatenate([[0.2 + 0.05 * rng.normal(), 0.05 * rng.normal(), 0.05],
                                                      rng.normal(size=3)])) for _ in range(6)])
    plain = SilhouetteRenderer(obj.mesh, camera, erosions=0)
    batch = plain.render_batch(T).astype(bool)
    with PybulletSilhouetteRenderer(obj.mesh, camera) as baseline:
        reference = baseline.render_batch(T).astype(bool)
    iou = (batch & reference).sum((1, 2)) / (batch | reference).sum((1, 2))
    assert iou.min() > 0.9, iou  # cv2's fill includes the boundary pixels: a rim of about half a pixel
    # the tracker's renderer erodes that rim: inside the plain fill, and short of it by its boundary only
    ours = SilhouetteRenderer(obj.mesh, camera, erosions=1)
    eroded = ours.render_batch(T).astype(bool)
    interior = np.stack([cv2.erode(b.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3)),
                                   borderValue=1) for b in batch]).astype(bool)
    assert np.array_equal(eroded, interior)
    assert eroded.sum() < batch.sum()
    batch = eroded
    # a crop is the same pixels as the full image
    roi = ours.bounds(T)
    x0, y0, w, h = roi
    assert np.array_equal(ours.render_batch(T, roi), batch[:, y0:y0 + h, x0:x0 + w])
    assert np.array_equal(ours.render(T[0]).astype(bool), batch[0])


# -- segmentation and likelihood ------------------------------------------------------------------------

def test_segmentation_finds_the_object_and_masks_the_arm(box_trial):
    trial = box_trial
    frames = _frames(trial)
    truth = trial.ground_truth()
    renderer = SilhouetteRenderer(trial.mesh, trial.camera, erosions=OBSERVATION.erosions)
    occluders = OccluderRenderer(trial.camera, trial.finger, base_xyz=trial.meta["arm"]["base_xyz"])
    for k in (0, 75, 150):
        mask = object_mask_from_rgb(frames[k], trial.meta["object"]["color"], **COLOUR)
        true = renderer.render(truth[k]).astype(bool)
        assert (mask & true).sum() / (mask | true).sum() > 0.8
        # the arm's drawn silhouette covers the dark arm pixels of the frame (the arm is dark grey)
        arm = occluders.render(trial.T_world_finger[k], trial.joints[k]).astype(bool)
        dark = frames[k].max(axis=2) < 60
        assert (dark & arm).sum() / dark.sum() > 0.8
    black = np.zeros_like(frames[0])
    seg = Segmenter(trial.camera, trial.meta["object"]["color"], **COLOUR, min_pixels=OBSERVATION.min_pixels,
                    dilate=OBSERVATION.occluder_dilation, occluders=occluders)
    assert not seg.observe(black, trial.T_world_finger[0], trial.joints[0]).informative
    assert seg.observe(frames[0], trial.T_world_finger[0], trial.joints[0]).informative


def test_likelihood_is_sound_under_occlusion(box_trial):
    trial = box_trial
    frame = _frames(trial)[0]
    T_true = trial.ground_truth()[0]
    renderer = SilhouetteRenderer(trial.mesh, trial.camera, erosions=OBSERVATION.erosions)
    likelihood = SilhouetteLikelihood(renderer, sharpness=OBSERVATION.sharpness)
    mask = object_mask_from_rgb(frame, trial.meta["object"]["color"], **COLOUR)
    none = np.zeros_like(mask)
    ys, xs = np.nonzero(mask)
    hidden = np.zeros_like(mask)
    hidden[:, : int(np.median(xs))] = True  # an occluder hides the left half of the object
    T = np.stack([T_true, T_true])
    T[1, :3, 3] += np.array([0.01, 0.0, 0.0])  # 1 cm off
    full = likelihood.iou(T, Observation(mask, none, True))
    occluded_known = likelihood.iou(T, Observation(mask & ~hidden, hidden & ~(mask & ~hidden), True))
    occluded_ignored = likelihood.iou(T, Observation(mask & ~hidden, none, True))
    assert full[0] > full[1]
    # with the hidden pixels marked unknown, the true pose keeps (about) its agreement ...
    assert occluded_known[0] > full[0] - 0.1
    # ... while treating them as background would wrongly punish it
    assert occluded_ignored[0] < occluded_known[0] - 0.2
    assert occluded_known[0] > occluded_known[1]
    # no information: the same log-likelihood for every pose
    assert np.all(likelihood.log_likelihood(T, Observation(none, none, False)) == 0)


# -- the filter's arithmetic -----------------------------------------------------------------------------

def test_weights_normalise_and_survive_degenerate_input():
    lw, ok = normalise_log_weights(np.array([0.0, np.log(3.0), -np.inf, np.nan]))
    assert ok and np.exp(lw).sum() == pytest.approx(1.0) and np.exp(lw[1]) == pytest.approx(0.75)
    lw, ok = normalise_log_weights(np.array([-np.inf, np.nan, -np.inf]))
    assert not ok and np.allclose(np.exp(lw), 1 / 3)
    lw, ok = normalise_log_weights(np.array([-1e6, -1e6 - 1.0]))  # far below exp's range: still fine
    assert ok and np.exp(lw).sum() == pytest.approx(1.0)
    assert effective_sample_size(np.full(10, -np.log(10))) == pytest.approx(10.0)


def test_systematic_resampling_is_reproducible_and_follows_the_weights():
    w = np.array([0.5, 0.25, 0.25, 0.0])
    a = systematic_resample(w, np.random.default_rng(3))
    b = systematic_resample(w, np.random.default_rng(3))
    assert np.array_equal(a, b)
    counts = np.bincount(systematic_resample(np.repeat(w, 25) / 25, np.random.default_rng(1)) // 25, minlength=4)
    assert counts.tolist() == [50, 25, 25, 0]


# -- motion models ----------------------------------------------------------------------------------------

class _GaussianExpert:
    """A known density over q: N(mu, s²) per axis (stands in for a density expert in a unit test)."""

    def __init__(self, mu, s):
        self.mu, self.s = np.asarray(mu, float), float(s)

    def log_density_near(self, T, T_prev, Tf, q, *, T_world_object_mean, T_world_finger=None):
        return -0.5 * np.sum(((q - self.mu) / self.s) ** 2, axis=-1)

    def apply_motion(self, T, q):
        return apply_motion_about_centre(T, q, np.zeros(3))

    def most_likely_motion(self, T, T_prev, Tf, *, rng, T_world_finger=None, window_scale=1.0):
        return self.mu + 0.001  # slightly off: the candidates must still find the density


def test_physics_motion_samples_the_density_it_is_given():
    mu = np.array([0.003, -0.001, 0.0, 0.0, 0.0, 0.01])
    expert = _GaussianExpert(mu, 0.001)
    motion = PhysicsMotion(expert, np.zeros(3), n_candidates=64, sigma_translation=0.002, sigma_rotation=0.002)
    n = 400
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    particles = Particles(T, T.copy(), np.full(n, -np.log(n)))
    T_next, log_w = motion.propose(particles, np.eye(4), np.eye(4), rng=np.random.default_rng(0))
    q = motion_from_poses(T, T_next, np.zeros(3))
    assert np.all(log_w == 0)
    assert np.allclose(q.mean(axis=0), mu, atol=3e-4)
    assert np.allclose(q.std(axis=0), 0.001, rtol=0.25)


def test_constant_velocity_repeats_the_last_motion():
    c = np.array([0.01, 0.0, 0.0])
    q0 = np.array([0.002, 0.001, 0.0, 0.0, 0.0, 0.05])
    T_prev = np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
    T = apply_motion_about_centre(T_prev, np.broadcast_to(q0, (3, 6)), c)
    motion = ConstantVelocityMotion(c, sigma_translation=0.0, sigma_rotation=0.0)
    T_next, _ = motion.propose(Particles(T, T_prev, np.full(3, -np.log(3))), np.eye(4), np.eye(4),
                               rng=np.random.default_rng(0))
    assert np.allclose(motion_from_poses(T, T_next, c), q0)


# -- the command ------------------------------------------------------------------------------------------

def test_track_cli_follows_the_box_and_writes_its_files(box_trial, tmp_path):
    out = tmp_path / "track.txt"
    result = run_cli("track", str(box_trial.path), "--particles", "100", "--out", str(out),
                     "--particles-log", str(tmp_path / "p.npz"), "--seed", "1")
    assert result.returncode == 0, result.stderr
    t, T = read_tum(out)
    assert len(T) == len(box_trial.t) and np.all(np.isfinite(T))
    E, _ = errors_and_ranges(T, box_trial.ground_truth(), metric_points(box_trial.mesh))
    assert E.mean() < 0.008 and E.max() < 0.02, (E.mean(), E.max())
    confidence = read_confidence(confidence_path(out))
    assert len(confidence.t) == len(t) and np.all(confidence.informative[1:])
    log = read_particle_log(tmp_path / "p.npz", t=box_trial.t)  # weights summing to 1: the reader checks
    assert log.T_world_object.shape == (len(t), 100, 4, 4)
    # the track is the weighted mean of the logged particles (their positions, exactly)
    np.testing.assert_allclose(np.einsum("kn,kni->ki", log.weights, log.p_world_particles), T[:, :3, 3], atol=1e-8)


def test_track_dropout_is_no_information_and_the_filter_keeps_predicting(box_trial, tmp_path):
    frames = _frames(box_trial)
    dropped = [np.zeros_like(f) if 40 <= k <= 70 else f for k, f in enumerate(frames)]
    video = tmp_path / "dropout.mp4"
    write_video(video, dropped, fps=15)
    camera = tmp_path / "camera.json"
    camera.write_text(json.dumps({"camera": box_trial.camera.to_meta()}))
    out = tmp_path / "track.txt"
    result = run_cli("track", str(box_trial.path), "--video", str(video), "--camera", str(camera),
                     "--particles", "100", "--out", str(out), "--overlay", str(tmp_path / "o.mp4"))
    assert result.returncode == 0, result.stderr
    _, T = read_tum(out)
    assert np.all(np.isfinite(T))
    confidence = read_confidence(confidence_path(out))
    assert not np.any(confidence.informative[40:71]) and np.all(confidence.confidence[40:71] == 0)
    assert np.all(confidence.informative[71:])
    E, _ = errors_and_ranges(T, box_trial.ground_truth(), metric_points(box_trial.mesh))
    assert E[100:].max() < 0.02  # found again after the dropout
    assert len(read_video(tmp_path / "o.mp4", n_frames=len(frames), width=320, height=240)) == len(frames)
    # written atomically, and as readable as the track (a bare temporary file is private)
    assert (tmp_path / "o.mp4").stat().st_mode & 0o777 == out.stat().st_mode & 0o777
    assert not list(tmp_path.glob(".o*"))


def test_track_open_loop_needs_no_video(box_trial, tmp_path):
    out = tmp_path / "open.txt"
    result = run_cli("track", str(box_trial.path), "--no-observe", "--particles", "20", "--out", str(out))
    assert result.returncode == 0, result.stderr
    _, T = read_tum(out)
    assert len(T) == len(box_trial.t) and np.all(np.isfinite(T))


def test_track_bad_input_exits_2_with_one_line(box_trial, tmp_path):
    frames = _frames(box_trial)
    short = tmp_path / "short.mp4"
    write_video(short, frames[:100], fps=15)
    junk = tmp_path / "junk.mp4"
    junk.write_text("not a video\n")
    no_k = tmp_path / "nok.json"
    meta = box_trial.camera.to_meta()
    del meta["K"]
    no_k.write_text(json.dumps(meta))
    cases = [(["--video", str(short)], "has 100 frames, but finger.txt has 151"),
             (["--video", str(junk)], "cannot read the video"),
             (["--camera", str(no_k)], "camera has no 'K'"),
             (["--motion", "magic"], "--motion"),
             (["--particles", "0"], "--particles")]
    for extra, message in cases:
        out = tmp_path / "never.txt"
        result = run_cli("track", str(box_trial.path), "--out", str(out), *extra)
        assert result.returncode == 2, (extra, result.stderr)
        assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
        assert not out.exists()


def test_read_video_rejects_frames_of_the_wrong_size(box_trial, tmp_path):
    frames = [cv2.resize(f, (160, 120)) for f in _frames(box_trial)[:5]]
    path = tmp_path / "small.mp4"
    write_video(path, frames, fps=15)
    with pytest.raises(BadInput, match="frames are 160x120"):
        read_video(path, n_frames=5, width=320, height=240)


def test_systematic_resampling_matches_filterpys_given_the_same_offset():
    """Ours is filterpy's algorithm; only the source of its one random offset differs (an explicit generator)."""
    from filterpy.monte_carlo import systematic_resample as filterpy_systematic_resample

    w = np.random.default_rng(5).dirichlet(np.ones(50))
    state = np.random.get_state()
    try:
        np.random.seed(11)
        expected = filterpy_systematic_resample(w)
        np.random.seed(11)
        offset = np.random.random()
    finally:
        np.random.set_state(state)

    class SameOffset:  # a generator whose one draw is filterpy's offset
        def random(self) -> float:
            return offset

    np.testing.assert_array_equal(systematic_resample(w, SameOffset()), expected)
