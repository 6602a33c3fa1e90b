"""camera_poses: the training poses the NeRF/augment stages get, and its one-line failures (App. C.2)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

from spartn.bench.scenes import synthetic_demo
from spartn.cli import app
from spartn.data import DatasetError
from spartn.geometry import pose_from_vector
from spartn.poses import PoseError, align, camera_poses, corrupt_poses


def test_calibration_is_exact_identity_frame(scene):
    demo, camera = synthetic_demo(scene)
    sol = camera_poses(demo, camera, scene.gripper_mask, method="calibration")
    np.testing.assert_array_equal(sol.frames, np.arange(12))
    np.testing.assert_allclose(sol.T_nerf_cam, scene.T_world_cam)
    np.testing.assert_allclose(sol.T_nerf_world, np.broadcast_to(np.eye(4), (12, 4, 4)))
    assert sol.beta == 1.0 and sol.registered.all()


def test_colmap_solution_is_metric_and_maps_perturbations(scene):
    demo, camera = synthetic_demo(scene)
    noisy = corrupt_poses(scene.T_world_cam, 5.0, 1.0, seed=1)
    sol = camera_poses(demo, camera, scene.gripper_mask, method="colmap", T_world_cam=noisy)
    assert sol.method == "colmap" and sol.registered.mean() >= 0.9 and sol.beta == 1.0
    a = align(noisy, sol.colmap, T_world_cam_true=scene.T_world_cam)
    assert a.center_error_mm_mean < 3.0 and a.rotation_error_deg_mean < 1.0
    # Field frame is metric: the camera path has its true length (COLMAP's own units are beta_colmap per m).
    true_path = np.linalg.norm(np.diff(scene.T_world_cam[:, :3, 3], axis=0), axis=1).sum()
    nerf_path = np.linalg.norm(np.diff(sol.T_nerf_cam[:, :3, 3], axis=0), axis=1).sum()
    assert nerf_path == pytest.approx(true_path, rel=0.03)
    # A perturbation δ of the calibrated camera k lands on the COLMAP camera k moved by δ (Eq. 3-4, 10).
    delta = pose_from_vector(np.array([0.003, -0.002, 0.001, 0.1, -0.05, 0.2]))
    for k in (0, 5, 11):
        np.testing.assert_allclose(sol.to_nerf(noisy[k] @ delta, step=k), sol.T_nerf_cam[k] @ delta, atol=1e-12)


def _short_demo(scene, n):
    demo, camera = synthetic_demo(scene)
    actions = demo.actions.copy()
    actions[n:, 6] = 1.0  # gripper closes at step n: static window = first n frames
    return demo.replace(actions=actions), camera


def test_too_few_frames_is_one_line_error_or_fallback(scene):
    demo, camera = _short_demo(scene, 2)
    with pytest.raises(PoseError) as err:
        camera_poses(demo, camera, scene.gripper_mask, method="colmap", path="demos.hdf5")
    msg = str(err.value)
    assert isinstance(err.value, DatasetError) and "\n" not in msg
    assert msg.startswith("demos.hdf5: demo_0: obs/robot0_eye_in_hand_image:") and "need >= 3" in msg
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        sol = camera_poses(demo, camera, scene.gripper_mask, method="colmap", fallback="calibration")
    assert sol.method == "calibration" and "need >= 3" in sol.fallback_reason
    np.testing.assert_allclose(sol.T_nerf_cam, scene.T_world_cam[:2])


def test_calibration_that_contradicts_colmap_is_rejected(scene):
    """Calibration poses from another trajectory: the beta fit residual exposes it, never a silent field."""
    demo, camera = synthetic_demo(scene)
    wrong = scene.T_world_cam[::-1].copy()
    with pytest.raises(PoseError, match="disagree|do not match calibration") as err:
        camera_poses(demo, camera, scene.gripper_mask, method="colmap", T_world_cam=wrong, attempts=1)
    assert "\n" not in str(err.value)


def test_textureless_demo_fails_cleanly(scene):
    demo, camera = synthetic_demo(scene)
    demo = demo.replace(images=np.full_like(demo.images, 90))
    with pytest.raises(PoseError, match="COLMAP built no model"):
        camera_poses(demo, camera, scene.gripper_mask, method="colmap", attempts=1)


def test_bad_method():
    with pytest.raises(PoseError, match="pose method"):
        camera_poses(type("D", (), {"name": "demo_0"})(), None, None, method="sfm")


def test_poses_cli_json(scene_file):
    path, _, _ = scene_file
    res = CliRunner().invoke(app, ["poses", str(path), "--demo", "0", "--json", "--noise-mm", "5", "--noise-deg", "1"])
    assert res.exit_code == 0, res.output
    r = json.loads(res.output.strip().splitlines()[-1])
    assert {"registered", "beta", "center_error_mm_mean", "rotation_error_deg_mean"} <= set(r)
    assert r["registered"] >= 11 and r["center_error_mm_mean"] < 3.0 and r["beta"] > 0


def test_poses_cli_bad_demo_is_one_line(scene_file):
    import subprocess
    import sys

    path, _, _ = scene_file
    out = subprocess.run([sys.executable, "-m", "spartn.cli", "poses", str(path), "--demo", "7"],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "demo_7" in out.stderr


def test_demo_poses_cover_every_step(scene):
    demo, camera = _short_demo(scene, 6)
    sol = camera_poses(demo, camera, scene.gripper_mask, method="calibration")
    np.testing.assert_array_equal(sol.frames, np.arange(6))
    np.testing.assert_allclose(sol.demo_poses(demo, camera), scene.T_world_cam)
