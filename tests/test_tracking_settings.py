"""The tracker's settings (configs/tracking.yaml) and an object's calibration (configs/objects/NAME.yaml)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import yaml

from predictors.errors import BadInput
from predictors.formats.trial import FingerGeometry
from predictors.io import config_path
from tracker.settings import load_object_calibration, load_tracking_settings, read_object_calibration
from tracker.tracking import motion_model

FINGER = FingerGeometry(shape="sphere_rod", tip_radius=0.015, rod_radius=0.0025, rod_length=0.1)


def test_the_shipped_settings_reach_the_filter_and_its_expert():
    settings = load_tracking_settings()
    motion = motion_model("physics", trimesh.creation.box(extents=(0.1, 0.08, 0.05)), FINGER,
                          rng=np.random.default_rng(0))
    m = settings.motion
    np.testing.assert_allclose(motion.sigma[:3], [m.sigma_horizontal] * 2 + [m.sigma_vertical])
    assert motion.n_candidates == m.candidates
    assert motion.expert.n_particles == m.expert_points
    assert motion.expert.config.finger_model == settings.physics["finger_model"]
    assert motion.expert.config.de.polish == settings.physics["de"]["polish"]
    assert motion.expert.config.de.population == m.de_population
    cv = motion_model("cv", trimesh.creation.box(extents=(0.1, 0.08, 0.05)), FINGER, rng=np.random.default_rng(0))
    np.testing.assert_allclose(cv.sigma, [settings.constant_velocity.sigma_translation] * 3
                               + [settings.constant_velocity.sigma_rotation] * 3)


def test_every_key_of_the_shipped_file_is_read_into_the_settings():
    raw = yaml.safe_load(config_path("tracking.yaml").read_text())
    settings = load_tracking_settings()
    for section, values in raw.items():
        if section == "physics":
            assert settings.physics == values
            continue
        read = getattr(settings, section)
        for key, value in values.items():
            assert getattr(read, key) == (tuple(value) if isinstance(value, list) else value), f"{section}.{key}"


def test_a_partial_file_keeps_the_other_defaults_and_a_zero_count_is_allowed(tmp_path):
    path = tmp_path / "tracking.yaml"
    path.write_text("observation:\n  erosions: 0\nfilter:\n  retry_spreads: []\n")
    settings = load_tracking_settings(path)
    assert settings.observation.erosions == 0 and settings.filter.retry_spreads == ()
    assert settings.observation.sharpness == load_tracking_settings().observation.sharpness


@pytest.mark.parametrize("text, message", [
    ("motion:\n  candidates: 0\n", "motion.candidates must be a positive integer"),
    ("motion:\n  sigma_vertical: -1\n", "motion.sigma_vertical must be a non-negative number"),
    ("motion:\n  own_motion_fraction: 2\n", r"motion.own_motion_fraction must be in \[0, 1.0\]"),
    ("spin:\n  model: magic\n", "spin.model must be one of quasi_static, energy"),
    ("spin:\n  finger_mu: -1\n", "spin.finger_mu must be a non-negative number"),
    ("spin:\n  limits: halfway\n", "spin.limits must be one of cone, mean"),
    ("simulation:\n  world: 3\n", "simulation.world must be a string"),
    ("spin:\n  world: virtual\n", "unknown key spin.world"),
    ("simulation:\n  share: 1.5\n", r"simulation.share must be in \[0, 1.0\]"),
    ("tipping:\n  slack: 2\n", r"tipping.slack must be in \[0, 1.0\]"),
    ("relocation:\n  samples: 0\n", "relocation.samples must be a positive integer"),
    ("filter:\n  retry_fit: best\n", "filter.retry_fit must be one of iou, iou_and_shading, log_likelihood"),
    ("spin:\n  search_points: 1\n", "spin.search_points must be at least 2"),
    ("filter:\n  retry_spreads: 3\n", "filter.retry_spreads must be a list of positive numbers"),
    ("filter:\n  retry_spreads: [3, -1]\n", "filter.retry_spreads must be a list of positive numbers"),
    ("filter:\n  resample_fraction: 1.5\n", r"filter.resample_fraction must be in \[0, 1.0\]"),
    ("observation:\n  erosions: -1\n", "observation.erosions must be a non-negative integer"),
    ("observation:\n  sharpness: 0\n", "observation.sharpness must be positive"),
    ("observation:\n  min_saturation: 300\n", r"observation.min_saturation must be in \[0, 255\]"),
    ("creases:\n  canny_low: 60\n", r"creases.canny_low \(60\) must not exceed creases.canny_high \(50\)"),
    ("creases: 3\n", "creases must be a mapping"),
    ("candidates: 6\n", "unknown key candidates"),
    ("motion:\n  wobble: 1\n", "unknown key motion.wobble"),
    ("physics: 3\n", "physics must be a mapping"),
])
def test_bad_settings_name_the_file(tmp_path, text, message):
    path = tmp_path / "tracking.yaml"
    path.write_text(text)
    with pytest.raises(BadInput, match=f"tracking.yaml.*{message}"):
        load_tracking_settings(path)


def test_a_bad_physics_override_names_the_tracking_file(tmp_path):
    path = tmp_path / "tracking.yaml"
    path.write_text("physics:\n  C_wobble: 1.0\n")
    settings = load_tracking_settings(path)
    with pytest.raises(BadInput, match=r"tracking\.yaml.*unknown key C_wobble"):
        motion_model("physics", trimesh.creation.box(extents=(0.1, 0.08, 0.05)), FINGER,
                     rng=np.random.default_rng(0), settings=settings)


def test_the_cylinder_carries_its_calibration_and_other_objects_none():
    calibration = load_object_calibration("cylinder")
    raw = yaml.safe_load(config_path("objects", "cylinder.yaml").read_text())["calibration"]
    assert calibration.centre_of_mass == tuple(raw["centre_of_mass"])
    assert "ground truth" in calibration.source  # says where it came from
    for name in ("box", "polyflap", "tallbox", "no_such_object", "../tracking", ""):
        assert load_object_calibration(name) is None


@pytest.mark.parametrize("text, message", [
    ("calibration: 3\n", "calibration must be a mapping"),
    ("calibration:\n  centre_of_mass: [0.001, 0.002]\n  source: fitted\n",
     r"calibration.centre_of_mass must be \[x, y, z\]"),
    ("calibration:\n  centre_of_mass: [0.001, .nan, 0.0]\n  source: fitted\n",
     r"calibration.centre_of_mass must be \[x, y, z\]"),
    ("calibration:\n  centre_of_mass: [true, 0.0, 0.0]\n  source: fitted\n",
     r"calibration.centre_of_mass must be \[x, y, z\]"),
    ("calibration:\n  centre_of_mass: [0.0, 0.0, 0.0]\n", "calibration.source must say how"),
    ("calibration:\n  centre_of_mass: [0.0, 0.0, 0.0]\n  source: fitted\n  mass: 1\n", "unknown key calibration.mass"),
])
def test_a_bad_calibration_names_the_object_file(tmp_path, text, message):
    path = tmp_path / "drum.yaml"
    path.write_text("name: drum\nshape: cylinder\n" + text)
    with pytest.raises(BadInput, match=f"drum.yaml.*{message}"):
        read_object_calibration(path)
