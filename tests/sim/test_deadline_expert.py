"""The deadline expert (DESIGN §5, after GA-DDPG's OMG expert): 20 time-indexed waypoints, a 5-step stand-off tail,
GA-DDPG's grasp rule, and re-plans to the remaining deadline."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from spartn.geometry import decode_action, invert, make_pose, pose_from_vector
from spartn.sim.expert import Expert, approach_waypoint, deadline_step
from spartn.sim.objects import resolve_objects
from spartn.sim.scene import GraspScene, SceneConfig, pose_error


@pytest.fixture(scope="module")
def scene():
    s = GraspScene(SceneConfig())
    yield s
    s.close()


def _pose(v):
    return pose_from_vector(np.asarray(v, dtype=np.float64))


def test_approach_waypoints_are_the_standoff_line():
    T_grasp = _pose([0.4, 0.1, 0.05, 0.3, -0.2, 1.0])
    for remaining in range(6):
        W = approach_waypoint(T_grasp, remaining, standoff=0.08, approach_steps=5)
        local = invert(T_grasp) @ W
        np.testing.assert_allclose(local[:3, :3], np.eye(3), atol=1e-12)
        np.testing.assert_allclose(local[:3, 3], [0.0, 0.0, -0.016 * remaining], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-0.4, 0.4), min_size=3, max_size=3), st.lists(st.floats(-1.2, 1.2), min_size=3, max_size=3),
       st.integers(6, 20))
def test_following_the_plan_reaches_pregrasp_then_grasp_on_time(t, r, remaining):
    """Noise-free, the plan arrives at the pre-grasp when 5 steps are left and at the grasp when none are; each
    pre-tail step is the same fraction of the straight path (re-planning from a waypoint changes nothing)."""
    T_grasp = _pose([0.45, 0.0, 0.03, np.pi, 0.0, 0.3])
    T = T_grasp @ _pose([*t, *r])
    T_pre = approach_waypoint(T_grasp, 5)
    d0 = np.linalg.norm(T[:3, 3] - T_pre[:3, 3])
    steps = []
    for left in range(remaining, 0, -1):
        T_next = deadline_step(T, T_grasp, left)
        steps.append(np.linalg.norm(T_next[:3, 3] - T[:3, 3]))
        T = T_next
        if left == 6:
            assert pose_error(T, T_pre)[0] < 1e-9 and pose_error(T, T_pre)[1] < 1e-7
    assert pose_error(T, T_grasp)[0] < 1e-9 and pose_error(T, T_grasp)[1] < 1e-7
    n_pre = remaining - 5
    np.testing.assert_allclose(steps[:n_pre], d0 / n_pre, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(steps[n_pre:], 0.016, atol=1e-9)


def test_a_late_replan_spreads_the_correction_over_the_steps_left():
    T_grasp = _pose([0.45, 0.0, 0.03, np.pi, 0.0, 0.0])
    T_pre = approach_waypoint(T_grasp, 5)
    T = T_pre @ make_pose(Rotation.from_euler("x", 0.3).as_matrix(), np.array([0.05, 0.0, 0.0]))
    one = deadline_step(T, T_grasp, 6)   # one step before the tail: the whole correction now
    three = deadline_step(T, T_grasp, 8)  # three steps left: a third of it
    assert pose_error(one, T_pre)[0] < 1e-9
    np.testing.assert_allclose(np.linalg.norm(three[:3, 3] - T[:3, 3]), 0.05 / 3, rtol=1e-6)


@pytest.mark.parametrize("name,seed", [("random_010", 11), ("random_321", 12), ("duck", 13)])
def test_demo_takes_the_horizon_and_obeys_the_grasp_rule(scene, name, seed):
    scene.reset(resolve_objects(name)[0], seed)
    expert = Expert()
    T_start = scene.ee_pose()
    n, done = 0, False
    while not done:
        a = expert.act(scene)
        if n == 0:
            T_grasp = scene.object_pose() @ expert._T_obj_grasp
            # GA-DDPG's rule: ≤ 90° of hand rotation; the camera's image-down axis not pointing up in the world
            assert pose_error(T_start, T_grasp)[1] <= np.pi / 2 + 1e-9
            assert (T_grasp[:3, :3] @ scene.T_ee_cam[:3, 1])[2] < 0.3
        assert np.all(np.abs(a) <= 1.0)
        done = scene.step(a)
        n += 1
    assert scene.success and n == 21  # 20 waypoints, then close


def test_replan_after_a_push_keeps_the_deadline(scene):
    scene.reset(resolve_objects("random_010")[0], 14)
    expert = Expert()
    n, done = 0, False
    while not done:
        if n == 8:
            scene.set_ee_pose(scene.ee_pose() @ _pose([0.04, -0.04, 0.0, 0.2, -0.2, 0.2]))
        a = expert.act(scene)
        T, _ = decode_action(a, scene.action_scale)
        done = scene.step(a)
        n += 1
    assert scene.success and n <= 21


def test_the_label_is_a_function_of_the_state_and_step(scene):
    """A fresh expert asked at a visited state of a demo gives the demo's own label there (no history)."""
    scene.reset(resolve_objects("random_321")[0], 16)
    expert, poses, actions = Expert(), [], []
    for _ in range(12):
        poses.append(scene.ee_pose())
        actions.append(expert.act(scene))
        scene.step(actions[-1])
    for k in (3, 7, 11):
        scene.teleport(poses[k], k)
        # the teleport reaches the pose to within the IK tolerance (1 mm = 0.017 of the 6 cm action bound)
        np.testing.assert_allclose(Expert().act(scene), actions[k], atol=5e-3)


def test_labels_depend_on_the_steps_left(scene):
    """The same state labelled with fewer steps left asks for a larger step (the deadline planner)."""
    scene.reset(resolve_objects("random_321")[0], 15)
    T0 = scene.ee_pose()
    sizes = []
    for step in (0, 10):
        scene.teleport(T0, step)
        T, _ = decode_action(Expert().act(scene), scene.action_scale)
        sizes.append(np.linalg.norm(T[:3, 3]))
    assert sizes[1] > 1.5 * sizes[0]


def _counting(expert):
    calls = []
    choose = expert.choose_grasp

    def counted(scene):
        calls.append(scene.num_steps)
        return choose(scene)

    expert.choose_grasp = counted
    return calls


def test_sticky_expert_chooses_once_on_the_plan_and_again_off_it(scene):
    """grasp="sticky" (OMG's plan-once): one grasp choice for a whole clean demo, a new one where the hand was
    pushed off the plan, and none after that while it follows the new plan; "every" chooses at every call."""
    obj = resolve_objects("random_010")[0]
    for mode in ("every", "sticky"):
        scene.reset(obj, 14)
        expert = Expert(grasp=mode)
        calls = _counting(expert)
        n, done = 0, False
        while not done:
            if n == 8:
                scene.set_ee_pose(scene.ee_pose() @ _pose([0.04, -0.04, 0.0, 0.2, -0.2, 0.2]))
            done = scene.step(expert.act(scene))
            n += 1
        assert scene.success
        if mode == "every":
            assert calls == list(range(n))
        else:
            assert calls == [0, 8]


def test_sticky_and_every_agree_on_a_clean_demo_start(scene):
    """At an episode's first state both modes choose the same grasp and give the same action."""
    obj = resolve_objects("random_321")[0]
    scene.reset(obj, 16)
    np.testing.assert_allclose(Expert(grasp="sticky").act(scene), Expert().act(scene), atol=1e-12)


def test_unknown_grasp_mode_is_refused():
    with pytest.raises(ValueError, match="grasp mode"):
        Expert(grasp="once")


def test_a_relabelling_expert_never_closes_by_the_clock(scene):
    """Past the deadline the driving expert closes wherever it is (its episode must end); the relabelling one
    (DAgger, SPARTN's ``expert`` rule) still sends the hand to the grasp, and closes only at it."""
    from spartn.sim.expert import HORIZON, OVERTIME

    scene.reset(resolve_objects("random_321")[0], 15)
    T0 = scene.ee_pose()
    late = HORIZON + OVERTIME + 3
    scene.teleport(T0, late)
    T_drive, g_drive = decode_action(Expert().act(scene), scene.action_scale)
    T_label, g_label = decode_action(Expert(relabel=True).act(scene), scene.action_scale)
    assert g_drive > 0 and np.allclose(T_drive, np.eye(4))
    assert g_label < 0 and np.linalg.norm(T_label[:3, 3]) > 0.01
    # before the deadline the two are one expert
    scene.teleport(T0, 3)
    np.testing.assert_allclose(Expert(relabel=True).act(scene), Expert().act(scene), atol=1e-12)
    # and where a demo closed (at its grasp) it closes too, however late
    expert = Expert()
    scene.teleport(T0, 0)
    while decode_action(action := expert.act(scene), scene.action_scale)[1] < 0:
        scene.step(action)
    scene.teleport(scene.ee_pose(), late)
    assert decode_action(Expert(relabel=True).act(scene), scene.action_scale)[1] > 0


def _to_the_grasp(scene, obj_name, seed):
    """Reset and run the driving expert until it would close; returns the number of steps taken."""
    scene.reset(resolve_objects(obj_name)[0], seed)
    expert, n = Expert(), 0
    while decode_action(action := expert.act(scene), scene.action_scale)[1] < 0:
        scene.step(action)
        n += 1
    return n


@pytest.mark.parametrize("offset", [[0.0, 0.0, 0.0], [0.0, 0.0, -0.03], [0.02, 0.0, 0.0], [0.0, 0.05, -0.05]])
def test_a_test_close_predicts_the_close_and_leaves_the_scene_as_it_was(scene, offset):
    """close_would_lift() says what step(close) then scores, and a scene tested three times lifts the object along
    the same path as one never tested."""
    n = _to_the_grasp(scene, "random_321", 16)
    T = scene.ee_pose() @ make_pose(np.eye(3), np.asarray(offset))
    scene.teleport(T, n)
    predicted = [scene.close_would_lift() for _ in range(3)]
    assert not scene.done and not scene.success
    close = np.r_[np.zeros(6), 1.0]
    scene.step(close)
    tested = (scene.success, scene.object_pose(), scene.gripper_qpos())
    _to_the_grasp(scene, "random_321", 16)
    scene.teleport(T, n)
    scene.step(close)
    assert predicted == [tested[0]] * 3
    assert scene.success == tested[0]
    np.testing.assert_allclose(scene.object_pose(), tested[1], atol=1e-9)
    np.testing.assert_allclose(scene.gripper_qpos(), tested[2], atol=1e-9)


def test_the_relabelling_expert_closes_where_a_close_works(scene):
    """Off its own grasp (here 15 mm back along the approach) the driving expert still moves, while the relabelling
    one says close exactly when a test close lifts the object; far from every grasp it never tests."""
    n = _to_the_grasp(scene, "random_321", 16)
    T_at = scene.ee_pose()
    outcomes = set()
    for back in (0.015, 0.03, 0.045):
        scene.teleport(T_at @ make_pose(np.eye(3), np.array([0.0, 0.0, -back])), n)
        lifts = scene.close_would_lift()
        outcomes.add(lifts)
        assert decode_action(Expert().act(scene), scene.action_scale)[1] < 0
        assert (decode_action(Expert(relabel=True).act(scene), scene.action_scale)[1] > 0) == lifts
    assert outcomes == {True, False}  # the probe crosses the edge of the region
    scene.teleport(scene.T_world_ee0, 0)
    scene.close_would_lift = lambda: pytest.fail("tested far from every grasp")
    try:
        assert not scene.closable()
    finally:
        del scene.close_would_lift
