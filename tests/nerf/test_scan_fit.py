"""A field trains on the demo's pre-demo scan views (paper §5.1, issue 18) unless told not to, and the scan views
it trained on are part of what its cache key checks."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

from spartn.data import DatasetMeta, StaleArtefactError, load_demos, write_demos
from spartn.geometry import DEFAULT_ACTION_SCALE, pose_from_vector
from spartn.nerf import fit_many
from spartn.nerf.demo import demo_training_views, field_match
from spartn.nerf.field import read_field_header
from tests.conftest import make_camera, make_demo
from tests.nerf.conftest import tiny_config
from tests.nerf.test_field_check import micro_config

SCAN_IMAGES = "data/demo_0/scan/images"


def write_scanned_set(path, seed: int = 0, views: int = 3):
    camera = make_camera()
    rng = np.random.default_rng(seed)
    demos = [make_demo(rng, i, n, camera) for i, n in enumerate((6, 5))]
    for d in demos:
        d.scan = {"images": rng.integers(0, 256, (views, camera.height, camera.width, 3), dtype=np.uint8),
                  "T_world_ee": pose_from_vector(np.column_stack([rng.uniform(-0.3, 0.3, (views, 3)),
                                                                  rng.uniform(-1, 1, (views, 3))]))}
    mask = np.zeros((camera.height, camera.width), bool)
    mask[-5:, 10:22] = True
    meta = DatasetMeta(camera=camera, gripper_mask=mask, action_scale=DEFAULT_ACTION_SCALE)
    return write_demos(path, demos, meta, valid_fraction=0.0)


def test_the_scan_views_come_first_and_are_never_held_out(tmp_path):
    data = write_scanned_set(tmp_path / "demos.hdf5", views=3)
    (demo,), meta = load_demos(data, ["demo_0"])
    images, T, train, held, scan = demo_training_views(demo, meta.camera, tiny_config(holdout_every=2))
    assert scan.tolist() == [0, 1, 2] and len(images) == 3 + len(train) and len(held) > 0
    np.testing.assert_array_equal(images[:3], demo.scan["images"])
    np.testing.assert_allclose(T[:3], demo.scan["T_world_ee"] @ meta.camera.T_ee_cam)
    np.testing.assert_array_equal(images[3:], demo.images[train])
    # --no-scan; and poses in another frame (COLMAP's) without scan poses in that frame: no scan views.
    assert len(demo_training_views(demo, meta.camera, tiny_config(), scan=False)[4]) == 0
    colmap = demo.T_world_cam(meta.camera) + 1.0
    assert len(demo_training_views(demo, meta.camera, tiny_config(), poses=colmap)[4]) == 0
    # Given scan poses in that frame, the unregistered (NaN) views are left out.
    scan_poses = demo.scan["T_world_ee"] @ meta.camera.T_ee_cam
    scan_poses[1] = np.nan
    _, T, _, _, scan = demo_training_views(demo, meta.camera, tiny_config(), poses=colmap, scan_poses=scan_poses)
    assert scan.tolist() == [0, 2]
    np.testing.assert_allclose(T[:2], scan_poses[[0, 2]])


def test_a_field_records_its_scan_views_and_is_refitted_when_asked_otherwise(tmp_path):
    data = write_scanned_set(tmp_path / "demos.hdf5")
    nerfs = tmp_path / "nerfs"
    first = fit_many(data, [0], nerfs, micro_config(), quiet=True)
    header = read_field_header(first["demo_0"])
    assert first.actions == {"demo_0": "fitted"} and header["info"]["scan_views"] == [0, 1, 2]
    assert fit_many(data, [0], nerfs, micro_config(), quiet=True).actions == {"demo_0": "reused"}

    plain = fit_many(data, [0], nerfs, micro_config(), quiet=True, scan=False)
    plain_header = read_field_header(plain["demo_0"])
    assert plain.actions == {"demo_0": "refitted"} and plain_header["info"]["scan_views"] == []
    assert plain_header["input_hash"] != header["input_hash"]  # the scan views are inputs
    (demo,), meta = load_demos(data, ["demo_0"])
    status, detail = field_match(plain_header, demo, meta.camera, meta.gripper_mask, scan=True)
    assert (status, detail) == ("settings", "fitted on scan views [], asked [0, 1, 2]")
    assert field_match(plain_header, demo, meta.camera, meta.gripper_mask)[0] == "same"  # None: whatever it did
    assert fit_many(data, [0], nerfs, micro_config(), quiet=True).actions == {"demo_0": "refitted"}


def test_one_changed_byte_of_a_scan_view_refuses_the_old_field(tmp_path):
    data = write_scanned_set(tmp_path / "demos.hdf5")
    nerfs = tmp_path / "nerfs"
    fit_many(data, [0], nerfs, micro_config(), quiet=True)
    edited = shutil.copy(data, tmp_path / "edited.hdf5")
    with h5py.File(edited, "a") as f:
        f[SCAN_IMAGES][1, 0, 0, 0] = (int(f[SCAN_IMAGES][1, 0, 0, 0]) + 1) % 256  # row 0: outside the mask
    with pytest.raises(StaleArtefactError, match="demo_0.field was fitted on other inputs"):
        fit_many(edited, [0], nerfs, micro_config(), quiet=True)
    # A field that trained without the scan does not depend on it.
    fit_many(data, [0], tmp_path / "plain", micro_config(), quiet=True, scan=False)
    assert fit_many(edited, [0], tmp_path / "plain", micro_config(), quiet=True,
                    scan=False).actions == {"demo_0": "reused"}
