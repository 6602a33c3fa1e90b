"""Eq. 8–10 wrapped with trust checks: exact recovery on synthetic pairs, rejection of inconsistent ones."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from spartn.geometry import invert, pose_from_vector, rotation_angle
from spartn.poses import align, corrupt_poses
from spartn.poses.solution import check_alignment, trusted_alignment
from tests.poses.conftest import random_poses


def _colmap_like(T_world_cam, T_nerf_world, beta):
    H = T_nerf_world @ T_world_cam
    H[:, :3, 3] *= beta
    return SimpleNamespace(registered=np.ones(len(T_world_cam), bool), H_nerf_cam=H)


def test_align_recovers_beta_and_frame_from_exact_pairs():
    rng = np.random.default_rng(0)
    T_world_cam = random_poses(rng, 10)
    T_nerf_world = pose_from_vector(np.array([0.5, -1.0, 2.0, 0.3, -0.7, 1.1]))
    a = align(T_world_cam, _colmap_like(T_world_cam, T_nerf_world, beta=7.5))
    assert a.beta == pytest.approx(7.5, rel=1e-9)
    np.testing.assert_allclose(a.T_nerf_world, np.broadcast_to(T_nerf_world, (10, 4, 4)), atol=1e-9)
    np.testing.assert_allclose(a.T_nerf_world_mean, T_nerf_world, atol=1e-9)
    assert a.residual_mm < 1e-6 and a.center_error_mm_mean < 1e-6 and a.rotation_error_deg_mean < 1e-6
    assert check_alignment(a, 10, 10) is None


def test_align_uses_only_registered_frames():
    rng = np.random.default_rng(1)
    T_world_cam = random_poses(rng, 8)
    res = _colmap_like(T_world_cam, np.eye(4), beta=2.0)
    res.registered[[1, 5]] = False
    res.H_nerf_cam[[1, 5]] = np.nan
    a = align(T_world_cam, res)
    assert a.T_nerf_world.shape == (6, 4, 4) and a.beta == pytest.approx(2.0)


def test_corrupt_poses_has_exact_magnitudes():
    rng = np.random.default_rng(2)
    T = random_poses(rng, 20)
    noisy = corrupt_poses(T, noise_mm=5.0, noise_deg=1.0, seed=3)
    delta = invert(T) @ noisy
    np.testing.assert_allclose(np.linalg.norm(delta[:, :3, 3], axis=1), 0.005, rtol=1e-9)
    np.testing.assert_allclose(np.rad2deg(rotation_angle(delta[:, :3, :3])), 1.0, rtol=1e-6)
    np.testing.assert_array_equal(noisy, corrupt_poses(T, 5.0, 1.0, seed=3))


def test_noisy_calibration_still_gives_accurate_aligned_centres():
    """With exact COLMAP poses, 5 mm / 1° calibration noise averages out in the mean frame."""
    rng = np.random.default_rng(4)
    T_true = random_poses(rng, 30) @ pose_from_vector(np.zeros(6))
    T_true[:, :3, 3] *= 0.3  # a compact, wrist-sized trajectory
    noisy = corrupt_poses(T_true, 5.0, 1.0, seed=5)
    a = align(noisy, _colmap_like(T_true, pose_from_vector(np.array([1, 2, 3, 0.1, 0.2, 0.3])), 3.0),
              T_world_cam_true=T_true)
    assert a.beta == pytest.approx(3.0, rel=0.05)
    assert a.center_error_mm_mean < 3.0
    assert 3.0 < a.residual_mm < 15.0  # the noise shows up in Eq. 8's residual


@pytest.mark.parametrize("seed", range(5))
def test_shuffled_colmap_poses_are_never_trusted(seed):
    rng = np.random.default_rng(seed)
    T = random_poses(rng, 12)
    res = _colmap_like(T, np.eye(4), 1.0)
    res.H_nerf_cam = res.H_nerf_cam[rng.permutation(12)]
    alignment, reason = trusted_alignment(T, res)
    assert reason is not None and ("disagree" in reason or "beta fit failed" in reason) and "\n" not in reason


def test_too_few_registered_frames_are_never_trusted():
    rng = np.random.default_rng(7)
    T = random_poses(rng, 6)
    res = _colmap_like(T, np.eye(4), 1.0)
    res.registered[2:] = False
    alignment, reason = trusted_alignment(T, res)
    assert alignment is None and reason == "COLMAP registered 2/6 frames (need >= 3)"
