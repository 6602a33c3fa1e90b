"""``SceneConfig.close = "env"`` (GA-DDPG's protocol): the policy only moves, the scene closes where a close lifts
the object; the default ``"policy"`` keeps the action's g as the close."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from spartn.cli import SpartnInputError, app
from spartn.data import load_demos
from spartn.experiments.config import load_profile
from spartn.geometry import decode_action
from spartn.sim.collect import collect
from spartn.sim.expert import Expert
from spartn.sim.objects import resolve_objects
from spartn.sim.scene import GraspScene, SceneConfig

OBJ, SEED = "random_321", 16


def _expert_episode(close: str) -> tuple[int, bool, list[float]]:
    """(steps, success, the expert's gripper commands) of one expert episode in a scene closed by ``close``."""
    with GraspScene(SceneConfig(close=close)) as scene:
        scene.reset(resolve_objects(OBJ)[0], SEED)
        expert, grippers = Expert(), []
        while not scene.done:
            action = expert.act(scene)
            grippers.append(float(decode_action(action, scene.action_scale)[1]))
            scene.step(action)
        return scene.num_steps, scene.success, grippers


def test_the_environment_closes_where_a_close_lifts_and_never_on_the_policys_word():
    steps_policy, ok_policy, _ = _expert_episode("policy")
    steps_env, ok_env, grippers = _expert_episode("env")
    assert ok_policy and ok_env
    # the env closed after a motion step, before the expert would have sent its own close
    assert steps_env <= steps_policy - 1 and all(g < 0 for g in grippers)
    with GraspScene(SceneConfig(close="env", max_steps=5)) as scene:
        scene.reset(resolve_objects(OBJ)[0], SEED)
        close = np.r_[np.zeros(6), 1.0]
        for _ in range(4):
            assert not scene.step(close)  # far from the object: g > 0 is not a close here
        assert scene.step(close) and not scene.success  # out of steps


def test_an_unknown_close_mode_is_refused(tmp_path):
    with pytest.raises(ValueError, match="close mode"):
        GraspScene(SceneConfig(close="gripper"))
    r = CliRunner().invoke(app, ["eval", "--policy", "random", "--objects", "cube", "--trials", "1", "--close",
                                 "gripper", "--out", str(tmp_path / "ev"), "--quiet"])
    assert isinstance(r.exception, SpartnInputError) and "--close 'gripper'" in str(r.exception)
    assert not (tmp_path / "ev").exists()


def test_collect_and_eval_carry_the_mode(tmp_path):
    """The dataset records the mode (DAgger's rollouts read it from there), eval runs under it, and a profile
    takes ``--set collect.close=env``."""
    out = collect(resolve_objects(OBJ), 1, 0, tmp_path / "d.hdf5", image_size=32, quiet=True, close="env")
    demos, meta = load_demos(out)
    assert meta.env_args["env_kwargs"]["close"] == "env"
    assert demos[0].success and (demos[0].actions[:, 6] < 0).all()  # no close in the labels: the env closed
    r = CliRunner().invoke(app, ["eval", "--policy", "expert", "--objects", OBJ, "--trials", "1", "--close", "env",
                                 "--out", str(tmp_path / "ev"), "--quiet"])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "ev" / "results.json").read_text())["success_rate"] == 1.0
    assert load_profile("quick", ["collect.close=env"])["collect"]["close"] == "env"


def test_the_depth_heuristic_closes_once_the_object_is_between_the_fingers():
    """``close = "depth"`` (GA-DDPG's termination heuristic): the expert's episode ends with one close, when the
    object has come between the fingers, and lifts; a hand far away never triggers it, and at the cap the scene
    closes once anyway (GA-DDPG retracts at its last step too)."""
    steps_env, _, _ = _expert_episode("env")
    steps_depth, ok_depth, grippers = _expert_episode("depth")
    assert ok_depth and all(g < 0 for g in grippers)
    assert steps_depth >= steps_env  # the object must be inside the gripper, not merely where a test close lifts
    with GraspScene(SceneConfig(close="depth", max_steps=3)) as scene:
        scene.reset(resolve_objects(OBJ)[0], SEED)
        assert not scene.object_in_gripper()  # at the start pose, 20-50 cm away
        open_width = scene.gripper_qpos().sum()
        assert not scene.step(np.zeros(7)) and not scene.step(np.zeros(7))
        assert scene.step(np.zeros(7)) and not scene.success  # the cap: one close on nothing
        assert scene.gripper_qpos().sum() < 0.5 * open_width  # it did close


def test_a_demo_ends_at_the_experts_close_even_under_the_depth_close():
    """A demonstration runs with ``obey_close``: the expert's close closes and lifts even where the scene's own rule
    would ignore it. pl10d's expert demo_0 (docs/runs/idle-tails): the expert reaches its grasp and says close at
    step 20, the depth heuristic does not fire there, and before this rule the hand waited at the grasp and the demo
    repeated that state with a zero-motion close label to the 40-step cap."""
    from spartn.sim.collect import run_expert_episode

    obj, seed = resolve_objects("random_037")[0], 2968811710
    with GraspScene(SceneConfig(close="depth")) as scene:
        demo = run_expert_episode(scene, Expert(), obj, seed, None)
        closes = np.flatnonzero(demo.actions[:, 6] > 0)
        assert demo.success and closes.tolist() == [len(demo.actions) - 1] == [20]
        # the scene's own rule at that state: the expert's close is ignored, and the heuristic does not fire
        scene.reset(obj, seed)
        for action in demo.actions[:-1]:
            assert not scene.step(action)
        assert not scene.object_in_gripper()
        assert not scene.step(demo.actions[-1]) and scene.num_steps == 21
