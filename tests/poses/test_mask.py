"""Gripper-mask estimation (§3.3): steady pixels while the scene moves, compared with the true mask."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from spartn.cli import app
from spartn.poses import estimate_gripper_mask, iou


def test_iou_basics():
    a = np.zeros((4, 4), bool)
    a[:2] = True
    b = np.zeros((4, 4), bool)
    b[1:3] = True
    assert iou(a, a) == 1.0 and iou(a, b) == pytest.approx(1 / 3) and iou(a, ~a) == 0.0


def test_estimated_mask_matches_painted_gripper(scene):
    mask = estimate_gripper_mask([scene.images], dilate=0)
    assert iou(mask, scene.gripper_mask) >= 0.9


def test_plain_background_in_every_frame_is_not_gripper(scene):
    """A steady region that does not touch the border (a sticker on the lens) is not taken for the gripper."""
    images = scene.images.copy()
    images[:, 10:20, 40:55] = 200
    mask = estimate_gripper_mask([images], dilate=0)
    assert not mask[10:20, 40:55].any()
    assert iou(mask, scene.gripper_mask) >= 0.9


def test_needs_two_frames(scene):
    with pytest.raises(ValueError, match="at least 2 frames"):
        estimate_gripper_mask([scene.images[:1]])


def test_estimate_mask_cli(scene_file, tmp_path):
    path, _, _ = scene_file
    out = tmp_path / "mask.png"
    res = CliRunner().invoke(app, ["estimate-mask", str(path), "--out", str(out), "--json", "--dilate", "0"])
    assert res.exit_code == 0, res.output
    r = json.loads(res.output)
    assert r["iou"] >= 0.9 and r["frames"] == 12 and out.exists()
    import imageio.v3 as iio

    png = iio.imread(out)
    assert set(np.unique(png)) <= {0, 255}
    np.testing.assert_array_equal(png > 127, estimate_gripper_mask([scene_file[1].images], dilate=0))


def test_gripper_shading_changes_do_not_hide_it(scene):
    """A rigid gripper under a world-fixed light brightens and darkens as the hand turns (benchmark)."""
    images = scene.images.astype(np.float32)
    gain = np.linspace(0.6, 1.4, len(images))[:, None]
    images[:, scene.gripper_mask] *= gain[..., None]
    images = np.clip(images, 0, 255).astype(np.uint8)
    assert iou(estimate_gripper_mask([images], dilate=0), scene.gripper_mask) >= 0.9
