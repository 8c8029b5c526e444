"""The file formats of predictors.formats: each writer's file read back by its reader, and each reader's
one-line BadInput (naming the file) on files it cannot use."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from predictors.errors import BadInput
from predictors.formats.camera import read_camera, write_camera
from predictors.formats.confidence import Confidence, confidence_path, read_confidence, write_confidence
from predictors.formats.particle_log import KEYS, ParticleLog, read_particle_log, write_particle_log
from predictors.formats.samples import read_samples, samples_path, write_samples
from predictors.formats.trial import Camera
from predictors.formats.tum import read_tum, write_tum
from predictors.formats.video import read_video, write_video
from predictors.io import read_npz
from predictors.se3 import transform_from_exp


def _poses(rng: np.random.Generator, *shape: int) -> np.ndarray:
    return transform_from_exp(rng.normal(scale=0.3, size=(*shape, 6)))


def _pickled_npz(path: Path) -> Path:
    """An .npz whose one member is a pickled object array."""
    np.savez(path, poses=np.array([{"a": 1}], dtype=object), allow_pickle=True)
    return path


# -- the .npz loader ---------------------------------------------------------------------------------------

def test_read_npz_reads_arrays_and_refuses_pickles_and_non_archives(tmp_path):
    rng = np.random.default_rng(1)
    a = rng.normal(size=(3, 4))
    np.savez_compressed(tmp_path / "a.npz", a=a, b=np.arange(5))
    data = read_npz(tmp_path / "a.npz")
    assert set(data) == {"a", "b"}
    np.testing.assert_array_equal(data["a"], a)
    with pytest.raises(BadInput, match=r"nothing\.npz: no such particle log"):
        read_npz(tmp_path / "nothing.npz", what="particle log")
    with pytest.raises(BadInput, match=r"p\.npz: not a readable \.npz without pickles: .*pickle"):
        read_npz(_pickled_npz(tmp_path / "p.npz"))
    np.save(tmp_path / "single.npy", a)
    with pytest.raises(BadInput, match=r"single\.npy: .*a single \.npy array, not an \.npz archive"):
        read_npz(tmp_path / "single.npy")
    (tmp_path / "text.npz").write_text("poses\n")
    with pytest.raises(BadInput, match=r"text\.npz: not a readable \.npz"):
        read_npz(tmp_path / "text.npz")
    whole = (tmp_path / "a.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(whole[: len(whole) // 2])
    with pytest.raises(BadInput, match=r"cut\.npz: not a readable \.npz"):
        read_npz(tmp_path / "cut.npz")


# -- samples -----------------------------------------------------------------------------------------------

def test_samples_path_puts_the_samples_beside_the_prediction():
    assert samples_path("out/p.txt") == Path("out/p.samples.npz")
    assert samples_path("out/trial_0000.physics.txt") == Path("out/trial_0000.physics.samples.npz")
    assert samples_path("out/p") == Path("out/p.samples.npz")


def test_samples_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    S = _poses(rng, 5, 12)
    path = samples_path(tmp_path / "p.txt")
    write_samples(path, S)
    np.testing.assert_array_equal(read_samples(path), S)
    np.testing.assert_array_equal(read_samples(path, n=12), S)
    with np.load(path, allow_pickle=False) as data:  # the documented file: one array, 'poses'
        assert data.files == ["poses"]


def test_samples_bad_files_are_bad_input(tmp_path):
    rng = np.random.default_rng(3)
    write_samples(tmp_path / "s.npz", _poses(rng, 3, 10))
    with pytest.raises(BadInput, match=r"s\.npz: 'poses' must have shape \(K, 151, 4, 4\) for this trial, got \(3, 10, 4, 4\)"):
        read_samples(tmp_path / "s.npz", n=151)
    np.savez(tmp_path / "other.npz", positions=np.zeros((3, 10, 3)))
    with pytest.raises(BadInput, match=r"other\.npz: has no 'poses' array \(found: positions\)"):
        read_samples(tmp_path / "other.npz")
    bad = _poses(rng, 2, 4)
    bad[1, 2, 0, 3] = np.nan
    np.savez(tmp_path / "nan.npz", poses=bad)
    with pytest.raises(BadInput, match=r"nan\.npz: 'poses' holds NaN"):
        read_samples(tmp_path / "nan.npz")
    with pytest.raises(BadInput, match=r"p\.npz: not a readable \.npz without pickles"):
        read_samples(_pickled_npz(tmp_path / "p.npz"))
    with pytest.raises(BadInput, match=r"none\.npz: no such samples file"):
        read_samples(tmp_path / "none.npz")
    with pytest.raises(ValueError, match="refusing to write samples"):
        write_samples(tmp_path / "never.npz", np.zeros((4, 4, 4)))
    with pytest.raises(ValueError, match="NaN"):
        write_samples(tmp_path / "never.npz", bad)
    assert not (tmp_path / "never.npz").exists()


# -- the particle log --------------------------------------------------------------------------------------

def _log(rng: np.random.Generator, frames: int = 8, n: int = 6) -> ParticleLog:
    return ParticleLog(T_world_object=_poses(rng, frames, n), weights=rng.dirichlet(np.ones(n), size=frames),
                       t=np.arange(frames) / 15)


def test_particle_log_round_trip(tmp_path):
    rng = np.random.default_rng(4)
    log = _log(rng)
    write_particle_log(tmp_path / "p.npz", log)
    back = read_particle_log(tmp_path / "p.npz", t=log.t)
    for key in KEYS:
        np.testing.assert_array_equal(getattr(back, key), getattr(log, key))
    np.testing.assert_array_equal(back.p_world_particles, log.T_world_object[:, :, :3, 3])
    with np.load(tmp_path / "p.npz", allow_pickle=False) as data:  # the documented keys, and no others
        assert data.files == ["T_world_object", "weights", "t"]
        assert data["T_world_object"].shape == (8, 6, 4, 4) and data["weights"].shape == (8, 6)


def test_particle_log_bad_files_are_bad_input(tmp_path):
    rng = np.random.default_rng(5)
    log = _log(rng)
    # the viewer's old keys are not a particle log
    np.savez(tmp_path / "old.npz", positions=log.p_world_particles)
    with pytest.raises(BadInput, match=r"old\.npz: a particle log needs the arrays T_world_object, weights, t;"
                                       r" missing T_world_object, weights, t \(found: positions\)"):
        read_particle_log(tmp_path / "old.npz")
    cases = {
        "weights": (dict(weights=log.weights[:, :-1]), r"'weights' must have shape \(8, 6\)"),
        "t": (dict(t=log.t[:-1]), r"'t' must have shape \(8,\)"),
        "poses": (dict(T_world_object=log.T_world_object[..., :3, :]), r"'T_world_object' must have shape"),
        "nan": (dict(weights=np.where(np.eye(8, 6, dtype=bool), np.nan, log.weights)), "'weights' holds NaN"),
        "sum": (dict(weights=2 * log.weights), "'weights' must be non-negative and sum to 1 in every frame"),
        "negative": (dict(weights=np.tile([1.5, -0.5, 0, 0, 0, 0], (8, 1))), "'weights' must be non-negative"),
        "time": (dict(t=log.t[::-1]), "'t' must increase"),
    }
    for name, (change, message) in cases.items():
        arrays = {key: getattr(log, key) for key in KEYS} | change
        np.savez(tmp_path / f"{name}.npz", **arrays)
        with pytest.raises(BadInput, match=rf"{name}\.npz: {message}"):
            read_particle_log(tmp_path / f"{name}.npz")
        with pytest.raises(ValueError, match=f"refusing to write a particle log: {message}"):
            write_particle_log(tmp_path / "never.npz", ParticleLog(**arrays))
    assert not (tmp_path / "never.npz").exists()
    write_particle_log(tmp_path / "p.npz", log)
    with pytest.raises(BadInput, match=r"p\.npz: has 8 frames but the trial has 9 \(steps \+ 1\)"):
        read_particle_log(tmp_path / "p.npz", t=np.arange(9) / 15)
    with pytest.raises(BadInput, match=r"p\.npz: its time stamps 't' are not the trial's"):
        read_particle_log(tmp_path / "p.npz", t=np.arange(8) / 10)
    with pytest.raises(BadInput, match=r"pickled\.npz: not a readable \.npz without pickles"):
        read_particle_log(_pickled_npz(tmp_path / "pickled.npz"))


# -- the confidence table ----------------------------------------------------------------------------------

def test_confidence_round_trip_to_the_printed_precision(tmp_path):
    rng = np.random.default_rng(6)
    n = 20
    informative = rng.random(n) > 0.3
    best = rng.random(n)
    c = Confidence(t=np.arange(n) / 15, ess=rng.uniform(1, 200, n), informative=informative,
                   best_iou=np.where(informative, best, 0.0), spread=rng.uniform(0, 0.02, n),
                   confidence=np.where(informative, best, 0.0))
    path = confidence_path(tmp_path / "track.txt")
    assert path == tmp_path / "track.txt.confidence.txt"
    write_confidence(path, c)
    assert path.read_text().splitlines()[0] == "# t ess informative best_iou spread_m confidence"
    back = read_confidence(path)
    np.testing.assert_array_equal(back.informative, informative)
    for name, decimals in (("t", 6), ("ess", 2), ("best_iou", 4), ("spread", 5), ("confidence", 4)):
        np.testing.assert_allclose(getattr(back, name), getattr(c, name), rtol=0, atol=0.5 * 10.0 ** -decimals,
                                   err_msg=name)


def test_confidence_bad_files_are_bad_input(tmp_path):
    rows = {"columns": "0.0 1.0 1 0.5 0.01\n", "informative": "0.0 10.0 2 0.5 0.01 0.5\n",
            "range": "0.0 10.0 1 1.5 0.01 1.5\n", "time": "0.1 10.0 1 0.5 0.01 0.5\n0.0 10.0 1 0.5 0.01 0.5\n",
            "words": "0.0 ten 1 0.5 0.01 0.5\n"}
    messages = {"columns": r"expected lines of 6 numbers", "informative": "informative must be 0 or 1",
                "range": r"best_iou and confidence must lie in \[0, 1\]", "time": "time stamps must increase", "words": "not a table of numbers"}
    for name, text in rows.items():
        (tmp_path / f"{name}.txt").write_text("# t ess informative best_iou spread_m confidence\n" + text)
        with pytest.raises(BadInput, match=rf"{name}\.txt: {messages[name]}"):
            read_confidence(tmp_path / f"{name}.txt")
    with pytest.raises(BadInput, match=r"none\.txt: no such confidence file"):
        read_confidence(tmp_path / "none.txt")
    with pytest.raises(ValueError, match="columns of different lengths"):
        write_confidence(tmp_path / "never.txt", Confidence(*(np.zeros(3),) * 5, np.zeros(4)))


# -- the camera file ---------------------------------------------------------------------------------------

def _camera(rng: np.random.Generator) -> Camera:
    K = np.array([[300.0 + rng.random(), 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])
    return Camera(width=320, height=240, K=K, T_world_camera=_poses(rng, 1)[0])


def test_camera_round_trip_alone_or_under_camera(tmp_path):
    rng = np.random.default_rng(7)
    camera = _camera(rng)
    write_camera(tmp_path / "c.json", camera)
    assert set(json.loads((tmp_path / "c.json").read_text())) == {"camera"}
    (tmp_path / "alone.json").write_text(json.dumps(camera.to_meta()))
    for name in ("c.json", "alone.json"):
        back = read_camera(tmp_path / name)
        assert (back.width, back.height) == (320, 240)
        np.testing.assert_array_equal(back.K, camera.K)
        np.testing.assert_array_equal(back.T_world_camera, camera.T_world_camera)


def test_camera_bad_files_are_bad_input(tmp_path):
    rng = np.random.default_rng(8)
    meta = _camera(rng).to_meta()
    del meta["K"]
    (tmp_path / "nok.json").write_text(json.dumps({"camera": meta}))
    with pytest.raises(BadInput, match=r"nok\.json: camera has no 'K'"):
        read_camera(tmp_path / "nok.json")
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(BadInput, match=r"list\.json: must hold a camera object"):
        read_camera(tmp_path / "list.json")
    with pytest.raises(BadInput, match=r"none\.json: no such camera file"):
        read_camera(tmp_path / "none.json")


# -- TUM and video -----------------------------------------------------------------------------------------

def test_tum_reader_checks_the_number_of_poses(tmp_path):
    rng = np.random.default_rng(9)
    T = _poses(rng, 5)
    write_tum(tmp_path / "p.txt", np.arange(5) / 15, T)
    np.testing.assert_allclose(read_tum(tmp_path / "p.txt", n=5)[1], T, atol=1e-7)
    with pytest.raises(BadInput, match=r"p\.txt: has 5 poses but the trial has 6 \(steps \+ 1\)"):
        read_tum(tmp_path / "p.txt", n=6)


def test_video_round_trip_is_atomic(tmp_path):
    rng = np.random.default_rng(10)
    # smooth frames (a colour per frame and a gradient): mp4v is lossy, and noise would not survive it
    ramp = np.linspace(0, 120, 64)[None, :, None]
    frames = [np.broadcast_to(rng.integers(0, 120, 3) + ramp, (48, 64, 3)).astype(np.uint8) for _ in range(4)]
    assert write_video(tmp_path / "v.mp4", frames, fps=15) == 4
    back = read_video(tmp_path / "v.mp4", n_frames=4, width=64, height=48)
    assert len(back) == 4
    for a, b in zip(frames, back):
        assert np.abs(a.astype(int) - b.astype(int)).mean() < 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]  # no temporary file left
    with pytest.raises(ValueError, match="no frames"):
        write_video(tmp_path / "empty.mp4", [], fps=15)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]
