"""Round trips of the DESIGN §3 layout through write_demos / load_demos / validate."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from spartn.data import DatasetError, load_demos, read_meta, validate
from spartn.data.schema import GRIPPER_MASK_PATH


def test_round_trip(small_dataset):
    path, demos, meta = small_dataset
    loaded, got_meta = load_demos(path)
    assert [d.name for d in loaded] == [d.name for d in demos]
    for a, b in zip(loaded, demos, strict=True):
        np.testing.assert_array_equal(a.images, b.images)
        np.testing.assert_allclose(a.T_world_ee, b.T_world_ee, atol=1e-6)  # float32 storage
        np.testing.assert_allclose(a.actions, b.actions, atol=1e-6)
        assert a.object == b.object and a.success == b.success
        assert a.attrs["scene"] == b.attrs["scene"]
    np.testing.assert_array_equal(got_meta.gripper_mask, meta.gripper_mask)
    np.testing.assert_allclose(got_meta.camera.K, meta.camera.K)
    np.testing.assert_allclose(got_meta.camera.T_ee_cam, meta.camera.T_ee_cam)
    np.testing.assert_allclose(got_meta.action_scale, meta.action_scale)
    assert got_meta.env_args == {"env": "test"}
    assert sorted(got_meta.train + got_meta.valid) == sorted(d.name for d in demos)
    assert got_meta.valid and not set(got_meta.valid) & set(got_meta.train)


def test_validate_summary(small_dataset):
    path, demos, _ = small_dataset
    s = validate(path)
    assert s["demos"] == 4 and s["steps"] == sum(len(d) for d in demos)
    assert (s["height"], s["width"]) == (24, 32)
    assert s["success_rate"] == pytest.approx(np.mean([d.success for d in demos]))
    assert s["objects"] == ["obj_0", "obj_1"]
    assert not s["augmented"]


def test_layout_is_robomimic_shaped(small_dataset):
    path, demos, _ = small_dataset
    with h5py.File(path) as f:
        g = f["data/demo_1"]
        assert g["obs/robot0_eye_in_hand_image"].shape == (7, 24, 32, 3)
        assert g["obs/robot0_eye_in_hand_image"].dtype == np.uint8
        assert g["actions"].dtype == np.float32 and g["actions"].shape == (7, 7)
        assert g["obs/robot0_eef_quat"].shape == (7, 4)
        assert g.attrs["num_samples"] == 7
        assert "robot0_eye_in_hand" in g.attrs["camera_info"]
        assert f["data"].attrs["total"] == sum(len(d) for d in demos)
        assert f[GRIPPER_MASK_PATH].dtype == bool
        assert f["mask/train"].dtype.kind == "S"


def test_subset_and_missing_demo(small_dataset):
    path, _, _ = small_dataset
    demos, _ = load_demos(path, ["demo_2"], images=False)
    assert len(demos) == 1 and demos[0].images.shape[0] == 6
    with pytest.raises(DatasetError, match="demo_9"):
        load_demos(path, ["demo_9"])


def test_static_window(small_dataset):
    path, demos, _ = small_dataset
    d = load_demos(path, ["demo_1"])[0][0]
    np.testing.assert_array_equal(d.static_window(), np.arange(5))  # the last two steps close


def test_writer_is_atomic(tmp_path, small_dataset):
    _, demos, meta = small_dataset
    from spartn.data import DatasetWriter

    out = tmp_path / "partial.hdf5"
    with pytest.raises(RuntimeError), DatasetWriter(out, meta) as w:
        w.write_demo(demos[0])
        raise RuntimeError("killed")
    assert not out.exists() and list(tmp_path.glob("partial*")) == []


def test_read_meta_does_not_need_images(small_dataset):
    path, _, meta = small_dataset
    got = read_meta(path)
    assert got.camera.height == meta.camera.height
