"""tracker/spin/simulated.py: a standing cylinder's spin from one simulated step, given its centre of mass;
tracker/simulation.py: the simulated step itself, for any object; and how the tracker builds it and finds a
calibrated centre of mass (tracker/tracking.py trial_simulation)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from predictors.errors import BadInput
from predictors.se3 import turn_about_vertical
from predictors.formats.trial import load_trial
from sim.objects import load_object
from sim.record import record_set
from sim.scene import load_scene_config
from sim.step import StepSimulator, world_from_spec
from tracker.settings import load_object_calibration, load_tracking_settings
from tracker.simulation import TrialSimulation
from tracker.spin.quasi_static import QuasiStaticSpin
from tracker.spin.simulated import SimulatedSpin
from tracker.spin.symmetry import spin_transforms
from tracker.tracking import motion_model


@pytest.fixture(scope="module")
def cylinder_trial(tmp_path_factory):
    """A real-world push of the upright cylinder, no video (seed 7: it stands all along and turns 2 rad)."""
    [path] = record_set(tmp_path_factory.mktemp("cylinder"), load_object("cylinder"), world_from_spec("real"),
                        load_scene_config(), trials=1, seed=7, video=False)
    return load_trial(path)


def _summed_spin_error(spin: SimulatedSpin, trial) -> float:
    """The spin's error summed over the trial, each step given the true poses before it (radians)."""
    T, Tf = trial.ground_truth(), trial.T_world_finger
    total = 0.0
    for t in range(2, len(T) - 1):
        turn = spin.most_likely_spin(T[t + 1], T[t], T[t - 1], Tf[t], Tf[t + 1])
        T_turned = T[t + 1] @ spin_transforms(spin.axis, spin.p_object_centre, np.array([turn]))[0]
        total += float(turn_about_vertical(T_turned[:3, :3] @ T[t + 1, :3, :3].T))
    return total


def test_with_the_true_centre_of_mass_the_simulated_spin_follows_the_truth(cylinder_trial):
    base = motion_model("physics", cylinder_trial.mesh, cylinder_trial.finger, rng=np.random.default_rng(0)).spin
    assert type(base) is QuasiStaticSpin  # no trial given: nothing to simulate
    errors = {}
    for world in ("real", "real:com-on-axis"):
        simulation = TrialSimulation(StepSimulator(world_from_spec(world), cylinder_trial), cylinder_trial.mesh,
                                     cylinder_trial.T_world_finger, cylinder_trial.joints)
        spin = SimulatedSpin(cylinder_trial.mesh, base, simulation)
        try:
            errors[world] = _summed_spin_error(spin, cylinder_trial)
        finally:
            simulation.close()
        assert spin.steps["simulated"] > 100  # of 147: standing and touched nearly throughout
    # measured: -0.16 rad with the recording world's own centre of mass, -0.53 with it moved to the axis,
    # of a true spin of 2.0 rad; a wrong step index or starting pose gives errors of the order of the spin
    assert abs(errors["real"]) < 0.25
    assert abs(errors["real"]) < 0.5 * abs(errors["real:com-on-axis"])


def test_the_motion_model_simulates_only_what_it_can(cylinder_trial):
    shipped = load_tracking_settings()
    assert shipped.spin.model == "simulated" and load_object_calibration("cylinder") is not None
    rng = np.random.default_rng(0)
    simulated = motion_model("physics", cylinder_trial.mesh, cylinder_trial.finger, rng=rng, trial=cylinder_trial)
    assert isinstance(simulated.spin, SimulatedSpin) and simulated.simulates
    # one simulation for both: the spin's and the proposal's, and the calibrated centre of mass is its world's
    assert simulated.spin.simulation is simulated.simulated.simulation
    calibrated = np.asarray(load_object_calibration("cylinder").centre_of_mass)
    np.testing.assert_allclose(simulated.simulated.simulation.simulator.scene.T_object_com[:3, 3]
                               - cylinder_trial.mesh.center_mass, calibrated, atol=1e-9)
    simulated.simulated.simulation.close()
    # without the simulated spin the object is still simulated for the proposals (any object is)
    quasi_static = dataclasses.replace(shipped, spin=dataclasses.replace(shipped.spin, model="quasi_static"))
    motion = motion_model("physics", cylinder_trial.mesh, cylinder_trial.finger, rng=rng, settings=quasi_static,
                          trial=cylinder_trial)
    assert type(motion.spin) is QuasiStaticSpin and motion.simulates
    # nothing simulates when nothing would use it, nor without the arm's joints
    unused = dataclasses.replace(quasi_static, simulation=dataclasses.replace(shipped.simulation, share=0.0),
                                 filter=dataclasses.replace(shipped.filter, retry_simulated=False))
    assert not motion_model("physics", cylinder_trial.mesh, cylinder_trial.finger, rng=rng, settings=unused,
                            trial=cylinder_trial).simulates
    no_joints = dataclasses.replace(cylinder_trial, joints=None)
    motion = motion_model("physics", cylinder_trial.mesh, cylinder_trial.finger, rng=rng, trial=no_joints)
    assert type(motion.spin) is QuasiStaticSpin and not motion.simulates


def test_only_the_calibrated_object_itself_is_simulated_with_its_calibration(cylinder_trial):
    rng = np.random.default_rng(0)
    # an object without a calibration (the same cylinder, under a name with no configs/objects/ file)
    unnamed = dataclasses.replace(cylinder_trial, meta={**cylinder_trial.meta,
                                                        "object": {**cylinder_trial.meta["object"], "name": "drum"}})
    motion = motion_model("physics", unnamed.mesh, unnamed.finger, rng=rng, trial=unnamed)
    assert type(motion.spin) is QuasiStaticSpin
    # simulated all the same, with the centre of mass where the world puts it: the virtual world's, the centroid
    np.testing.assert_allclose(motion.simulated.simulation.simulator.scene.T_object_com[:3, 3],
                               unnamed.mesh.center_mass, atol=1e-9)
    # another mesh under the calibrated object's name: not the object the calibration is of
    other = cylinder_trial.mesh.copy()
    other.apply_scale([1.2, 1.2, 1.0])
    impostor = dataclasses.replace(cylinder_trial, mesh=other)
    assert type(motion_model("physics", other, impostor.finger, rng=rng, trial=impostor).spin) is QuasiStaticSpin


def test_a_bad_simulation_world_names_the_setting(cylinder_trial):
    shipped = load_tracking_settings()
    settings = dataclasses.replace(shipped, simulation=dataclasses.replace(shipped.simulation, world="virtual:heavy"))
    with pytest.raises(BadInput, match="simulation.world: virtual:heavy: unknown option"):
        motion_model("physics", cylinder_trial.mesh, cylinder_trial.finger, rng=np.random.default_rng(0),
                     settings=settings, trial=cylinder_trial)


def test_joints_must_match_the_finger_poses(cylinder_trial):
    simulator = StepSimulator(world_from_spec("virtual"), cylinder_trial)
    try:
        with pytest.raises(ValueError, match="150 joint rows for 151 finger poses"):
            TrialSimulation(simulator, cylinder_trial.mesh, cylinder_trial.T_world_finger, cylinder_trial.joints[:-1])
    finally:
        simulator.close()


def test_the_simulated_step_and_the_proposal_around_it_follow_the_push(cylinder_trial):
    from tracker.motion import Particles

    T, Tf = cylinder_trial.ground_truth(), cylinder_trial.T_world_finger
    motion = motion_model("physics", cylinder_trial.mesh, cylinder_trial.finger, rng=np.random.default_rng(0),
                          trial=cylinder_trial)
    simulation = motion.simulated.simulation
    try:
        # in the recording world the simulated step from the true poses lands on the next true pose; in
        # the tracker's (virtual, calibrated) world, near it
        exact = TrialSimulation(StepSimulator(world_from_spec("real"), cylinder_trial), cylinder_trial.mesh, Tf,
                                cylinder_trial.joints)
        for t in (40, 80, 120):
            moved = np.linalg.norm(T[t + 1, :3, 3] - T[t, :3, 3])
            assert np.linalg.norm(exact.step(T[t - 1], T[t], Tf[t], Tf[t + 1])[:3, 3] - T[t + 1, :3, 3]) \
                < 0.3 * moved
            assert np.linalg.norm(simulation.step(T[t - 1], T[t], Tf[t], Tf[t + 1])[:3, 3] - T[t + 1, :3, 3]) < moved
        exact.close()
        n, t = 50, 80
        particles = Particles(np.repeat(T[t][None], n, axis=0), np.repeat(T[t - 1][None], n, axis=0),
                              np.full(n, -np.log(n)))
        T_next, log_w = motion.propose_simulated(particles, Tf[t], Tf[t + 1], rng=np.random.default_rng(1))
        assert np.all(log_w == 0) and np.all(np.isfinite(T_next))
        centre = simulation.step(T[t - 1], T[t], Tf[t], Tf[t + 1])[:3, 3]
        assert np.linalg.norm(T_next[:, :3, 3].mean(axis=0) - centre) < 0.002
    finally:
        simulation.close()
