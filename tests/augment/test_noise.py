"""--alpha/--beta auto (issue 17): NoiseDist's bounds from the demos' own p90 motion per step."""

from __future__ import annotations

import numpy as np
import pytest

from spartn.augment.noise import auto_noise_bounds, resolve_noise
from spartn.data import CameraInfo, DatasetMeta, Demo, write_demos
from spartn.geometry import encode_action, make_pose, pose_from_vector


def _file(tmp_path, angles_deg, trans_mm):
    """One demo whose open steps rotate about z by ``angles_deg`` and translate along x by ``trans_mm``; a close."""
    n = len(angles_deg) + 1
    T = [pose_from_vector(np.array([t / 1000, 0, 0, 0, 0, np.deg2rad(a)])) for a, t in zip(angles_deg, trans_mm,
                                                                                           strict=True)]
    scale = np.array([0.06] * 3 + [np.pi / 6] * 3 + [1.0])
    actions = np.concatenate([encode_action(np.stack(T), -np.ones(n - 1), scale),
                              encode_action(np.eye(4)[None], np.ones(1), scale)])
    demo = Demo(name="demo_0", images=np.zeros((n, 8, 8, 3), np.uint8), T_world_ee=np.tile(np.eye(4), (n, 1, 1)),
                actions=actions, rewards=np.zeros(n), dones=np.arange(n) == n - 1, gripper_qpos=np.zeros((n, 2)))
    camera = CameraInfo(K=np.array([[4.0, 0, 4], [0, 4.0, 4], [0, 0, 1]]), T_ee_cam=make_pose(np.eye(3), np.zeros(3)),
                        height=8, width=8)
    meta = DatasetMeta(camera=camera, gripper_mask=np.zeros((8, 8), bool), action_scale=scale)
    return write_demos(tmp_path / "d.hdf5", [demo], meta, valid_fraction=0.0)


def test_auto_bounds_are_a_multiple_of_the_p90_step(tmp_path):
    angles = np.arange(1.0, 11.0)  # 1..10 degrees: numpy's p90 (linear) = 9.1
    trans = np.arange(10.0, 110.0, 10.0)  # 10..100 mm: p90 = 91 mm... capped by the action bounds at 60 mm
    trans = np.minimum(trans, 55.0)
    path = _file(tmp_path, angles, trans)
    b = auto_noise_bounds(path, multiple=2.0)
    assert b["rotation_p90_rad"] == pytest.approx(np.deg2rad(9.1), rel=1e-5)
    assert b["alpha"] == pytest.approx(2 * np.deg2rad(9.1), rel=1e-5)
    assert b["translation_p90_m"] == pytest.approx(np.percentile(trans, 90) / 1000, rel=1e-5)
    assert b["beta"] == pytest.approx(2 * np.percentile(trans, 90) / 1000, rel=1e-5)


def test_resolve_keeps_numbers_and_records_auto(tmp_path):
    path = _file(tmp_path, [2.0] * 5, [20.0] * 5)
    assert resolve_noise(path, 0.2, 0.003) == (0.2, 0.003, None)
    a, b, record = resolve_noise(path, "auto", 0.003)
    assert a == pytest.approx(np.deg2rad(2.0), rel=1e-5) and b == 0.003 and record["auto"] == ["alpha"]
    with pytest.raises(ValueError, match="positive"):
        auto_noise_bounds(path, multiple=0.0)


def test_cli_alpha_auto_records_the_bound_it_derived(tmp_path, small_dataset):
    import json

    import h5py
    from typer.testing import CliRunner

    from spartn.cli import app
    from spartn.data.stats import action_stats

    path, _, _ = small_dataset
    out = tmp_path / "aug.hdf5"
    result = CliRunner().invoke(app, ["augment", str(path), "--synth", "homography",
                                      "--n-aug", "2", "--steps", "static", "--alpha", "auto", "--noise-multiple",
                                      "0.5", "--out", str(out), "--quiet"])
    assert result.exit_code == 0, result.output
    p90 = np.deg2rad(action_stats(path)["actions"]["rotation_deg"]["p90"])
    with h5py.File(out, "r") as f:
        attrs = f["data"].attrs
        assert attrs["alpha"] == pytest.approx(0.5 * p90, rel=1e-6)
        record = json.loads(attrs["noise_auto"])
    assert record["auto"] == ["alpha"] and record["multiple"] == 0.5
    bad = CliRunner().invoke(app, ["augment", str(path), "--alpha", "big", "--out", str(tmp_path / "x.hdf5")])
    # the app raises the one-line input error that main() prints with exit 2
    assert "--alpha 'big': a number or auto" in str(bad.exception) and not (tmp_path / "x.hdf5").exists()
