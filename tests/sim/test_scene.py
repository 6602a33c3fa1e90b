"""The scene is the source of Algorithm 1's inputs: its camera conventions are the specification here."""

from __future__ import annotations

import numpy as np
import pytest

from spartn.geometry import encode_action, invert, perturb, pose_from_vector, sample_noise
from spartn.sim.objects import resolve_objects
from spartn.sim.scene import (
    FLOOR_Z,
    IK_TOLERANCE_POS,
    IK_TOLERANCE_ROT,
    TABLE_TOP_Z,
    GraspScene,
    SceneConfig,
    look_at_pose,
    pose_error,
)


@pytest.fixture(scope="module")
def scene():
    s = GraspScene(SceneConfig())
    yield s
    s.close()


@pytest.fixture(scope="module")
def duck():
    return resolve_objects("duck")[0]


def test_same_seed_same_first_image_bytes(scene, duck):
    other = resolve_objects("random_007")[0]
    scene.reset(duck, 11)
    first = scene.observe()[0].tobytes()
    scene.reset(other, 3)  # something else in between
    with GraspScene(SceneConfig()) as fresh:
        fresh.reset(duck, 11)
        assert fresh.observe()[0].tobytes() == first
    scene.reset(duck, 11)
    assert scene.observe()[0].tobytes() == first
    scene.reset(duck, 12)
    assert scene.observe()[0].tobytes() != first


def test_initial_pose_on_sphere_facing_object(scene, duck):
    for seed in range(3):
        scene.reset(duck, seed)
        T_world_ee = scene.ee_pose()
        to_obj = scene.object_pose()[:3, 3] - T_world_ee[:3, 3]
        r = np.linalg.norm(to_obj)
        assert 0.2 - 2e-3 <= r <= 0.5 + 2e-3
        # the approach axis (EE +z) points at the object
        assert np.dot(T_world_ee[:3, 2], to_obj / r) > np.cos(0.01)


def test_observation_equals_oracle_render_outside_gripper_mask(scene, duck):
    """Observed image vs ``render_wrist(T_world_ee @ T_ee_cam)`` (robot hidden): ≤ 1/255 mean outside M."""
    mask = scene.gripper_mask()
    scene.reset(duck, 5)
    for _ in range(4):
        image, T_world_ee = scene.observe()
        oracle, _ = scene.render_wrist(T_world_ee @ scene.camera_info().T_ee_cam)
        diff = np.abs(image.astype(float) - oracle.astype(float)).mean(-1)
        assert diff[~mask].mean() <= 1.0
        assert diff[mask].mean() > 5.0  # the gripper really is in the observation and not in the oracle
        scene.step(encode_action(pose_from_vector(np.array([0.0, 0.0, 0.03, 0.0, 0.05, 0.0])), -1.0))


def test_camera_pose_identity_and_back_projection(scene, duck):
    """``T_world_cam = T_world_ee @ T_ee_cam`` with K and OpenCV axes: depth back-projects onto the table."""
    scene.reset(duck, 2)
    info = scene.camera_info()
    T_world_obj = scene.object_pose()
    T_world_ee = look_at_pose(T_world_obj[:3, 3] + np.array([-0.05, 0.0, 0.3]), T_world_obj[:3, 3])
    scene.set_ee_pose(T_world_ee)
    T_world_cam = scene.ee_pose() @ info.T_ee_cam
    np.testing.assert_allclose(T_world_cam, scene.observe()[1] @ info.T_ee_cam)
    _, depth = scene.render_wrist(T_world_cam)
    H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W]
    rays = np.stack([u + 0.5, v + 0.5, np.ones_like(u, float)], -1) @ np.linalg.inv(info.K).T
    pts_cam = rays * depth[..., None]
    pts_world = pts_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    table = np.abs(pts_world[..., 2] - TABLE_TOP_Z) < 3e-3
    assert table.mean() > 0.5  # most of the view is the table top, exactly at z = 0
    assert np.all(pts_world[..., 2] > FLOOR_Z - 1e-2)
    # The object's centre projects (K, OpenCV axes) onto a pixel that sees the object, not the table.
    p_cam = invert(T_world_cam) @ np.append(T_world_obj[:3, 3], 1.0)
    uv = info.K @ (p_cam[:3] / p_cam[2])
    pix = depth[int(uv[1]), int(uv[0])]
    assert pix < p_cam[2] + 1e-3 and pts_world[int(uv[1]), int(uv[0]), 2] > TABLE_TOP_Z + 5e-3


def test_gripper_mask_is_fixed_bottom_region(scene):
    mask = scene.gripper_mask()
    H, W = mask.shape
    assert (H, W) == (96, 96)
    assert 0.02 < mask.mean() < 0.3
    rows = np.flatnonzero(mask.any(axis=1))
    assert rows.min() > H // 2 and rows.max() == H - 1  # the open fingers at the image bottom
    assert np.array_equal(mask, scene.gripper_mask())


def test_set_ee_pose_then_corrective_action_reaches_desired_pose(scene, duck):
    """The augmentation contract: from T_world_ee ε, executing ε⁻¹ T_ee_eedes lands on T_world_ee T_ee_eedes."""
    rng = np.random.default_rng(0)
    scene.reset(duck, 4)
    T_world_ee = scene.ee_pose()
    T_ee_eedes = pose_from_vector(np.array([0.02, -0.01, 0.03, 0.05, -0.04, 0.1]))
    for eps in sample_noise(rng, 3, 0.2, 0.003):
        err = scene.set_ee_pose(perturb(T_world_ee, eps))
        assert err[0] < IK_TOLERANCE_POS and err[1] < IK_TOLERANCE_ROT
        T_tilde = scene.ee_pose()
        label = invert(eps) @ T_ee_eedes
        scene.step(encode_action(label, -1.0))
        reached = pose_error(scene.ee_pose(), T_world_ee @ T_ee_eedes)
        # the tilde pose itself is within IK tolerance of the perturbed pose; both errors add up
        assert reached[0] < 2 * IK_TOLERANCE_POS and reached[1] < 2 * IK_TOLERANCE_ROT
        assert pose_error(T_tilde, perturb(T_world_ee, eps))[0] < IK_TOLERANCE_POS


def test_from_scene_attrs_rebuilds_the_static_scene(scene, duck):
    scene.reset(duck, 9)
    image, T_world_ee = scene.observe()
    attrs = scene.scene_attrs()
    import json

    attrs = json.loads(json.dumps(attrs))  # JSON-able, as stored in the dataset
    with GraspScene.from_scene_attrs(attrs) as rebuilt:
        rgb, _ = rebuilt.render_wrist(T_world_ee @ rebuilt.T_ee_cam)
        oracle, _ = scene.render_wrist(T_world_ee @ scene.T_ee_cam)
        assert np.abs(rgb.astype(float) - oracle.astype(float)).mean() <= 1.0
        np.testing.assert_allclose(rebuilt.ee_pose(), T_world_ee, atol=2e-3)
        batch, depth = rebuilt.render_wrist(np.stack([T_world_ee @ rebuilt.T_ee_cam] * 2))
        assert batch.shape == (2, 96, 96, 3) and depth.shape == (2, 96, 96) and depth.dtype == np.float32


def test_object_sets():
    train, held, ood = (resolve_objects(s) for s in ("train", "heldout-id", "heldout-ood"))
    # random_168's mesh is NaN and 295, 297, 602, 824 are flat sheets in pybullet_data: left out.
    assert len(train) == 895 and len(held) == 100
    assert not {"random_168", "random_295", "random_602"} & {o.name for o in train}
    assert not {o.name for o in train} & {o.name for o in held}
    assert {"duck", "teddy", "mug", "soccerball", "lego", "jenga", "torus", "cube", "sphere"} <= {o.name for o in ood}
    with pytest.raises(ValueError):
        resolve_objects("no-such-set")


def test_user_paths_and_globs_are_scaled_to_fit():
    from spartn.sim.objects import FIT_EXTENT, _mesh_vertices, data_path

    objs = resolve_objects(str(data_path() / "toys" / "*.obj") + "," + str(data_path() / "duck_vhacd.urdf"))
    assert {"cube", "cylinder", "prism", "shape_sorter", "concave_box", "duck_vhacd"} <= {o.name for o in objs}
    for o in objs:
        v = _mesh_vertices(o.path) * o.scale
        assert np.max(v.max(0) - v.min(0)) == pytest.approx(FIT_EXTENT, rel=1e-4)


def test_supersampled_frame_is_the_box_filter_of_a_finer_render(duck):
    """supersample=2 at 48×48 averages each pixel's 2×2 sub-pixels of the same camera rendered at 96×96."""
    import dataclasses

    fine_cfg = dataclasses.replace(SceneConfig(), supersample=1)
    coarse_cfg = dataclasses.replace(SceneConfig(), height=48, width=48, supersample=2)
    with GraspScene(fine_cfg) as fine, GraspScene(coarse_cfg) as coarse:
        fine.reset(duck, 4)
        coarse.reset(duck, 4)
        T = fine.ee_pose() @ fine.T_ee_cam
        big, big_depth = fine.render_wrist(T)
        small, small_depth = coarse.render_wrist(T)
    expect = big.reshape(48, 2, 48, 2, 3).astype(np.float32).mean(axis=(1, 3))
    assert small.shape == (48, 48, 3) and small.dtype == np.uint8
    assert np.abs(small.astype(np.float32) - expect).max() <= 0.5 + 1e-3
    np.testing.assert_allclose(small_depth, big_depth.reshape(48, 2, 48, 2).mean(axis=(1, 3)), rtol=1e-5)
    # Anti-aliasing is real: the point-sampled 48×48 frame differs from the filtered one.
    with GraspScene(dataclasses.replace(coarse_cfg, supersample=1)) as point:
        point.reset(duck, 4)
        aliased, _ = point.render_wrist(T)
    assert np.abs(aliased.astype(np.float32) - expect).mean() > 2 * np.abs(small.astype(np.float32) - expect).mean()


def test_supersample_default_and_legacy_configs():
    assert SceneConfig().supersample == 2
    assert SceneConfig.from_dict(None).supersample == 2
    legacy = {k: v for k, v in SceneConfig().to_dict().items() if k != "supersample"}
    assert SceneConfig.from_dict(legacy).supersample == 1  # rendered before supersampling existed
    assert SceneConfig.from_dict({**legacy, "supersample": 3}).supersample == 3



def test_box_meshes_from_file_render_the_in_memory_bytes(duck, monkeypatch):
    """The table and floor load from cached OBJ files (PyBullet frees those on reset); the frame and the
    oracle render are the bytes the in-memory mesh gave."""
    import pybullet as pb

    from spartn.sim.assets import box_mesh

    def in_memory(c, half, cells):
        verts, idx, uvs, normals = box_mesh(half, cells)
        return pb.createVisualShape(pb.GEOM_MESH, vertices=verts, indices=idx, uvs=uvs, normals=normals,
                                    physicsClientId=c)

    with GraspScene(SceneConfig()) as s:
        s.reset(duck, 5)
        frame, oracle = s.observe()[0], s.render_wrist(s.ee_pose() @ s.T_ee_cam)[0]
    monkeypatch.setattr(GraspScene, "_box_visual", staticmethod(in_memory))
    with GraspScene(SceneConfig()) as s:
        s.reset(duck, 5)
        np.testing.assert_array_equal(s.observe()[0], frame)
        np.testing.assert_array_equal(s.render_wrist(s.ee_pose() @ s.T_ee_cam)[0], oracle)


def test_resets_do_not_leak_memory(scene, duck):
    """Before the OBJ files, every reset kept ~10 MB of PyBullet meshes (an evaluation worker reached 12 GB)."""
    psutil = pytest.importorskip("psutil")
    proc = psutil.Process()
    for i in range(3):  # warm-up: caches, allocator pools
        scene.reset(duck, i)
    before = proc.memory_info().rss
    for i in range(15):
        scene.reset(duck, i)
    grown_mb = (proc.memory_info().rss - before) / 2**20
    assert grown_mb < 30, f"15 resets grew RSS by {grown_mb:.0f} MB"


def test_the_table_is_solid_to_the_hand(scene, duck):
    """A policy that drives the hand down into the table is held on its surface (and slides along it); before
    2026-12-18 the IK teleport let it pass through, and rollouts flew on underneath the table."""
    from spartn.geometry import make_pose
    from spartn.sim.scene import TABLE_TOLERANCE

    scene.reset(duck, 1)
    x0 = scene.ee_pose()[0, 3]
    lowest = []
    for _ in range(14):  # 3 cm down and 1 cm forward (world) per step: into the table from step 9 on
        T = scene.ee_pose()
        scene.apply(make_pose(np.eye(3), T[:3, :3].T @ np.array([0.01, 0.0, -0.03])), -1.0)
        assert scene.table_overlap() <= TABLE_TOLERANCE
        lowest.append(scene.ee_pose()[2, 3])
    assert lowest[-1] == pytest.approx(lowest[-2], abs=2e-3) and lowest[-1] > 0.0  # resting on the top
    assert scene.ee_pose()[0, 3] - x0 == pytest.approx(0.14, abs=0.01)  # the forward part of each move is kept
    # Moves clear of the table go exactly where they are sent.
    scene.reset(duck, 1)
    target = scene.ee_pose() @ make_pose(np.eye(3), np.array([0.0, 0.02, 0.01]))
    scene.apply(np.linalg.inv(scene.ee_pose()) @ target, -1.0)
    np.testing.assert_allclose(scene.ee_pose()[:3, 3], target[:3, 3], atol=2e-3)
