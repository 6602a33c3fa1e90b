"""Specification of spartn.geometry (DESIGN §1–2, paper Eq. 5–10) as properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from spartn import geometry as g

finite = st.floats(-1.0, 1.0, allow_nan=False)
seeds = st.integers(0, 2**32 - 1)


def random_poses(rng, n, trans=0.5):
    return g.make_pose(
        Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix(), rng.uniform(-trans, trans, (n, 3))
    )


@given(seeds)
def test_invert_is_inverse(seed):
    T = random_poses(np.random.default_rng(seed), 8)
    np.testing.assert_allclose(T @ g.invert(T), np.broadcast_to(np.eye(4), T.shape), atol=1e-12)


@given(seeds)
def test_pos_quat_round_trip(seed):
    T = random_poses(np.random.default_rng(seed), 6)
    pos, quat = g.pos_quat_from_pose(T)
    assert np.all(quat[:, 3] >= 0)
    np.testing.assert_allclose(g.pose_from_pos_quat(pos, quat), T, atol=1e-12)


@given(arrays(np.float64, (5, 7), elements=finite))
def test_encode_decode_round_trip(a):
    a = a.copy()
    a[:, 4] *= 0.9  # pitch of ±π/6·0.9 keeps extrinsic-xyz Euler angles unique
    T, grip = g.decode_action(a)
    np.testing.assert_allclose(g.encode_action(T, grip), a, atol=1e-9)


@given(seeds)
def test_decode_encode_round_trip_on_transforms(seed):
    rng = np.random.default_rng(seed)
    T = g.pose_from_vector(np.column_stack([rng.uniform(-0.06, 0.06, (7, 3)), rng.uniform(-0.5, 0.5, (7, 3))]))
    a = g.encode_action(T, np.ones(7))
    T2, grip = g.decode_action(a)
    np.testing.assert_allclose(T2, T, atol=1e-12)
    np.testing.assert_array_equal(grip, 1.0)


def test_encode_layout_matches_design():
    """[dx, dy, dz, rx, ry, rz, g] / action_scale with extrinsic-xyz Euler angles (R = Rz·Ry·Rx)."""
    rx, ry, rz = 0.1, -0.2, 0.3
    R = (
        Rotation.from_euler("z", rz).as_matrix()
        @ Rotation.from_euler("y", ry).as_matrix()
        @ Rotation.from_euler("x", rx).as_matrix()
    )
    T = g.make_pose(R, [0.03, -0.06, 0.0])
    a = g.encode_action(T, -1.0)
    expected = np.array([0.5, -1.0, 0.0, rx / (np.pi / 6), ry / (np.pi / 6), rz / (np.pi / 6), -1.0])
    np.testing.assert_allclose(a, expected, atol=1e-12)


def test_bad_action_scale_is_rejected():
    with pytest.raises(ValueError, match="action_scale"):
        g.encode_action(np.eye(4), 1.0, action_scale=[1, 1, 1])


@given(seeds, st.floats(0.0, 0.5), st.floats(0.0, 0.01))
def test_noise_bounds(seed, alpha, beta):
    eps = g.sample_noise(np.random.default_rng(seed), 200, alpha, beta)
    v = g.pose_to_vector(eps)
    assert eps.shape == (200, 4, 4)
    assert np.all(np.abs(v[:, :3]) <= beta + 1e-15)
    assert np.all(np.abs(v[:, 3:]) <= alpha + 1e-9)


def test_noise_is_uniform_and_seeded():
    eps = g.sample_noise(np.random.default_rng(3), 20000, 0.2, 0.003)
    v = g.pose_to_vector(eps)
    # U(−a, a) has std a/√3; every dimension is used.
    np.testing.assert_allclose(v.std(axis=0), [0.003 / np.sqrt(3)] * 3 + [0.2 / np.sqrt(3)] * 3, rtol=0.03)
    np.testing.assert_array_equal(eps, g.sample_noise(np.random.default_rng(3), 20000, 0.2, 0.003))


@settings(max_examples=50)
@given(seeds)
def test_corrective_action_reaches_the_expert_target(seed):
    """Eq. 6: T_world_eetilde @ (ε⁻¹ a) == T_world_ee @ a."""
    rng = np.random.default_rng(seed)
    T_world_ee = random_poses(rng, 10)
    a = g.pose_from_vector(np.column_stack([rng.uniform(-0.06, 0.06, (10, 3)), rng.uniform(-0.5, 0.5, (10, 3))]))
    eps = g.sample_noise(rng, 10, 0.2, 0.003)
    lhs = g.perturb(T_world_ee, eps) @ g.corrective_action(eps, a)
    np.testing.assert_allclose(lhs, T_world_ee @ a, atol=1e-9)


def test_identity_noise_keeps_action():
    a = g.pose_from_vector(np.array([0.01, 0.02, 0.03, 0.1, 0.2, 0.3]))
    np.testing.assert_allclose(g.corrective_action(np.eye(4), a), a, atol=1e-15)


def _colmap_like(T_world_cam, beta, T_nerf_world):
    H = T_nerf_world @ T_world_cam
    H[:, :3, 3] *= beta
    return H


@given(seeds, st.floats(0.05, 20.0))
def test_beta_and_frame_recovered_exactly(seed, beta):
    rng = np.random.default_rng(seed)
    T_world_cam = random_poses(rng, 12, trans=0.3)
    T_nerf_world = random_poses(rng, 1, trans=2.0)[0]
    got_beta, got_T = g.solve_scale_and_frame(T_world_cam, _colmap_like(T_world_cam, beta, T_nerf_world))
    assert abs(got_beta - beta) <= 1e-6 * beta
    np.testing.assert_allclose(got_T, np.broadcast_to(T_nerf_world, got_T.shape), atol=1e-8)
    # Round trip through the rendering-side helper (Eq. 3–4).
    np.testing.assert_allclose(
        g.world_to_nerf_camera(T_world_cam, got_T, got_beta), _colmap_like(T_world_cam, beta, T_nerf_world), atol=1e-8
    )


@settings(max_examples=30)
@given(seeds, st.floats(0.2, 5.0))
def test_beta_robust_to_calibration_noise(seed, beta):
    """1 mm / 0.5° noise on the calibrated poses → β within 2 % (a wrist trajectory spanning ~0.3 m)."""
    rng = np.random.default_rng(seed)
    T_world_cam = random_poses(rng, 20, trans=0.15)
    H = _colmap_like(T_world_cam, beta, random_poses(rng, 1, trans=1.0)[0])
    noise = g.make_pose(
        Rotation.from_rotvec(rng.normal(size=(20, 3)) * np.deg2rad(0.5) / np.sqrt(3)).as_matrix(),
        rng.normal(size=(20, 3)) * 0.001 / np.sqrt(3),
    )
    got_beta, _ = g.solve_scale_and_frame(T_world_cam @ noise, H)
    assert abs(got_beta - beta) <= 0.02 * beta


def test_solve_rejects_degenerate_input():
    T = np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
    with pytest.raises(ValueError, match="unobservable"):
        g.solve_scale_and_frame(T, T)
    with pytest.raises(ValueError, match="matching"):
        g.solve_scale_and_frame(T[:1], T[:1])
