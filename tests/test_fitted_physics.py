"""A physics configuration of one's own (``--physics-config``, e.g. a ``pushtrack fit`` file) in ``track``,
``bootstrap`` and ``experiment``, and fig9's real+fitted and virtual+fitted (issue 19; docs/track.md "A
physics configuration of one's own", docs/poe.md "Fitted physics in Fig. 9"). Tiny runs: the fits' quality is
measured by the docs' runs, not here."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from predictors.formats.tum import read_tum
from predictors.io import config_path
from predictors.physics import load_physics_config
from predictors.physics.config import FIT_FORMAT, FITTED_KEYS
from pushtrack.cli import main
from tests._robust import error_line

# distinct from the shipped physics.yaml and configs/tracking.yaml in every key the rule is about
OWN = {"C_f": 6.5, "C_ff": 0.7, "C_a": 2.5, "kT": 0.004, "com_offset": [0.004, -0.002, 0.0], "support_rim": 0.3,
       "C_r": 800.0, "finger_model": "particles", "finger_contact": 0.001, "solver": "local",
       "de": {"rotation_window": 0.02, "F": 0.7}}


def physics_file(folder: Path, name: str, *, fitted_on: str | None = None, **changes) -> Path:
    """configs/predictors/physics.yaml with ``changes``, and a ``fitted:`` section naming ``fitted_on``."""
    raw = yaml.safe_load(config_path("predictors", "physics.yaml").read_text())
    for key, value in changes.items():
        raw[key] = {**raw[key], **value} if isinstance(value, dict) else value
    if fitted_on is not None:
        raw["fitted"] = {"format": FIT_FORMAT, "object": fitted_on}
    path = folder / name
    path.write_text(yaml.safe_dump(raw))
    return path


def test_the_tracker_takes_the_files_fitted_constants_and_keeps_its_finger_and_search(tmp_path: Path):
    from tracker.settings import load_tracking_settings
    from tracker.tracking import tracker_physics_config

    settings = load_tracking_settings()
    own = load_physics_config(physics_file(tmp_path, "own.yaml", fitted_on="box", **OWN))
    ours = tracker_physics_config(settings)
    assert ours == load_physics_config(overrides=settings.physics)  # no file: as before
    combined = tracker_physics_config(settings, own)
    for key in FITTED_KEYS:  # the file's, although configs/tracking.yaml sets C_f and C_ff
        assert getattr(combined, key) == getattr(own, key) != getattr(ours, key), key
    assert combined.C_r == 800.0 and combined.de.F == 0.7  # the file's: the tracker's section does not set them
    for key in ("finger_model", "finger_contact", "solver"):  # the tracker's own
        assert getattr(combined, key) == getattr(ours, key) != getattr(own, key), key
    assert combined.de.rotation_window == ours.de.rotation_window == 0.15 and combined.de.polish == 1
    assert combined.fitted_object == "box"


def test_track_with_a_physics_config_and_one_fitted_on_another_object(tiny_set: Path, tmp_path: Path, capsys):
    trial = tiny_set / "trial_0000"
    common = [str(trial), "--particles", "8", "--seed", "2"]
    own = physics_file(tmp_path, "box.yaml", fitted_on="box", **OWN)
    assert main(["track", *common, "--out", str(tmp_path / "shipped.txt")]) == 0
    assert main(["track", *common, "--physics-config", str(own), "--out", str(tmp_path / "own.txt")]) == 0
    _, shipped = read_tum(tmp_path / "shipped.txt")
    _, with_own = read_tum(tmp_path / "own.txt")
    assert not np.allclose(shipped, with_own)  # the same draws, another expert: the file was used
    capsys.readouterr()
    cylinder = physics_file(tmp_path, "cylinder.yaml", fitted_on="cylinder")
    assert main(["track", *common, "--physics-config", str(cylinder), "--out", str(tmp_path / "no.txt")]) == 2
    line = error_line(capsys)
    assert "meta.json" in line and "fitted on 'cylinder'" in line and not (tmp_path / "no.txt").exists()


def test_bootstrap_tracks_and_predicts_with_the_physics_config(tiny_set: Path, tmp_path: Path, capsys):
    from predictors.sweep import pack_directory
    from tracker.bootstrap import _track_held_out

    own = physics_file(tmp_path, "own.yaml", fitted_on="box", **OWN)
    args = ["bootstrap", str(tiny_set), "--rounds", "0", "--holdout", "1", "--particles", "8", "--seed", "4",
            "--jobs", "1", "--out", str(tmp_path / "run")]
    assert main(args[:-2] + ["--physics-config", str(tmp_path / "cyl.yaml"), "--out", str(tmp_path / "x")]) == 2
    assert "no such physics configuration" in error_line(capsys)
    physics_file(tmp_path, "cyl.yaml", fitted_on="cylinder")
    assert main(args[:-2] + ["--physics-config", str(tmp_path / "cyl.yaml"), "--out", str(tmp_path / "x")]) == 2
    assert "fitted on 'cylinder'" in error_line(capsys)
    assert main([*args, "--physics-config", str(own)]) == 0
    plan = json.loads((tmp_path / "run" / "plan.json").read_text())
    assert plan["physics"]["sha256"] == hashlib.sha256(own.read_bytes()).hexdigest()
    # the held-out track is the one the piece makes with the file's configuration, not with the tracker's own
    _, written = read_tum(tmp_path / "run" / "round_0" / "holdout" / "trial_0002.track.txt")
    data = pack_directory(tiny_set / "trial_0002")
    with_own = _track_held_out(data, 4, 2, 0, 8, None, load_physics_config(own))
    np.testing.assert_allclose(written, with_own, atol=1e-6)
    shipped = _track_held_out(data, 4, 2, 0, 8, None, None)
    assert not np.allclose(written, shipped, atol=1e-6)
    # a resume with another physics file is refused: the plan holds its content's hash
    other = physics_file(tmp_path, "other.yaml", C_f=5.0)
    capsys.readouterr()
    assert main([*args, "--physics-config", str(other)]) == 2
    assert "other physics" in error_line(capsys)


def _small_fig9(folder: Path, trials: int = 3, **changes) -> Path:
    """configs/fig9.yaml cut down to ``trials`` box trials of 30 steps, 2 folds and small particle counts (as
    in tests/test_cluster.py)."""
    scene = yaml.safe_load(config_path("scene.yaml").read_text())
    scene["trial"]["steps"], scene["push"]["length"] = 30, 0.1
    (folder / "scene30.yaml").write_text(yaml.safe_dump(scene))
    (folder / "small.yaml").write_text(yaml.safe_dump({
        "objects": ["box"], "trials": trials, "folds": 2, "physics_particles": 16, "scene": "scene30.yaml",
        "poe": {"n_particles": 16, "population": 8, "generations": 4, "fit_samples": 50}, **changes}))
    return folder / "small.yaml"


def test_fig9_fits_physics_per_fold_and_uses_the_physics_config(tmp_path: Path, monkeypatch, capsys):
    from predictors.rollout import PhysicsPredictor
    from predictors.sweep import pack_directory
    from pushtrack.experiments.fig9 import predict_and_score

    monkeypatch.chdir(tmp_path)
    # one evaluation: each fit stays at its start, which must be the file's constants
    config = _small_fig9(tmp_path, trials=2, fit={"trials": 1, "evaluations": 1, "samples": 2, "kt_trials": 1,
                                        "kt_passes": 1})
    own = load_physics_config(physics_file(tmp_path, "own.yaml", C_f=5.0, C_ff=0.8, C_a=1.5))
    assert main(["experiment", "fig9", "--config", str(config), "--physics-config", "own.yaml", "--jobs", "1",
                 "--out", "run"]) == 0
    assert " 34/34 " in capsys.readouterr().err  # 26 pieces before, + 2 x 2 fits + 2 x 2 predictions
    report = json.loads((tmp_path / "run" / "fig9.json").read_text())
    box = report["objects"]["box"]
    assert report["config"]["physics_config"] == "own.yaml" and report["config"]["fit"]["evaluations"] == 1
    for world in ("real", "virtual"):
        fits = box["fits"][world]
        assert [f["fold"] for f in fits] == [0, 1]
        for f in fits:
            assert (f["C_f"], f["C_ff"], f["C_a"]) == pytest.approx((5.0, 0.8, 1.5), rel=1e-12)
            assert len(f["trials"]) == 1 and f["evaluations"] == 1
    # each configuration's row is its predictor's score: physics with the file, real+fitted and virtual+fitted
    # with their fold's fit (rebuilt from fig9.json), not with the shipped constants
    for key, world in (("physics", None), ("real+fitted", "real"), ("virtual+fitted", "virtual")):
        assert box["configs"][key]["n_trials"] == 2
        row = box["configs"][key]["per_trial"][0]
        physics = own
        if world is not None:
            f = box["fits"][world][row["fold"]]
            physics = own.replace(C_f=f["C_f"], C_ff=f["C_ff"], C_a=f["C_a"], kT=f["kT"],
                                  com_offset=tuple(f["com_offset"]), support_rim=f["support_rim"])
        trial = pack_directory(tmp_path / "run" / "sets" / "box" / "real" / row["trial"])
        score, _ = predict_and_score(PhysicsPredictor(config=physics, n_particles=16), trial, (0, 0, 0))
        shipped, _ = predict_and_score(PhysicsPredictor(n_particles=16), trial, (0, 0, 0))
        assert row["E_av"] == score["E_av"] != shipped["E_av"], key
    table = (tmp_path / "run" / "fig9.md").read_text()
    assert "| real+fitted | sim physics fitted on real data |" in table and "| virtual+fitted |" in table
    assert "fitted on virtual" in table
    # a file fitted on another object: refused before any work, naming the file
    physics_file(tmp_path, "cyl.yaml", fitted_on="cylinder")
    capsys.readouterr()
    assert main(["experiment", "fig9", "--config", str(config), "--physics-config", "cyl.yaml", "--out", "x"]) == 2
    line = error_line(capsys)
    assert "cyl.yaml" in line and "fitted on 'cylinder'" in line and not (tmp_path / "x" / "sets").exists()
    assert main(["experiment", "transfer", "--physics-config", "cyl.yaml", "--out", "y"]) == 2
    assert "fitted on 'cylinder'" in error_line(capsys)
    # a bad budget names the key
    bad = _small_fig9(tmp_path, fit={"evaluations": 0})
    assert main(["experiment", "fig9", "--config", str(bad), "--out", "z"]) == 2
    assert "fit.evaluations" in error_line(capsys)


@pytest.mark.parametrize("budget", [None])
def test_fig9_without_fits_predicts_the_old_configurations_only(budget, tmp_path: Path):
    from pushtrack.experiments.fig9 import CONFIGS, count_pieces, load_fig9_config

    cfg = load_fig9_config(_small_fig9(tmp_path, fit=budget))
    assert cfg.fit is None and cfg.configs() == tuple(k for k in CONFIGS if "fitted" not in k)
    assert count_pieces(cfg) == 37
