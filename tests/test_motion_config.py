"""The filter's motion-model settings (configs/tracking.yaml)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from predictors.errors import BadInput
from predictors.formats.trial import FingerGeometry
from tracker.settings import load_motion_settings
from tracker.tracking import motion_model

FINGER = FingerGeometry(shape="sphere_rod", tip_radius=0.015, rod_radius=0.0025, rod_length=0.1)


def test_the_shipped_settings_reach_the_filter_and_its_expert():
    settings = load_motion_settings()
    motion = motion_model("physics", trimesh.creation.box(extents=(0.1, 0.08, 0.05)), FINGER,
                          rng=np.random.default_rng(0))
    np.testing.assert_allclose(motion.sigma[:3], [settings.sigma_horizontal] * 2 + [settings.sigma_vertical])
    assert motion.n_candidates == settings.candidates
    assert motion.expert.n_particles == settings.expert_points
    assert motion.expert.config.finger_model == settings.physics["finger_model"]
    assert motion.expert.config.de.polish == settings.physics["de"]["polish"]
    assert motion.expert.config.de.population == settings.de_population


@pytest.mark.parametrize("text, message", [
    ("candidates: 0\n", "candidates must be a positive integer"),
    ("sigma_vertical: -1\n", "sigma_vertical must be a non-negative number"),
    ("own_motion_fraction: 2\n", "own_motion_fraction must be in"),
    ("spin_model: magic\n", "spin_model must be one of quasi_static, energy"),
    ("finger_mu: -1\n", "finger_mu must be a non-negative number"),
    ("spin_limits: halfway\n", "spin_limits must be one of cone, mean"),
    ("wobble: 1\n", "unknown key wobble"),
    ("physics: 3\n", "physics must be a mapping"),
    ("centres_of_mass: [1, 2, 3]\n", "centres_of_mass must map object names"),
    ("centres_of_mass:\n  cylinder: [0.001, 0.002]\n", r"centres_of_mass\.cylinder must be \[x, y, z\]"),
    ("centres_of_mass:\n  cylinder: [0.001, .nan, 0.0]\n", r"centres_of_mass\.cylinder must be \[x, y, z\]"),
    ("centres_of_mass:\n  cylinder: [true, 0.0, 0.0]\n", r"centres_of_mass\.cylinder must be \[x, y, z\]"),
    ("spin_world: 3\n", "spin_world must be a string"),
])
def test_bad_settings_name_the_file(tmp_path, text, message):
    path = tmp_path / "tracking.yaml"
    path.write_text(text)
    with pytest.raises(BadInput, match=message):
        load_motion_settings(path)


def test_a_bad_physics_override_names_the_tracking_file(tmp_path):
    path = tmp_path / "tracking.yaml"
    path.write_text("physics:\n  C_wobble: 1.0\n")
    settings = load_motion_settings(path)
    with pytest.raises(BadInput, match=r"tracking\.yaml.*unknown key C_wobble"):
        motion_model("physics", trimesh.creation.box(extents=(0.1, 0.08, 0.05)), FINGER,
                     rng=np.random.default_rng(0), settings=settings)
