"""COLMAP via pycolmap (Alg. 1 line 5) on a small textured scene with known poses."""

from __future__ import annotations

import numpy as np
import pytest

from spartn.poses import align, colmap_poses, corrupt_poses
from spartn.poses.colmap import ColmapError


def test_incremental_mapping_registers_most_frames(scene, colmap_result):
    r = colmap_result
    assert r.registered.shape == (12,) and r.num_registered >= 11
    assert r.H_nerf_cam.shape == (12, 4, 4) and np.isfinite(r.H_nerf_cam[r.registered]).all()
    assert np.isnan(r.H_nerf_cam[~r.registered]).all()
    np.testing.assert_array_equal(r.K, scene.K)  # known intrinsics are held fixed
    assert r.num_points3D > 100 and r.mean_reprojection_error < 1.5
    # Accuracy is not asserted here: on this near-planar scene incremental mapping may land in a
    # self-consistent wrong model; camera_poses detects that (tests/poses/test_solution.py).


def test_calibration_initialised_model_corrects_noisy_poses(scene):
    """Triangulate + bundle-adjust from 5 mm / 1° noisy calibration: the aligned poses beat the noise."""
    noisy = corrupt_poses(scene.T_world_cam, 5.0, 1.0, seed=1)
    r = colmap_poses(scene.images, K=scene.K, mask=scene.gripper_mask, init_poses=noisy, seed=0)
    assert r.num_registered >= 11
    a = align(noisy, r, T_world_cam_true=scene.T_world_cam)
    noisy_err = np.linalg.norm(noisy[:, :3, 3] - scene.T_world_cam[:, :3, 3], axis=1).mean() * 1e3
    assert noisy_err == pytest.approx(5.0)
    assert a.center_error_mm_mean < 3.0 and a.rotation_error_deg_mean < 1.0


def test_same_seed_same_poses(scene, colmap_result):
    again = colmap_poses(scene.images, K=scene.K, mask=scene.gripper_mask, seed=0)
    np.testing.assert_array_equal(again.registered, colmap_result.registered)
    np.testing.assert_allclose(again.H_nerf_cam, colmap_result.H_nerf_cam, atol=1e-9)


def test_scan_views_registered_together(scene, tmp_path):
    noisy = corrupt_poses(scene.T_world_cam, 5.0, 1.0, seed=1)
    noisy_scan = corrupt_poses(scene.T_world_cam_scan, 5.0, 1.0, seed=2)
    r = colmap_poses(scene.images, K=scene.K, mask=scene.gripper_mask, scan_images=scene.scan_images,
                     matcher="exhaustive", workdir=tmp_path / "colmap", init_poses=noisy, init_poses_scan=noisy_scan)
    assert r.scan_registered is not None and r.scan_registered.shape == (6,)
    # The 6-view ring is 60° apart: its far side shares no texture with the approach, so about half registers.
    assert r.num_registered >= 11 and r.scan_registered.sum() >= 3
    assert np.isfinite(r.H_nerf_cam_scan[r.scan_registered]).all()
    # One model: the demo frames stay accurate with the scan views in it; scan views are weaker (they
    # overlap the demo less), measured 3.5 mm mean / 13 mm max here, so only a coarse bound is asserted.
    assert align(noisy, r, T_world_cam_true=scene.T_world_cam).center_error_mm_mean < 3.0
    T_all = np.concatenate([scene.T_world_cam_scan, scene.T_world_cam])
    both = type(r)(registered=np.concatenate([r.scan_registered, r.registered]),
                   H_nerf_cam=np.concatenate([r.H_nerf_cam_scan, r.H_nerf_cam]), K=r.K, num_points3D=0)
    assert align(np.concatenate([noisy_scan, noisy]), both, T_world_cam_true=T_all).center_error_mm_mean < 5.0
    # COLMAP's mask convention: 0 = ignore, written per image as <name>.png.
    from PIL import Image

    m = np.asarray(Image.open(tmp_path / "colmap" / "masks" / "demo_0000.png.png"))  # at 2x (upsample)
    assert m.shape == (192, 192) and (m[::2, ::2][scene.gripper_mask] == 0).all() and (m[:80] == 255).all()


def test_textureless_images_build_no_model():
    flat = np.full((6, 48, 48, 3), 128, np.uint8)
    with pytest.raises(ColmapError, match="no model"):
        colmap_poses(flat, K=np.array([[24.0, 0, 24], [0, 24, 24], [0, 0, 1]]))


def test_bad_arguments():
    with pytest.raises(ValueError, match="matcher"):
        colmap_poses(np.zeros((3, 8, 8, 3), np.uint8), matcher="vocab")
    with pytest.raises(ValueError, match="uint8"):
        colmap_poses(np.zeros((3, 8, 8, 3), np.float32))
