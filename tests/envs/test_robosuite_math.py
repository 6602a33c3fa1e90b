"""The robosuite adapter's pure parts (run without robosuite): our relative action → OSC_POSE delta, the start
pose's look-at, the expert's top-down grasp frames and its approach funnel."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from spartn.envs.robosuite import OSC_OUTPUT_MAX, STANDOFF, in_gripper, look_at, osc_pose_delta, top_down
from spartn.envs.robosuite_expert import (
    AT_GRASP_ROT,
    AT_GRASP_XY,
    FUNNEL_ROT,
    FUNNEL_XY,
    approach_goal,
    step_towards,
)
from spartn.geometry import decode_action, encode_action, invert, make_pose, pose_from_vector


def osc_goal(T_world_ee, delta, output_max=OSC_OUTPUT_MAX):
    """robosuite's OSC goal from a delta (``input_ref_frame="world"``, goal from the achieved pose), as its
    ``compute_goal_pos`` / ``compute_goal_ori`` define it: p + s·a, Exp(s·a_r) @ R."""
    s = np.asarray(output_max)
    R = Rotation.from_rotvec(s[3:] * delta[3:]).as_matrix() @ T_world_ee[:3, :3]
    return make_pose(R, T_world_ee[:3, 3] + s[:3] * delta[:3])


def test_osc_delta_reaches_our_relative_action_in_one_control_step():
    """A normalised action of DESIGN §2 within the controller's range: the OSC goal is T_world_ee @ T_ee_eedes."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        T_world_ee = pose_from_vector(np.concatenate([rng.uniform(-0.5, 0.5, 3), rng.uniform(-np.pi, np.pi, 3)]))
        T_ee_eedes, _ = decode_action(np.concatenate([rng.uniform(-0.45, 0.45, 6), [-1.0]]))
        goal = T_world_ee @ T_ee_eedes
        delta = osc_pose_delta(T_world_ee, goal)
        assert np.all(np.abs(delta) <= 1.0)
        np.testing.assert_allclose(osc_goal(T_world_ee, delta), goal, atol=1e-9)


def test_osc_delta_shortens_along_the_path_without_bending_it():
    T_world_ee = pose_from_vector(np.array([0.1, 0.0, 1.0, np.pi, 0.0, 0.3]))
    goal = T_world_ee @ pose_from_vector(np.array([0.12, -0.03, 0.06, 0.0, 0.9, 0.2]))
    delta = osc_pose_delta(T_world_ee, goal)
    assert np.max(np.abs(delta[:3])) == 1.0 and np.max(np.abs(delta[3:])) == 1.0
    dp = goal[:3, 3] - T_world_ee[:3, 3]
    dr = Rotation.from_matrix(goal[:3, :3] @ T_world_ee[:3, :3].T).as_rotvec()
    np.testing.assert_allclose(np.cross(delta[:3] * OSC_OUTPUT_MAX[:3], dp), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(delta[3:] * OSC_OUTPUT_MAX[3:], dr), 0.0, atol=1e-12)
    # and the shortened goal is nearer the goal than the start is
    near = osc_goal(T_world_ee, delta)
    assert np.linalg.norm(near[:3, 3] - goal[:3, 3]) < np.linalg.norm(dp)


def test_look_at_points_the_approach_axis_at_the_target():
    rng = np.random.default_rng(1)
    for _ in range(20):
        p, target, roll = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-0.8, 0.8)
        T = look_at(p, target, roll)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.linalg.det(T[:3, :3]) > 0
        np.testing.assert_allclose(T[:3, 2], (target - p) / np.linalg.norm(target - p), atol=1e-12)
        if roll == 0.0:
            assert T[2, 1] >= 0  # EE +y (the wrist camera's side) up
    T0, T1 = look_at(np.zeros(3), np.array([1.0, 0, -1]), 0.0), look_at(np.zeros(3), np.array([1.0, 0, -1]), 0.5)
    assert np.isclose(Rotation.from_matrix(T0[:3, :3].T @ T1[:3, :3]).magnitude(), 0.5)


def test_top_down_frames_and_expert_steps():
    R = top_down(np.array([0.0, 0.7, -2.0]))
    np.testing.assert_allclose(R[:, :, 2], [[0, 0, -1]] * 3, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(R[1, :2, 0], [np.cos(0.7), np.sin(0.7)])
    target = pose_from_vector(np.array([0.2, -0.05, 0.0, 0.0, 0.0, 1.0]))
    step = step_towards(target, max_pos=0.05, max_rot=0.4)  # 0.206 m / 0.05 → 5 steps
    np.testing.assert_allclose(step[:3, 3], target[:3, 3] / 5, atol=1e-12)
    np.testing.assert_allclose(Rotation.from_matrix(step[:3, :3]).as_rotvec(), [0, 0, 0.2], atol=1e-12)
    np.testing.assert_allclose(step_towards(step, 0.05, 0.4), step, atol=1e-12)  # within bounds: one step
    a = encode_action(step, -1.0)
    assert np.all(np.abs(a) <= 1.0)


def _hand(xyz, yaw=0.0) -> np.ndarray:
    """A top-down hand pose at ``yaw``, at ``xyz``."""
    return make_pose(top_down(np.array(yaw)), np.asarray(xyz, dtype=float))


def test_approach_goal_funnels_from_the_pre_grasp_down_to_the_grasp():
    grasp = _hand([0.1, -0.05, 0.82], yaw=0.3)
    above = grasp[:3, 3] + [0, 0, STANDOFF]
    # Aligned, at any height: the grasp itself.
    for h in (0.02, 0.07, 0.25):
        np.testing.assert_allclose(approach_goal(_hand(grasp[:3, 3] + [0, 0, h], 0.3), grasp), grasp, atol=1e-12)
    # Inside the close's tolerance (the state DAgger's round-1 policy of robosuite-funnel stalled at: 1.4 cm above,
    # aligned, 7° off): the grasp.
    np.testing.assert_allclose(approach_goal(_hand(grasp[:3, 3] + [0.002, -0.003, 0.014], 0.3 + 0.13), grasp), grasp,
                               atol=1e-12)
    # Far off the line (or turned far): the pre-grasp, with the grasp's rotation.
    for hand in (_hand(above + [FUNNEL_XY + AT_GRASP_XY, 0, 0], 0.3), _hand(above + [0.2, 0.1, 0.1], -1.0),
                 _hand(above, 0.3 + AT_GRASP_ROT + FUNNEL_ROT + 0.05)):
        goal = approach_goal(hand, grasp)
        np.testing.assert_allclose(goal[:3, :3], grasp[:3, :3], atol=1e-12)
        np.testing.assert_allclose(goal[:3, 3], above, atol=1e-12)
    # In between: on the line, a height proportional to the larger of the two misalignments beyond the tolerance.
    goal = approach_goal(_hand(grasp[:3, 3] + [AT_GRASP_XY + 0.4 * FUNNEL_XY, 0, 0.05], 0.3), grasp)
    np.testing.assert_allclose(goal[:3, 3], grasp[:3, 3] + [0, 0, 0.4 * STANDOFF], atol=1e-12)
    goal = approach_goal(_hand(grasp[:3, 3] + [0.5 * AT_GRASP_XY, 0, 0.05], 0.3 + AT_GRASP_ROT + 0.5 * FUNNEL_ROT),
                         grasp)
    np.testing.assert_allclose(goal[:3, 3], grasp[:3, 3] + [0, 0, 0.5 * STANDOFF], atol=1e-9)


def test_approach_labels_keep_descending_slightly_off_the_line_and_are_continuous():
    """The relabelling expert's label (DAgger, DART) at a hand 1.5 cm off the line, halfway down, still descends
    (the rule before 2026-12-21 sent it back up to the pre-grasp); below the funnel beside the object it rises; and
    a 1 mm move of the hand moves the goal by at most STANDOFF / FUNNEL_XY mm."""
    grasp = _hand([0.0, 0.0, 0.82])
    hand = _hand(grasp[:3, 3] + [0.015, 0.0, 0.06])
    step = step_towards(invert(hand) @ approach_goal(hand, grasp))
    assert (hand[:3, :3] @ step[:3, 3])[2] < -0.005
    low = _hand(grasp[:3, 3] + [0.04, 0.0, 0.01])
    step = step_towards(invert(low) @ approach_goal(low, grasp))
    assert (low[:3, :3] @ step[:3, 3])[2] > 0.005
    rng = np.random.default_rng(0)
    for _ in range(200):
        p = grasp[:3, 3] + rng.uniform([-0.05, -0.05, -0.01], [0.05, 0.05, 0.15])
        d = rng.normal(size=3)
        yaw = rng.uniform(-0.5, 0.5)
        a = approach_goal(_hand(p, yaw), grasp)
        b = approach_goal(_hand(p + 0.001 * d / np.linalg.norm(d), yaw), grasp)
        assert np.linalg.norm(a[:3, 3] - b[:3, 3]) <= 0.001 * STANDOFF / FUNNEL_XY + 1e-9


def test_in_gripper_counts_object_pixels_by_their_depth_in_the_hand_frame():
    """A fronto-parallel patch of object pixels at a known depth: inside the box only at depths that put its points
    between the fingers, and only when more than 10 per 64 px of width of them are."""
    H = W = 64
    K = np.array([[60.0, 0, 32], [0, 60.0, 32], [0, 0, 1]])
    T_ee_cam = make_pose(np.eye(3), [0.0, 0.0, -0.10])  # the camera 10 cm behind the grip site, looking along EE +z
    patch = np.zeros((H, W), bool)
    patch[30:34, 28:36] = True  # 32 pixels about the optical axis: |x| ≤ 0.5 cm, |y| ≤ 0.3 cm at 8 cm
    box = ((-0.035, 0.035), (-0.012, 0.012), (-0.040, -0.005))
    for depth_m, inside in ((0.08, True), (0.07, True), (0.099, False), (0.05, False)):
        assert in_gripper(np.full((H, W), depth_m), patch, K, T_ee_cam, box, 10) is inside, depth_m
    few = np.zeros((H, W), bool)
    few[31:33, 30:35] = True  # 10 pixels: not more than 10 per 64 px
    assert not in_gripper(np.full((H, W), 0.08), few, K, T_ee_cam, box, 10)
    wide = np.zeros((H, 2 * W), bool)  # the threshold scales with the width: 32 pixels of a 128-px image suffice
    wide[30:34, 60:68] = True
    K2 = K.copy()
    K2[0, 2] = 64
    assert in_gripper(np.full((H, 2 * W), 0.08), wide, K2, T_ee_cam, box, 10)
    wide[30:34, 64:68] = False  # 16 pixels of 128 px: not more than 20
    assert not in_gripper(np.full((H, 2 * W), 0.08), wide, K2, T_ee_cam, box, 10)
