"""LeRobot datasets in and out (issue 19), through LeRobot's own dataset library (the ``[lerobot]`` extra).

Skipped, test by test, where ``lerobot`` is not installed; the missing-extra error is tested without it."""

from __future__ import annotations

import json
import sys

import h5py
import imageio.v3 as iio
import numpy as np
import pytest

from spartn.data import DatasetError, DatasetMeta, load_demos, validate, write_demos
from spartn.data.lerobot import (
    IMAGE_FEATURE,
    STATE_FEATURE,
    export_lerobot,
    import_lerobot,
    lerobot_dataset_class,
)
from spartn.errors import SpartnInputError
from spartn.geometry import DEFAULT_ACTION_SCALE, decode_action, invert, pos_quat_from_pose, pose_from_vector
from tests.cli_run import run_main
from tests.conftest import make_camera, make_demo

ARRAYS = ("actions", "rewards", "dones", "obs/robot0_eef_pos", "obs/robot0_eef_quat", "obs/robot0_gripper_qpos",
          "obs/robot0_eye_in_hand_image")


@pytest.fixture(scope="module")
def LeRobotDataset():
    return pytest.importorskip("lerobot.datasets.lerobot_dataset").LeRobotDataset


@pytest.fixture(scope="module")
def exported(tmp_path_factory, LeRobotDataset):
    """(demos.hdf5, aug.hdf5, LeRobot root): 4 demos and 2 demos' augmented samples, exported once."""
    tmp = tmp_path_factory.mktemp("lerobot")
    camera = make_camera()
    rng = np.random.default_rng(0)
    demos = [make_demo(rng, i, n, camera) for i, n in zip([0, 1, 2, 4], [5, 7, 6, 4], strict=True)]
    mask = np.zeros((camera.height, camera.width), bool)
    mask[-5:, 10:22] = True
    meta = DatasetMeta(camera=camera, gripper_mask=mask, action_scale=DEFAULT_ACTION_SCALE, env_args={"env": "t"})
    path = write_demos(tmp / "demos.hdf5", demos, meta, valid_fraction=0.25)
    aug = []
    for src in (demos[0], demos[2]):
        m = 3
        a = make_demo(rng, int(src.name.split("_")[1]), m, camera)
        aug.append(a.replace(extras={"source_step": rng.integers(0, len(src), m),
                                     "perturbation": rng.uniform(-0.1, 0.1, (m, 6))}))
    aug_path = write_demos(tmp / "aug.hdf5", aug, meta)
    root = tmp / "lerobot_set"
    summary = export_lerobot(path, root, "spartn/test", aug_path=aug_path)
    assert summary == {"episodes": 6, "frames": 22 + 6, "augmented_episodes": 2, "augmented_frames": 6,
                       "root": str(root)}
    return path, aug_path, root


def test_round_trip_is_identical(exported, tmp_path):
    """our HDF5 → LeRobot → our HDF5: every array bit for bit (PNG-stored images), camera, mask, scale, split."""
    path, _, root = exported
    back = tmp_path / "back.hdf5"
    r = import_lerobot(root, back)  # the set carries its own camera: no calibration file needed
    assert r["demos"] == 4 and r["steps"] == 22 and r["actions"] == "dataset"
    assert validate(back, kind="demonstrations")["demos"] == 4  # the augmented episodes are left out
    with h5py.File(path) as f, h5py.File(back) as g:
        assert sorted(f["data"]) == sorted(g["data"]) == ["demo_0", "demo_1", "demo_2", "demo_4"]
        for name in f["data"]:
            for key in ARRAYS:
                a, b = f["data"][name][key][()], g["data"][name][key][()]
                assert a.dtype == b.dtype and np.array_equal(a, b), (name, key)
            for attr in ("camera_info", "num_samples", "object", "success", "scene"):
                assert f["data"][name].attrs[attr] == g["data"][name].attrs[attr], (name, attr)
        assert np.array_equal(f["spartn/gripper_mask"][()], g["spartn/gripper_mask"][()])
        assert np.array_equal(f["data"].attrs["action_scale"], g["data"].attrs["action_scale"])
        assert list(f["mask/valid"][()]) == list(g["mask/valid"][()]) == [b"demo_4"]
        assert f["data"].attrs["env_args"] == g["data"].attrs["env_args"]


def test_loads_and_iterates_through_lerobot(exported, LeRobotDataset):
    import torch

    path, aug_path, root = exported
    ds = LeRobotDataset("spartn/test", root=root)
    assert ds.num_episodes == 6 and len(ds) == 28
    info = ds.meta.info
    assert info["codebase_version"] == "v3.0"
    np.testing.assert_array_equal(info["spartn"]["action_scale"], DEFAULT_ACTION_SCALE)
    assert ds.features[STATE_FEATURE]["names"][:7] == ["x", "y", "z", "qx", "qy", "qz", "qw"]
    demos, meta = load_demos(path)
    aug, _ = load_demos(aug_path)
    np.testing.assert_allclose(info["spartn"]["camera"]["T_ee_cam"], meta.camera.T_ee_cam)
    batches = list(torch.utils.data.DataLoader(ds, batch_size=8, shuffle=False))
    assert sum(len(b["index"]) for b in batches) == 28
    batch = {k: torch.cat([b[k] for b in batches]) for k in batches[0] if torch.is_tensor(batches[0][k])}
    assert batch[IMAGE_FEATURE].shape == (28, 3, 24, 32) and batch["action"].shape == (28, 7)
    recorded = np.concatenate([d.images for d in demos])
    got = np.round(batch[IMAGE_FEATURE][:22].permute(0, 2, 3, 1).numpy() * 255).astype(np.uint8)
    np.testing.assert_array_equal(got, recorded)
    pos, quat = pos_quat_from_pose(np.concatenate([d.T_world_ee for d in demos]))
    np.testing.assert_allclose(batch[STATE_FEATURE][:22, :7].numpy(), np.column_stack([pos, quat]), atol=1e-6)
    # Recorded steps first (their own demo and step), then the augmented samples with their source and ε.
    assert not batch["is_augmented"][:22].any() and batch["is_augmented"][22:].all()
    assert batch["source_episode"].tolist() == [0] * 5 + [1] * 7 + [2] * 6 + [4] * 4 + [0] * 3 + [2] * 3
    assert batch["source_step"][:5].tolist() == list(range(5))
    assert batch["source_step"][22:].tolist() == np.concatenate([a.extras["source_step"] for a in aug]).tolist()
    np.testing.assert_allclose(batch["perturbation"][22:].numpy(),
                               np.concatenate([a.extras["perturbation"] for a in aug]), atol=1e-6)
    np.testing.assert_allclose(batch["action"][22:].numpy(), np.concatenate([a.actions for a in aug]), atol=1e-6)
    assert not batch["perturbation"][:22].any()


def _foreign_set(root, LeRobotDataset, n=6):
    """A LeRobot dataset as another lab records one: a wrist view, the end-effector pose + one gripper width,
    and actions whose last entry is the gripper command (> 0 closes)."""
    rng = np.random.default_rng(5)
    ds = LeRobotDataset.create("lab/pick", fps=15, root=root, use_videos=False, features={
        "observation.images.wrist": {"dtype": "image", "shape": (24, 32, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (8,), "names": None},
        "action": {"dtype": "float32", "shape": (4,), "names": None},
    })
    steps = np.cumsum(np.column_stack([rng.uniform(-0.01, 0.01, (n, 3)), rng.uniform(-0.05, 0.05, (n, 3))]), 0)
    T = pose_from_vector(steps + [0.3, 0.0, 0.4, 3.0, 0.0, 0.0])
    pos, quat = pos_quat_from_pose(T)
    width = np.linspace(0.08, 0.02, n)
    grip = np.where(np.arange(n) >= n - 2, 1.0, -1.0)
    images = rng.integers(0, 256, (n, 24, 32, 3), dtype=np.uint8)
    for k in range(n):
        ds.add_frame({"observation.images.wrist": images[k], "task": "pick",
                      "observation.state": np.concatenate([pos[k], quat[k], [width[k]]]).astype(np.float32),
                      "action": np.array([0.0, 0.0, 0.0, grip[k]], np.float32)})
    ds.save_episode()
    ds.finalize()
    return np.asarray(pos, np.float32), np.asarray(quat, np.float32), width, grip, images


def test_import_a_dataset_recorded_elsewhere(tmp_path, LeRobotDataset):
    pos, quat, width, grip, images = _foreign_set(tmp_path / "pick", LeRobotDataset)
    camera = make_camera()
    mask = np.zeros((24, 32), np.uint8)
    mask[-4:] = 255
    iio.imwrite(tmp_path / "mask.png", mask)
    (tmp_path / "calib.json").write_text(json.dumps({
        "T_ee_cam": camera.T_ee_cam.tolist(), "K": camera.K.tolist(), "height": 24, "width": 32,
        "gripper_mask": "mask.png"}))
    out = tmp_path / "pick.hdf5"
    r = import_lerobot(tmp_path / "pick", out, camera_info=tmp_path / "calib.json")
    assert r["actions"] == "poses" and r["clipped_fraction"] == 0.0
    (d,), meta = load_demos(out)
    np.testing.assert_array_equal(d.images, images)
    np.testing.assert_allclose(meta.camera.T_ee_cam, camera.T_ee_cam)
    np.testing.assert_array_equal(meta.gripper_mask, mask > 0)
    with h5py.File(out) as f:
        np.testing.assert_array_equal(f["data/demo_0/obs/robot0_eef_pos"][()], pos)
        np.testing.assert_allclose(f["data/demo_0/obs/robot0_gripper_qpos"][()], np.column_stack([width, width]) / 2,
                                   atol=1e-7)
    # Each action is the move to the next recorded pose (DESIGN §2), the last one none; the gripper command is
    # the sign of the recorded one.
    T_ee_eedes, g = decode_action(d.actions, meta.action_scale)
    np.testing.assert_allclose(T_ee_eedes[:-1], invert(d.T_world_ee[:-1]) @ d.T_world_ee[1:], atol=1e-5)
    np.testing.assert_allclose(T_ee_eedes[-1], np.eye(4), atol=1e-6)
    np.testing.assert_array_equal(g, grip)


def test_cli_round_trip_and_errors(tmp_path, small_dataset, LeRobotDataset, monkeypatch, capsys):
    path, _, _ = small_dataset
    code, out, err = run_main(monkeypatch, capsys, "export-lerobot", path, "--out", tmp_path / "lr",
                              "--repo-id", "me/demos")
    assert code == 0, err
    assert "4 episodes, 22 frames (0 augmented episodes" in out
    code, out, err = run_main(monkeypatch, capsys, "import-lerobot", tmp_path / "lr", "--out", tmp_path / "b.hdf5")
    assert code == 0 and "4 demos, 22 steps (actions: dataset)" in out, err
    code, out, _ = run_main(monkeypatch, capsys, "validate", tmp_path / "b.hdf5")
    assert code == 0 and out.startswith("ok:")
    # A folder that is no LeRobot dataset, a foreign set without calibration, a calibration without K.
    code, _, err = run_main(monkeypatch, capsys, "import-lerobot", tmp_path, "--out", tmp_path / "c.hdf5")
    assert code == 2 and "meta/info.json: missing: not a LeRobot dataset folder" in err
    _foreign_set(tmp_path / "pick", LeRobotDataset, n=3)
    code, _, err = run_main(monkeypatch, capsys, "import-lerobot", tmp_path / "pick", "--out", tmp_path / "c.hdf5")
    assert code == 2 and "give --camera-info calib.json" in err
    (tmp_path / "calib.json").write_text(json.dumps({"T_ee_cam": np.eye(4).tolist(), "height": 24, "width": 32}))
    code, _, err = run_main(monkeypatch, capsys, "import-lerobot", tmp_path / "pick", "--out", tmp_path / "c.hdf5",
                            "--camera-info", tmp_path / "calib.json")
    assert code == 2 and "calib.json: K: missing" in err
    assert not (tmp_path / "c.hdf5").exists() and not list(tmp_path.glob("*.tmp-*"))


def test_a_foreign_pose_that_is_no_quaternion_is_refused(tmp_path, LeRobotDataset):
    ds = LeRobotDataset.create("lab/bad", fps=10, root=tmp_path / "bad", use_videos=False, features={
        "observation.images.wrist": {"dtype": "image", "shape": (24, 32, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (7,), "names": None},
    })
    for _ in range(2):
        ds.add_frame({"observation.images.wrist": np.zeros((24, 32, 3), np.uint8), "task": "x",
                      "observation.state": np.array([0, 0, 0, 0.5, 0, 0, 0.5], np.float32)})
    ds.save_episode()
    ds.finalize()
    (tmp_path / "calib.json").write_text(json.dumps({"T_ee_cam": np.eye(4).tolist(), "K": np.eye(3).tolist(),
                                                     "height": 24, "width": 32}))
    with pytest.raises(DatasetError, match=r"episode 0: observation.state: entries 3-6 are not a unit quaternion"):
        import_lerobot(tmp_path / "bad", tmp_path / "o.hdf5", camera_info=tmp_path / "calib.json")
    assert not (tmp_path / "o.hdf5").exists()


def test_without_the_extra_the_error_says_how_to_install(monkeypatch, small_dataset, tmp_path):
    monkeypatch.setitem(sys.modules, "lerobot.datasets.lerobot_dataset", None)  # import fails as if absent
    with pytest.raises(SpartnInputError, match=r'install the lerobot extra: pip install -e "\.\[lerobot\]" && '
                                               r"pip install --no-deps lerobot==0\.4\.4"):
        lerobot_dataset_class()
    path, _, _ = small_dataset
    with pytest.raises(SpartnInputError, match="lerobot extra"):
        export_lerobot(path, tmp_path / "lr", "me/x")
    assert not (tmp_path / "lr").exists()


def _smooth_images(rng: np.random.Generator, n: int, h: int, w: int) -> np.ndarray:
    """Camera-like frames (smooth colour gradients that move between frames): what a video codec is made for.
    Uniform noise, as in the other tests, has no structure to code and no meaningful lossy PSNR."""
    y, x = np.mgrid[0:h, 0:w] / max(h, w)
    frames = []
    for k in range(n):
        phase = rng.uniform(0, 2 * np.pi, 3) + 0.3 * k
        frames.append(np.stack([127.5 + 100 * np.sin(2.5 * (x + 0.6 * y) + ph) for ph in phase], -1))
    return np.clip(np.round(np.stack(frames)), 0, 255).astype(np.uint8)


#: Floor of the video round trip's worst-frame PSNR (dB). LeRobot 0.4.4's AV1 encoder (SVT, its default quality)
#: gives 33.5 dB on these 32x32 frames (measured 2026-12-17). That a frame is matched to its own step, not a
#: neighbour's, is asserted separately.
VIDEO_PSNR_DB = 30.0


def test_video_storage_round_trip(tmp_path, small_dataset, LeRobotDataset):
    """--video stores the wrist view as AV1 through LeRobot's encoder; import decodes it with PyAV (LeRobot 0.4.4's
    own decoders need torchcodec + system FFmpeg, or torchvision's VideoReader, gone in 0.29). Every array but the
    images comes back bit for bit; each image within VIDEO_PSNR_DB of its original."""
    path, demos, meta = small_dataset
    rng = np.random.default_rng(1)
    demos = [d.replace(images=_smooth_images(rng, len(d), meta.camera.height, meta.camera.width)) for d in demos]
    path = write_demos(tmp_path / "smooth.hdf5", demos, meta, valid_fraction=0.25)
    export_lerobot(path, tmp_path / "v", "me/v", video=True)
    info = json.loads((tmp_path / "v" / "meta" / "info.json").read_text())
    assert info["features"][IMAGE_FEATURE]["dtype"] == "video"
    assert list((tmp_path / "v" / "videos" / IMAGE_FEATURE).rglob("*.mp4"))
    pngs = [str(q.relative_to(tmp_path / "v")) for q in (tmp_path / "v").rglob("*.png")]
    assert pngs == ["meta/spartn_gripper_mask.png"]  # the frames are in the video, not beside it
    r = import_lerobot(tmp_path / "v", tmp_path / "v.hdf5")
    assert r["demos"] == 4 and r["steps"] == sum(map(len, demos))
    worst = np.inf
    with h5py.File(path) as f, h5py.File(tmp_path / "v.hdf5") as g:
        for name in f["data"]:
            for key in ARRAYS[:-1]:
                assert np.array_equal(f["data"][name][key][()], g["data"][name][key][()]), (name, key)
            a = f["data"][name]["obs/robot0_eye_in_hand_image"][()].astype(np.float64)
            b = g["data"][name]["obs/robot0_eye_in_hand_image"][()].astype(np.float64)
            assert a.shape == b.shape
            for k in range(len(a)):
                worst = min(worst, 10 * np.log10(255.0**2 / max(np.mean((a[k] - b[k]) ** 2), 1e-12)))
                if k:  # the frame matched is this step's, not its neighbour's
                    assert np.mean((a[k] - b[k]) ** 2) < np.mean((a[k - 1] - b[k]) ** 2), (name, k)
    assert worst >= VIDEO_PSNR_DB, worst
