"""Property tests of the SE(3) helpers (predictors/se3.py) and TUM files."""

from __future__ import annotations

import numpy as np
import pytest

from predictors import se3
from predictors.formats.tum import read_tum, write_tum


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    xi = np.concatenate([rng.normal(scale=0.3, size=(n, 3)), rng.normal(scale=1.0, size=(n, 3))], axis=1)
    return se3.transform_from_exp(xi)


def test_pq_round_trip(rng):
    T = random_poses(rng, 50)
    p, q = se3.pq_from_transform(T)
    assert np.all(q[:, 3] >= 0)
    np.testing.assert_allclose(se3.transform_from_pq(p, q), T, atol=1e-12)


def test_q_and_minus_q_are_the_same_rotation(rng):
    T = random_poses(rng, 20)
    p, q = se3.pq_from_transform(T)
    np.testing.assert_allclose(se3.transform_from_pq(p, -q), T, atol=1e-12)
    np.testing.assert_allclose(se3.canonical_quaternion(-q), q, atol=1e-15)
    # averaging is blind to the sign of each quaternion
    signs = rng.choice([-1.0, 1.0], size=(20, 1))
    np.testing.assert_allclose(se3.average_quaternions(q * signs), se3.average_quaternions(q), atol=1e-12)


def test_exp_round_trip(rng):
    xi = np.concatenate([rng.normal(size=(40, 3)), rng.uniform(-1, 1, size=(40, 3))], axis=1)
    np.testing.assert_allclose(se3.exp_from_transform(se3.transform_from_exp(xi)), xi, atol=1e-10)


def test_inverse_and_associativity(rng):
    A, B, C = random_poses(rng, 3)
    np.testing.assert_allclose(se3.invert_transform(A) @ A, np.eye(4), atol=1e-12)
    np.testing.assert_allclose((A @ B) @ C, A @ (B @ C), atol=1e-12)
    np.testing.assert_allclose(se3.invert_transform(A @ B), se3.invert_transform(B) @ se3.invert_transform(A),
                               atol=1e-12)


def test_body_inertial_conversions_are_inverse_and_consistent(rng):
    T_I_X, T_I_X_next = random_poses(rng, 2)
    T_in = se3.inertial_motion_from_poses(T_I_X, T_I_X_next)
    T_body = se3.body_from_inertial_motion(T_I_X, T_in)  # eq. 3
    np.testing.assert_allclose(T_I_X @ T_body, T_I_X_next, atol=1e-12)
    np.testing.assert_allclose(se3.inertial_from_body_motion(T_I_X, T_body), T_in, atol=1e-12)  # eq. 4
    # T^{I,X_{t+1}} = T_in T^{I,X_t} = T^{I,X_t} T_body (section II-A)
    np.testing.assert_allclose(T_in @ T_I_X, T_I_X @ T_body, atol=1e-12)


def test_transform_points_batches(rng):
    T = random_poses(rng, 4)
    p = rng.normal(size=(4, 7, 3))
    ref = np.stack([(T[i, :3, :3] @ p[i].T).T + T[i, :3, 3] for i in range(4)])
    np.testing.assert_allclose(se3.transform_points(T, p), ref, atol=1e-12)


def test_tum_round_trip(tmp_path, rng):
    T = random_poses(rng, 10)
    t = np.arange(10) / 15.0
    write_tum(tmp_path / "x.txt", t, T)
    t2, T2 = read_tum(tmp_path / "x.txt")
    np.testing.assert_allclose(t2, t, atol=1e-9)
    np.testing.assert_allclose(T2, T, atol=1e-7)


def test_tum_rejects_nan(tmp_path):
    (tmp_path / "x.txt").write_text("0 0 0 0 0 0 0 1\n0.1 nan 0 0 0 0 0 1\n")
    from predictors.errors import BadInput

    with pytest.raises(BadInput, match="pose 1: NaN"):
        read_tum(tmp_path / "x.txt")


def test_the_turn_about_the_vertical_of_a_rotation_about_z_is_its_angle(rng):
    angle = rng.uniform(-3.0, 3.0, size=6)
    T = se3.transform_from_exp(np.c_[np.zeros((6, 3)), np.zeros((6, 2)), angle])
    np.testing.assert_allclose(se3.turn_about_vertical(T[:, :3, :3]), angle, atol=1e-12)
    # a tilt about x alone turns nothing about the vertical
    assert se3.turn_about_vertical(se3.transform_from_exp(np.array([0, 0, 0, 0.4, 0, 0]))[:3, :3]) == pytest.approx(0.0)


def test_quaternion_product_matches_scipy():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(10)
    a, b = Rotation.random(5, random_state=1), Rotation.random(5, random_state=2)
    assert np.allclose(np.abs(np.sum(se3.quaternion_products(a.as_quat(), b.as_quat()) * (a * b).as_quat(), -1)), 1)
    r = rng.normal(size=(5, 3))
    assert np.allclose(np.abs(np.sum(se3.quaternions_from_rotvecs(r) * Rotation.from_rotvec(r).as_quat(), -1)), 1)
