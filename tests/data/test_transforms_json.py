"""nerfstudio transforms.json export/import: OpenGL on disk, OpenCV in memory, mask 0 = ignore."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spartn.data import DatasetError, load_demos
from spartn.data.transforms_json import CV_TO_GL, export_demo, read_transforms


def test_export_then_read(tmp_path, small_dataset):
    path, _, meta = small_dataset
    out = export_demo(path, 1, tmp_path / "tf")
    d = load_demos(path, ["demo_1"])[0][0]
    views = read_transforms(out)
    np.testing.assert_array_equal(views.images, d.images)
    np.testing.assert_allclose(views.T_nerf_cam, d.T_world_cam(meta.camera), atol=1e-9)
    np.testing.assert_allclose(views.K, meta.camera.K)
    np.testing.assert_array_equal(views.mask, meta.gripper_mask)
    raw = json.loads(out.read_text())
    # On disk the matrix is OpenGL: camera z axis points backwards.
    T_gl = np.asarray(raw["frames"][0]["transform_matrix"])
    np.testing.assert_allclose(T_gl[:3, 2], -d.T_world_cam(meta.camera)[0, :3, 2], atol=1e-9)
    assert {"fl_x", "fl_y", "cx", "cy", "w", "h", "mask_path"} <= raw.keys()


def test_cv_gl_flip_is_involution():
    """DESIGN §1: c2w_gl = c2w_cv @ diag(1, -1, -1, 1): OpenCV's +y down / +z forward are OpenGL's -y / -z."""
    np.testing.assert_array_equal(CV_TO_GL, np.diag([1.0, -1.0, -1.0, 1.0]))
    np.testing.assert_array_equal(CV_TO_GL @ CV_TO_GL, np.eye(4))
    # A point 2 m in front of the camera, 0.5 m right of and 0.25 m below its axis (OpenCV camera frame) is at
    # (0.5, -0.25, -2) in the OpenGL camera frame (y up, looking down -z).
    p_cv = np.array([0.5, 0.25, 2.0, 1.0])
    np.testing.assert_array_equal(CV_TO_GL @ p_cv, [0.5, -0.25, -2.0, 1.0])
    # A camera at (1, 2, 3) with OpenCV axes = world axes: its OpenGL pose keeps the centre, flips y and z.
    c2w_cv = np.eye(4)
    c2w_cv[:3, 3] = [1.0, 2.0, 3.0]
    np.testing.assert_array_equal(c2w_cv @ CV_TO_GL, [[1, 0, 0, 1], [0, -1, 0, 2], [0, 0, -1, 3], [0, 0, 0, 1]])


def test_bad_transforms_name_the_field(tmp_path):
    p = tmp_path / "transforms.json"
    p.write_text(
        json.dumps({"fl_x": 10, "w": 4, "h": 4, "frames": [{"file_path": "a.png", "transform_matrix": [[1]]}]})
    )
    with pytest.raises(DatasetError, match=r"frames\[0\]: transform_matrix"):
        read_transforms(p)
    p.write_text("{")
    with pytest.raises(DatasetError, match="not JSON"):
        read_transforms(p)
