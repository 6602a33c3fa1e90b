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
    with pytest.raises(ValueError, match=r"^camera centres do not move: beta is unobservable$"):  # one line
        g.solve_scale_and_frame(T, T)
    with pytest.raises(ValueError, match="matching"):
        g.solve_scale_and_frame(T[:1], T[:1])


# ---- edges the properties above leave open (found by mutation testing, docs/testing.md) ----------------------


def test_make_pose_broadcasts_rotations_and_translations():
    R = Rotation.from_euler("z", [[0.1], [0.2], [0.3]]).as_matrix()
    t = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    one_R = g.make_pose(R[0], t)  # (3, 3) with (2, 3) → (2, 4, 4)
    assert one_R.shape == (2, 4, 4)
    np.testing.assert_array_equal(one_R[:, :3, :3], np.broadcast_to(R[0], (2, 3, 3)))
    np.testing.assert_array_equal(one_R[:, :3, 3], t)
    one_t = g.make_pose(R, t[0])  # (3, 3, 3) with (3,) → (3, 4, 4)
    assert one_t.shape == (3, 4, 4)
    np.testing.assert_array_equal(one_t[:, :3, 3], np.broadcast_to(t[0], (3, 3)))
    np.testing.assert_array_equal(one_t[:, 3], np.broadcast_to([0.0, 0, 0, 1], (3, 4)))


def test_single_and_nested_batches():
    """Every function takes (..., 4, 4): one pose, and a (2, 3) batch, give the per-pose answers."""
    rng = np.random.default_rng(0)
    T = random_poses(rng, 6).reshape(2, 3, 4, 4)
    v = g.pose_to_vector(T)
    assert v.shape == (2, 3, 6)
    np.testing.assert_allclose(v[1, 2], g.pose_to_vector(T[1, 2]), atol=1e-15)
    np.testing.assert_allclose(g.pose_from_vector(v), T, atol=1e-12)
    pos, quat = g.pos_quat_from_pose(T)
    assert pos.shape == (2, 3, 3) and quat.shape == (2, 3, 4)
    np.testing.assert_allclose(g.pose_from_pos_quat(pos[0, 1], quat[0, 1]), T[0, 1], atol=1e-12)
    np.testing.assert_allclose(g.pose_from_pos_quat(pos, quat), T, atol=1e-12)
    assert g.rotation_angle(T[..., :3, :3]).shape == (2, 3)


def test_low_precision_inputs_are_computed_in_float64():
    """float32 inputs (HDF5 stores poses as float32) are widened first: the answers are the float64 answers of
    the widened values, in float64."""
    rng = np.random.default_rng(1)
    T32 = random_poses(rng, 5, trans=3.0).astype(np.float32)
    T64 = T32.astype(np.float64)
    inv = g.invert(T32)
    assert inv.dtype == np.float64
    np.testing.assert_allclose(inv, g.invert(T64), rtol=0, atol=1e-15)
    pos, quat = g.pos_quat_from_pose(T32)
    assert pos.dtype == np.float64 and quat.dtype == np.float64
    H = T64.copy()
    H[:, :3, 3] *= 3.7
    b32, F32 = g.solve_scale_and_frame(T32, H.astype(np.float32))
    b64, F64 = g.solve_scale_and_frame(T64, H.astype(np.float32).astype(np.float64))
    assert b32 == b64
    np.testing.assert_allclose(F32, F64, rtol=0, atol=1e-13)


def test_rotation_angle_known_values():
    R = Rotation.from_rotvec([[0.0, 0.0, 0.3], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0]]).as_matrix()
    np.testing.assert_allclose(g.rotation_angle(R), [0.3, 0.5, 0.0], atol=1e-12)
    assert g.rotation_angle(R[0]).shape == ()


def test_clip_action_clips_to_unit_box_and_flags_rows():
    a = np.array([[0.5, -0.2, 0.0, 0.1, 0.9, -1.0, 1.0], [1.5, 0.0, 0.0, 0.0, 0.0, -3.0, -1.0]])
    clipped, was = g.clip_action(a)
    np.testing.assert_array_equal(clipped[0], a[0])  # ±1 exactly is inside
    np.testing.assert_array_equal(clipped[1], [1.0, 0.0, 0.0, 0.0, 0.0, -1.0, -1.0])
    np.testing.assert_array_equal(was, [False, True])
    one, flag = g.clip_action([0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 1.0])
    assert one.shape == (7,) and flag.shape == () and bool(flag)
    assert g.clip_action(a.astype(np.float32))[0].dtype == np.float64  # labels are float64 until the writer


def test_decode_uses_the_given_action_scale():
    scale = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 1.0])
    T, grip = g.decode_action(np.array([0.5, -0.5, 1.0, 0.0, 0.0, 0.0, 1.0]), scale)
    np.testing.assert_allclose(T[:3, 3], [0.05, -0.1, 0.3], atol=1e-15)
    assert grip == 1.0
    for bad in ([0.06, 0.06, 0.0, 0.5, 0.5, 0.5, 1.0], [0.06] * 6 + [-1.0]):
        with pytest.raises(ValueError, match="7 positive"):
            g.decode_action(np.zeros(7), bad)


def test_noise_rejects_each_negative_bound():
    for alpha, beta in ((-0.1, 0.0), (0.0, -0.1)):
        with pytest.raises(ValueError, match="non-negative"):
            g.sample_noise(np.random.default_rng(0), 2, alpha, beta)


def test_world_to_nerf_camera_defaults_to_the_simulation_frame():
    T = random_poses(np.random.default_rng(2), 3)
    np.testing.assert_array_equal(g.world_to_nerf_camera(T, np.eye(4)), T)  # sim: T_nerf_world = I, β = 1


def test_solve_scale_edges():
    rng = np.random.default_rng(3)
    T_world_cam = random_poses(rng, 2, trans=0.01)  # two frames, centimetres apart: still observable
    beta, _ = g.solve_scale_and_frame(T_world_cam, _colmap_like(T_world_cam, 2.5, np.eye(4)))
    assert abs(beta - 2.5) < 1e-9
    with pytest.raises(ValueError, match="matching"):
        g.solve_scale_and_frame(random_poses(rng, 3), random_poses(rng, 4))
    # COLMAP moving at right angles to calibration: Σ⟨x, y⟩ = 0, so β = 0 is refused like a negative one.
    A = np.stack([np.eye(4), g.make_pose(np.eye(3), [0.1, 0.0, 0.0])])
    B = np.stack([np.eye(4), g.make_pose(np.eye(3), [0.0, 0.1, 0.0])])
    with pytest.raises(ValueError, match="non-positive"):
        g.solve_scale_and_frame(A, B)


def test_pose_error_is_distance_and_geodesic_angle():
    pose_error = g.pose_error

    T_a = g.make_pose(Rotation.from_euler("z", 0.3).as_matrix(), np.array([1.0, 2.0, 3.0]))
    T_b = T_a @ g.make_pose(Rotation.from_rotvec([0.0, 0.4, 0.0]).as_matrix(), np.array([0.0, 0.0, 0.0]))
    T_b[:3, 3] += [0.03, -0.04, 0.0]
    pos, rot = pose_error(T_a, T_b)
    assert pos == pytest.approx(0.05) and rot == pytest.approx(0.4)
    assert pose_error(T_b, T_a) == pytest.approx((pos, rot))
