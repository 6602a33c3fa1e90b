"""The expert and the collector: demonstrations τ of Algorithm 1 line 1, with and without DART."""

from __future__ import annotations

import numpy as np
import pytest

from spartn.data import load_demos, validate
from spartn.geometry import decode_action, invert, pose_to_vector
from spartn.sim.collect import DART_ROT, DART_STEPS, DART_TRANS, collect, episode_seeds
from spartn.sim.expert import Expert, step_towards
from spartn.sim.objects import resolve_objects
from spartn.sim.scene import IK_TOLERANCE_POS, IK_TOLERANCE_ROT, GraspScene, SceneConfig, pose_error


@pytest.fixture(scope="module")
def scene():
    s = GraspScene(SceneConfig())
    yield s
    s.close()


def test_step_towards_is_a_straight_equal_step_path():
    from spartn.geometry import pose_from_vector

    T = pose_from_vector(np.array([0.1, -0.05, 0.2, 0.3, 0.0, -0.2]))
    step = step_towards(T, 0.025, 0.12)
    n = int(np.ceil(np.linalg.norm(T[:3, 3]) / 0.025))
    np.testing.assert_allclose(step[:3, 3] * n, T[:3, 3])
    assert np.all(np.abs(pose_to_vector(step)[3:]) < 0.12)


@pytest.mark.parametrize("name,seed", [("random_010", 1), ("random_321", 2), ("duck", 3), ("mug", 4)])
def test_expert_grasps_and_lifts(scene, name, seed):
    obj = resolve_objects(name)[0]
    scene.reset(obj, seed)
    expert = Expert()
    actions = []
    done = False
    while not done:
        a = expert.act(scene)
        assert np.all(np.abs(a) <= 1.0)
        actions.append(a)
        done = scene.step(a)
    assert scene.success and scene.object_height() > 0.08
    assert 5 <= len(actions) <= 30 and actions[-1][6] > 0 and all(a[6] < 0 for a in actions[:-1])


def test_expert_replans_after_a_push(scene):
    """Re-plannable from any state: knock the hand off its path mid-episode; the expert still succeeds."""
    from spartn.geometry import pose_from_vector

    obj = resolve_objects("random_010")[0]
    scene.reset(obj, 1)
    expert = Expert()
    for k in range(40):
        if k == 6:
            scene.set_ee_pose(scene.ee_pose() @ pose_from_vector(np.array([0.04, -0.04, 0.0, 0.2, -0.2, 0.2])))
        if scene.step(expert.act(scene)):
            break
    assert scene.success


def test_collect_round_trip_validates(tmp_path):
    path = collect("random_010,duck", episodes=2, seed=3, out=tmp_path / "demos.hdf5", depth=True, quiet=True)
    summary = validate(path)
    assert summary["demos"] == 2
    demos, meta = load_demos(path)
    assert meta.gripper_mask.shape == (96, 96) and meta.gripper_mask.any()
    np.testing.assert_allclose(meta.camera.T_ee_cam, GraspScene(SceneConfig()).T_ee_cam)
    for d in demos:
        assert d.object in ("random_010", "duck") and isinstance(d.success, bool)
        assert d.depth is not None and d.depth.shape == d.images.shape[:3]
        assert d.attrs["scene"]["object"]["name"] == d.object
        assert d.actions[-1, 6] > 0 and len(d.static_window()) == len(d) - 1
    # The stored scene rebuilds: its oracle render matches the stored first image outside the gripper mask.
    d = demos[0]
    with GraspScene.from_scene_attrs(d.attrs["scene"]) as rebuilt:
        rgb, _ = rebuilt.render_wrist(d.T_world_cam(meta.camera)[0])
    diff = np.abs(rgb.astype(float) - d.images[0].astype(float)).mean(-1)
    assert diff[~meta.gripper_mask].mean() <= 1.0


def test_dart_noise_within_bounds_and_labels_are_expert_actions(tmp_path):
    path = collect("random_010,random_321", episodes=2, seed=5, out=tmp_path / "dart.hdf5", dart=True, quiet=True)
    demos, meta = load_demos(path)
    noisy_total = 0
    for d in demos:
        noisy = set(d.attrs["dart_steps"])
        noisy_total += len(noisy)
        assert all(DART_STEPS[0] <= k <= DART_STEPS[1] for k in noisy)
        for k in range(len(d) - 1):
            if d.actions[k, 6] > 0:
                continue
            T_ee_eedes, _ = decode_action(d.actions[k], meta.action_scale)
            # executed motion = label ∘ ε ⇒ ε = label⁻¹ · T_ee_k⁻¹ · T_ee_k+1 (up to IK tolerance and float32)
            eps = invert(T_ee_eedes) @ invert(d.T_world_ee[k]) @ d.T_world_ee[k + 1]
            v = pose_to_vector(eps)
            tol_t, tol_r = 2 * IK_TOLERANCE_POS + 1e-4, 2 * IK_TOLERANCE_ROT + 1e-3
            if k in noisy:
                assert np.all(np.abs(v[:3]) <= DART_TRANS + tol_t) and np.all(np.abs(v[3:]) <= DART_ROT + tol_r)
            else:
                assert np.all(np.abs(v[:3]) <= tol_t) and np.all(np.abs(v[3:]) <= tol_r)
    assert noisy_total >= 3  # p = 0.5 over a 9-step window, two episodes
    # labels are the expert's action at the visited state: replay the state and ask the expert again
    d = demos[0]
    obj = resolve_objects(d.object)[0]
    with GraspScene(SceneConfig()) as scene:
        scene.reset(obj, episode_seeds(5, 0)[0])
        k = max(d.attrs["dart_steps"]) + 1 if d.attrs["dart_steps"] else 3
        scene.teleport(d.T_world_ee[k], k)  # the label depends on the state and the steps left (deadline)
        assert pose_error(scene.ee_pose(), d.T_world_ee[k])[0] < 1e-3
        np.testing.assert_allclose(Expert().act(scene), d.actions[k], atol=0.05)


def test_collect_output_does_not_depend_on_workers(tmp_path):
    one = collect("random_010,random_321", episodes=2, seed=9, out=tmp_path / "w1.hdf5", quiet=True)
    two = collect("random_010,random_321", episodes=2, seed=9, out=tmp_path / "w2.hdf5", workers=2, quiet=True)
    (d1, _), (d2, _) = load_demos(one), load_demos(two)
    for a, b in zip(d1, d2, strict=True):
        assert a.object == b.object and a.success == b.success
        np.testing.assert_array_equal(a.images, b.images)
        np.testing.assert_array_equal(a.actions, b.actions)


def test_flat_object_is_pinched_from_above(scene):
    """random_758 lies ~2 cm flat: no antipodal pair clears the table, the top-down fallback grasps it."""
    from spartn.sim.expert import flat_grasps
    from spartn.sim.grasps import gripper_corners

    scene.reset(resolve_objects("random_758")[0], episode_seeds(0, 41)[0])
    T_world_obj = scene.object_pose()
    G = flat_grasps(scene, T_world_obj)
    assert len(G) > 0
    Tw = T_world_obj @ G
    lowest = np.min((Tw[:, None, :3, :3] @ gripper_corners()[None, :, :, None])[..., 2, 0] + Tw[:, None, 2, 3], axis=1)
    assert np.all(lowest > 0.0) and np.allclose(Tw[:, 2, 2], -1.0)
    expert = Expert()
    for _ in range(40):
        if scene.step(expert.act(scene)):
            break
    assert scene.success
