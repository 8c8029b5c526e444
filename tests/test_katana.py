import numpy as np
import pytest

from sim import katana
from sim._pybullet import pb


def test_ik_reaches_target_with_pitch():
    rng = np.random.default_rng(0)
    r = rng.uniform(0.13, 0.30, 200)
    a = rng.uniform(-1.0, 1.0, 200)
    p = np.column_stack([r * np.cos(a), r * np.sin(a), rng.uniform(0.02, 0.05, 200)])
    q, ok = katana.joints_from_tip(p, -np.pi / 2)
    assert ok.all()  # docs/design.md, "The arm": pointing down near the table, the tip reaches about 0.13-0.32 m out
    T = katana.tip_from_joints(q[ok])
    np.testing.assert_allclose(T[:, :3, 3], p[ok], atol=1e-9)
    # finger straight down: its z axis (towards the flange) points up
    np.testing.assert_allclose(T[:, :3, 2], np.tile([0, 0, 1.0], (ok.sum(), 1)), atol=1e-9)
    assert np.all(q[ok] >= katana.LOWER) and np.all(q[ok] <= katana.UPPER)


def test_straight_down_reach_band_near_the_table():
    r = np.linspace(0.05, 0.40, 36)
    _, ok = katana.joints_from_tip(np.column_stack([r, 0 * r, 0 * r + 0.02]), -np.pi / 2)
    assert 0.10 <= r[ok].min() <= 0.14 and 0.30 <= r[ok].max() <= 0.33


def test_ik_reports_unreachable_targets():
    q, ok = katana.joints_from_tip(np.array([[0.9, 0.0, 0.05], [0.0, 0.0, -0.3]]), -np.pi / 2)
    assert not ok.any()
    assert np.all(q >= katana.LOWER) and np.all(q <= katana.UPPER)


def test_zero_pose_is_stretched_along_x():
    T = katana.link_poses_from_joints(np.zeros(5))
    flange_to_tip = katana.FingerSpec().flange_to_tip
    np.testing.assert_allclose(T["finger"][:3, 3], [0.190 + 0.139 + 0.1883 + flange_to_tip, 0, 0.2015], atol=1e-12)


def test_pybullet_forward_kinematics_matches_ours(tmp_path):
    rng = np.random.default_rng(1)
    urdf = tmp_path / "katana.urdf"
    urdf.write_text(katana.urdf_from_katana())
    client = pb.connect(pb.DIRECT)
    try:
        arm = pb.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
        assert pb.getNumJoints(arm, physicsClientId=client) == 6
        for _ in range(5):
            q = rng.uniform(katana.LOWER, katana.UPPER)
            for j in range(5):
                pb.resetJointState(arm, j, q[j], physicsClientId=client)
            ours = katana.link_poses_from_joints(q)
            for link, name in enumerate(["link1", "link2", "link3", "link4", "link5", "finger"]):
                state = pb.getLinkState(arm, link, computeForwardKinematics=True, physicsClientId=client)
                np.testing.assert_allclose(state[4], ours[name][:3, 3], atol=1e-6)
                R = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
                np.testing.assert_allclose(R, ours[name][:3, :3], atol=1e-6)
        info = [pb.getJointInfo(arm, j, physicsClientId=client) for j in range(5)]
        np.testing.assert_allclose([i[8] for i in info], katana.LOWER)
        np.testing.assert_allclose([i[9] for i in info], katana.UPPER)
    finally:
        pb.disconnect(client)


@pytest.mark.parametrize("tip_radius", [0.01, 0.015])
def test_urdf_tip_radius(tip_radius):
    assert f'<sphere radius="{tip_radius}"/>' in katana.urdf_from_katana(katana.FingerSpec(tip_radius=tip_radius))
