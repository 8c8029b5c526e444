"""sim/step.py: one step of a recorded push, simulated from a given pose."""

import numpy as np
import pytest

from predictors.formats.trial import load_trial
from sim.step import StepSimulator, world_from_spec
from sim.worlds import load_world

SAMPLE = "recordings/sample/trial_0000"


def test_world_variants_move_only_the_centres_of_mass():
    real, virtual = load_world("real"), load_world("virtual")
    on_axis = world_from_spec("real:com-on-axis")
    assert on_axis.com_offsets == {} and on_axis.ground_friction == real.ground_friction
    swapped = world_from_spec("virtual:com-of-real")
    assert swapped.com_offsets.keys() == real.com_offsets.keys()
    assert all(np.allclose(swapped.com_offsets[k], real.com_offsets[k]) for k in real.com_offsets)
    assert swapped.ground_friction == virtual.ground_friction
    with pytest.raises(ValueError, match="unknown option 'heavy'"):
        world_from_spec("real:heavy")


def test_a_world_variant_can_place_one_objects_centre_of_mass():
    real = load_world("real")
    moved = world_from_spec("real:com-cylinder=0.001,-0.002,0.0")
    np.testing.assert_array_equal(moved.com_offset("cylinder"), [0.001, -0.002, 0.0])
    np.testing.assert_array_equal(moved.com_offset("box"), real.com_offset("box"))
    assert moved.ground_friction == real.ground_friction
    for bad in ("real:com-cylinder=1,2", "real:com-=1,2,3", "real:com-cylinder=1,nan,3", "real:com-cylinder=a,b,c"):
        with pytest.raises(ValueError, match="three finite numbers"):
            world_from_spec(bad)


def test_a_step_from_the_true_pose_in_the_recording_world_lands_near_the_next_true_pose():
    from pathlib import Path

    trial = load_trial(Path(__file__).resolve().parents[1] / SAMPLE)
    T = trial.ground_truth()
    simulator = StepSimulator(world_from_spec("real"), trial)
    try:
        # the box moves 0.3-1.0 mm per step here, and the simulated step ends 0.06-0.27 mm from the truth;
        # a step that did not move the object would miss by the whole step
        for t in (30, 60, 90):
            moved = np.linalg.norm(T[t + 1, :3, 3] - T[t, :3, 3])
            T_next = simulator.step(T[t - 1], T[t], trial.joints[t], trial.joints[t + 1])
            assert np.linalg.norm(T_next[:3, 3] - T[t + 1, :3, 3]) < min(0.5e-3, 0.5 * moved + 1e-4)
    finally:
        simulator.close()
