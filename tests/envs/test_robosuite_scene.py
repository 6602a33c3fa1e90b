"""robosuite's Lift through our interface (issue 25): camera model checked by projection, oracle view, gripper
mask, the relative action on OSC_POSE, success, and demos in our dataset layout. Skipped without the
``[robosuite]`` extra (CI does not install MuJoCo)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")

from spartn.data import load_demos, validate, write_demos  # noqa: E402
from spartn.envs.robosuite import RobosuiteConfig, RobosuiteScene, look_at, pose_error  # noqa: E402
from spartn.envs.robosuite_expert import RobosuiteExpert, dataset_meta, run_expert_episode  # noqa: E402
from spartn.geometry import encode_action, invert, pose_from_vector  # noqa: E402


@pytest.fixture(scope="module")
def scene():
    with RobosuiteScene(RobosuiteConfig(task="Lift", height=64, width=80)) as s:
        s.reset(seed=3)
        yield s


def project(K, T_world_cam, p_world):
    p_cam = invert(T_world_cam) @ np.append(p_world, 1.0)
    uv = K @ p_cam[:3]
    return uv[:2] / uv[2]


def cube_centroid(scene, seg) -> np.ndarray:
    """(u, v) of the cube's pixels' centre, pixel i spanning [i, i + 1) (K's convention)."""
    cube = scene.env.sim.model.geom_name2id("cube_g0_vis")
    v, u = np.nonzero(seg == cube)
    assert len(u) > 10, "the cube should be in view"
    return np.array([u.mean() + 0.5, v.mean() + 0.5])


def test_T_ee_cam_is_rigid_and_K_projects_the_cube_where_it_is_seen(scene):
    """The cube's centre projects through K and ``T_world_ee @ T_ee_cam`` onto its segmentation's centroid, before
    and after a turn of the hand that moves it across the image by > 10 px (a flipped, mirrored or mis-mounted
    camera model would miss by about that much)."""
    cam = scene.camera_info()
    uvs = []
    for turn in (None, np.array([0.0, 0.0, 0.0, 0.3, -0.3, 0.0])):
        if turn is not None:
            scene.step(encode_action(pose_from_vector(turn), -1.0, scene.action_scale))
        T_world_ee = scene.ee_pose()
        np.testing.assert_allclose(invert(T_world_ee) @ scene._camera_pose(), scene.T_ee_cam, atol=1e-9)
        uv = project(cam.K, T_world_ee @ cam.T_ee_cam, scene.object_pose()[:3, 3])
        seen = cube_centroid(scene, scene.segmentation())
        assert np.linalg.norm(uv - seen) < 1.0, (uv, seen)
        uvs.append(uv)
    assert np.linalg.norm(uvs[1] - uvs[0]) > 10


def test_oracle_view_hides_the_robot_and_matches_the_observation_elsewhere(scene):
    image, T_world_ee = scene.observe()
    mask = scene.gripper_mask()
    assert 0.05 < mask.mean() < 0.5 and mask[-1].any() and not mask[0].any()  # the hand at the bottom
    oracle, depth = scene.render_wrist(T_world_ee @ scene.T_ee_cam)
    assert oracle.shape == image.shape and oracle.dtype == np.uint8
    diff = np.abs(oracle.astype(int) - image.astype(int)).max(axis=-1)
    assert (diff[~mask] <= 2).mean() > 0.995
    assert diff[mask].mean() > 20  # the hand is gone: table where it was
    # the oracle renders any pose: a camera 25 cm above the cube, looking at a point 4 cm beside it
    cube = scene.object_pose()[:3, 3]
    T_world_cam = look_at(cube + np.array([0.05, 0.0, 0.25]), cube + np.array([0.0, 0.08, 0.0]), 0.3)
    rgb, depth2 = scene.render_wrist(np.stack([T_world_cam, T_world_cam]))
    assert rgb.shape == (2, 64, 80, 3) and depth2.shape == (2, 64, 80)
    red = (rgb[0, ..., 0] > 120) & (rgb[0, ..., 1] < 80) & (rgb[0, ..., 2] < 80)  # the red cube
    v, u = np.nonzero(red)
    seen = np.array([u.mean() + 0.5, v.mean() + 0.5])
    uv = project(scene.K, T_world_cam, cube)
    assert np.linalg.norm(uv - np.array([40, 32])) > 8
    assert np.linalg.norm(uv - seen) < 1.5, (uv, seen)
    # depth in metres along the optical axis: the cube's near face, in front of its centre (cube ~4 cm)
    z_centre = (invert(T_world_cam) @ np.append(cube, 1.0))[2]
    d = depth2[0, int(seen[1]), int(seen[0])]
    assert z_centre - 0.03 < d < z_centre, (d, z_centre)
    assert np.isfinite(depth).all() and (depth > 0).all()
    np.testing.assert_array_equal(scene.observe()[0], image)  # rendering the oracle changed nothing


def test_relative_action_moves_the_hand_in_its_own_frame(scene):
    T_ee_eedes = pose_from_vector(np.array([0.03, -0.02, 0.02, 0.0, 0.0, 0.25]))
    T0 = scene.ee_pose()
    scene.step(encode_action(T_ee_eedes, -1.0, scene.action_scale))
    pos_err, rot_err = pose_error(scene.ee_pose(), T0 @ T_ee_eedes)
    # 4.1 cm and 0.25 rad asked in the hand's frame; one step of ≤ 10 OSC control steps gets within a few mm
    # (a world-frame or inverted mapping would miss by centimetres)
    assert pos_err < 0.008 and rot_err < 0.04


def test_expert_demos_lift_the_cube_and_round_trip_through_our_dataset_layout(tmp_path):
    with RobosuiteScene(RobosuiteConfig(task="Lift", height=48, width=48)) as s:
        expert = RobosuiteExpert()
        demos = [run_expert_episode(s, expert, seed, name=f"demo_{i}") for i, seed in enumerate((0, 1))]
        meta = dataset_meta(s)
    for d in demos:
        # success is robosuite's own _check_success (the cube 4 cm above the table), ended on
        assert d.success and d.actions[-1, 6] == 1.0 and d.actions[0, 6] == -1.0 and len(d) < 20
        assert pose_error(d.T_world_ee[0], d.T_world_ee[-1])[1] > 0.3  # the start is tilted: real rotation
    path = write_demos(tmp_path / "lift.hdf5", demos, meta)
    summary = validate(path, kind="demonstrations")
    assert summary["demos"] == 2 and summary["success_rate"] == 1.0
    assert (summary["height"], summary["width"]) == (48, 48)
    back, back_meta = load_demos(path)
    np.testing.assert_array_equal(back[0].images, demos[0].images)
    np.testing.assert_allclose(back[1].T_world_ee, demos[1].T_world_ee, atol=1e-6)
    np.testing.assert_allclose(back_meta.camera.T_ee_cam, meta.camera.T_ee_cam)
    np.testing.assert_array_equal(back_meta.gripper_mask, meta.gripper_mask)


def test_depth_close_grasps_once_where_the_cube_is_between_the_fingers_and_ignores_g():
    """``close="depth"`` on Lift: a policy that only moves (here the expert's motion, its g ignored) gets one close
    and lift from the scene once the heuristic sees the cube between the fingers, which ends the episode with
    robosuite's own success; a hand that stays at the start gets its one close at the last step, and fails."""
    with RobosuiteScene(RobosuiteConfig(task="Lift", height=64, width=64, close="depth")) as s:
        expert = RobosuiteExpert()
        for seed in (0, 1):
            s.reset(seed)
            assert not s.object_in_gripper()
            closes = []
            while not s.done:
                a = expert.act(s)
                closes.append(a[6] > 0)
                s.step(np.concatenate([a[:6], [1.0]]))  # g says close at every step: ignored until the heuristic
            assert s.success and s.gripper_width() > 0.03  # closed on the cube, not on nothing
            assert s.num_steps < 15 and not any(closes[:-1])  # the expert had not asked to close before the end
            assert s.object_pose()[2, 3] > s.start_object_pose()[2, 3] + 0.04
        s.config.max_steps = 2
        s.reset(0)
        s.step(np.zeros(7))
        assert not s.done and s.gripper_width() > 0.07  # g = 0 → open; the heuristic does not fire at the start
        assert s.step(np.zeros(7)) and not s.success and s.gripper_width() < 0.01  # closed once, on nothing
    with RobosuiteScene(RobosuiteConfig(task="Lift", height=64, width=64)) as s:  # the policy's close: g obeyed
        s.reset(0)
        s.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))
        assert not s.done and s.gripper_width() < 0.03  # closing (10 control steps; the depth close waits longer)


def test_pick_place_can_expert_from_a_tilted_start_and_seeded_resets():
    """The same seed gives the same episode; the expert, asked at every visited state, puts the can in its bin
    (robosuite's own _check_success), turning the hand on the way."""
    with RobosuiteScene(RobosuiteConfig(task="PickPlaceCan", height=32, width=32)) as s:
        s.reset(seed=5)
        first = (s.ee_pose(), s.object_pose())
        s.reset(seed=6)
        assert pose_error(first[1], s.object_pose())[0] > 1e-3
        demo = run_expert_episode(s, RobosuiteExpert(), seed=5, images=False)
        np.testing.assert_allclose(demo.T_world_ee[0], first[0], atol=1e-9)
        assert demo.success and s.env._check_success()
        assert pose_error(demo.T_world_ee[0], demo.T_world_ee[-1])[1] > 0.2
        assert (demo.actions[:, 6] > 0).any() and demo.actions[-1, 6] < 0  # closed to carry, opened to release


def test_torch_s_compiler_imports_after_a_robosuite_render():
    """Mesa's LLVM (EGL rendering) and triton's clashed: importing torch._inductor after a render segfaulted, which
    killed `spartn experiment` at its first BC training after the collection (a fresh process: the order matters)."""
    import subprocess
    import sys

    code = ("from spartn.envs.robosuite import RobosuiteConfig, RobosuiteScene\n"
            "s = RobosuiteScene(RobosuiteConfig(task='Lift', height=32, width=32))\n"
            "s.reset(0); s.observe(); s.close()\n"
            "import torch\ntorch.use_deterministic_algorithms(True, warn_only=True)\nimport torch._inductor\n"
            "print('alive')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and "alive" in proc.stdout, proc.stderr[-2000:]


def test_robosuite_warnings_stay_quiet_and_errors_do_not(caplog):
    """robosuite logs a dozen warnings per scene that do not concern these tasks (controller parts the Panda
    lacks, optional packages); they are filtered unless SPARTN_ROBOSUITE_LOG=1. Errors are never filtered."""
    import logging

    from spartn.envs.robosuite import ROBOSUITE_LOGGER

    with caplog.at_level(logging.DEBUG, logger=ROBOSUITE_LOGGER):
        with RobosuiteScene(RobosuiteConfig(task="Lift", height=32, width=32)):
            pass
        assert not [r for r in caplog.records if r.name == ROBOSUITE_LOGGER]
        logging.getLogger(ROBOSUITE_LOGGER).error("a real problem")
        assert [r.getMessage() for r in caplog.records if r.name == ROBOSUITE_LOGGER] == ["a real problem"]
