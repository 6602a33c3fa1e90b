"""The pre-demo scan (paper §5.1, issue 18): a fixed pose set around the object, views that change nothing else
(the CLI's refusals of a bad --scan are in test_cli.py)."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spartn.data import DatasetError, load_demos, validate
from spartn.sim.benchmarks import make_expert
from spartn.sim.collect import collect, collection_digest, run_expert_episode
from spartn.sim.objects import resolve_objects
from spartn.sim.scan import MAX_SCAN, SCAN_POSITIONS, scan_poses, scan_views
from spartn.sim.scene import GraspScene, SceneConfig


@pytest.fixture(scope="module")
def scene():
    s = GraspScene(SceneConfig())
    yield s
    s.close()


def test_the_pose_set_looks_at_the_object_first_then_tilts_by_25_degrees():
    center = np.array([0.42, 0.05, 0.03])
    T = scan_poses(center, MAX_SCAN)
    n = len(SCAN_POSITIONS)
    assert T.shape == (MAX_SCAN, 4, 4)
    for pose in T[:n]:  # the approach axis (EE +z) points at the object
        to_object = (center - pose[:3, 3]) / np.linalg.norm(center - pose[:3, 3])
        np.testing.assert_allclose(pose[:3, 2], to_object, atol=1e-9)
    for k, pose in enumerate(T[n:]):  # the same position, the hand turned 25° about one of its own axes
        look = T[k % n]
        np.testing.assert_allclose(pose[:3, 3], look[:3, 3])
        angle = np.rad2deg(Rotation.from_matrix(look[:3, :3].T @ pose[:3, :3]).magnitude())
        assert angle == pytest.approx(25.0)
    distances = np.linalg.norm(T[:n, :3, 3] - center, axis=1)
    np.testing.assert_allclose(distances, [r for _, _, r in SCAN_POSITIONS])
    np.testing.assert_allclose(scan_poses(center, 7), T[:7])  # K takes a prefix
    assert scan_poses(center, 0).shape == (0, 4, 4)
    with pytest.raises(ValueError, match="scan: need 0 <= K <= 25"):
        scan_poses(center, MAX_SCAN + 1)


def test_scan_views_are_static_scene_renders_with_the_fingers_of_the_start_frame(scene):
    scene.reset(resolve_objects("duck")[0], 3)
    q, T_ee, obj = scene.joint_positions().copy(), scene.ee_pose(), scene.object_pose()
    start, _ = scene.observe()
    views = scan_views(scene, 10)
    S = len(views["images"])
    assert 5 <= S <= 10 and views["T_world_ee"].shape == (S, 4, 4)
    mask = scene.gripper_mask()
    rgb, _ = scene.render_wrist(views["T_world_ee"] @ scene.T_ee_cam)
    np.testing.assert_array_equal(views["images"][:, ~mask], rgb[:, ~mask])
    np.testing.assert_array_equal(views["images"][:, mask], np.broadcast_to(start[mask], (S, int(mask.sum()), 3)))
    assert np.ptp(views["images"][:, ~mask].astype(int)) > 50  # real texture, not blank frames
    # Every kept pose is one the arm reaches, and the scan moved nothing.
    assert all(scene.ik_reachable(T) for T in views["T_world_ee"])
    np.testing.assert_array_equal(scene.joint_positions(), q)
    np.testing.assert_allclose(scene.ee_pose(), T_ee)
    np.testing.assert_allclose(scene.object_pose(), obj)
    assert scan_views(scene, 0) is None


def test_a_demo_with_a_scan_is_the_demo_without_one(scene):
    obj = resolve_objects("random_037")[0]
    expert = make_expert(scene.config, "deadline")
    plain = run_expert_episode(scene, expert, obj, 11, None)
    scanned = run_expert_episode(scene, expert, obj, 11, None, scan=6)
    assert plain.scan is None and 1 <= len(scanned.scan["images"]) <= 6
    np.testing.assert_array_equal(scanned.images, plain.images)
    np.testing.assert_array_equal(scanned.actions, plain.actions)
    np.testing.assert_array_equal(scanned.T_world_ee, plain.T_world_ee)


@pytest.fixture(scope="module")
def scanned(tmp_path_factory):
    """One train-object demo collected with a 5-view scan."""
    return collect("random_037", episodes=1, seed=0, out=tmp_path_factory.mktemp("scan") / "d.hdf5", quiet=True,
                   scan=5)


def test_collect_scan_writes_the_scan_group_keys_it_and_validates_it(scanned, tmp_path):
    out = shutil.copy(scanned, tmp_path / "d.hdf5")
    (demo,), _ = load_demos(out)
    s = validate(out)
    assert s["scan_views"] == len(demo.scan["images"]) >= 1 and s["steps"] == len(demo)
    assert h5py.File(out, "r")["data"].attrs["scan"] == 5
    objs = resolve_objects("random_037")
    cfg = SceneConfig().to_dict()
    assert collection_digest(objs, 0, False, False, cfg, "deadline", scan=5) != \
        collection_digest(objs, 0, False, False, cfg, "deadline")
    # A broken scan group is one line naming the file, the demo and the field.
    with h5py.File(out, "a") as f:
        f["data/demo_0/scan/eef_quat"][0] = [0.0, 0.0, 0.0, 2.0]
    with pytest.raises(DatasetError, match=r"d\.hdf5: demo_0: scan/eef_quat: not unit norm"):
        validate(out)


def test_bench_scan_measures_less_unseen_scene_with_the_scan(scanned):
    from spartn.bench.scan import bench_scan

    r = bench_scan((0, 5), n_demos=1, data=scanned)
    (demo,), _ = load_demos(scanned)
    assert r["scan_views_mean"] == {0: 0.0, 5: float(len(demo.scan["images"]))}
    unseen = r["unobserved_fraction_mean"]
    assert 0.0 < unseen[5] < unseen[0] < 0.5
