"""Which simulator an object set, a config dict or a dataset belongs to (spartn.sim.benchmarks, issue 25). None of
this builds a robosuite scene, so it runs without the [robosuite] extra."""

from __future__ import annotations

import numpy as np
import pytest

from spartn.data import CameraInfo, DatasetMeta
from spartn.envs.robosuite import RobosuiteConfig
from spartn.sim.benchmarks import (
    config_from_dict,
    config_from_meta,
    expert_name,
    is_robosuite,
    robosuite_task,
    scene_config,
)
from spartn.sim.objects import ObjectSetError, resolve_objects
from spartn.sim.scene import SceneConfig


def test_robosuite_tasks_resolve_as_their_own_object():
    (obj,) = resolve_objects("robosuite:PickPlaceCan")
    assert (obj.name, obj.path) == ("PickPlaceCan", "robosuite:PickPlaceCan")
    assert robosuite_task([obj]) == "PickPlaceCan"
    assert robosuite_task(resolve_objects("heldout-ood")) is None


@pytest.mark.parametrize("spec", ["robosuite:Stack", "robosuite:"])
def test_an_unknown_robosuite_task_is_refused_by_name(spec):
    with pytest.raises(ObjectSetError, match="robosuite tasks are Lift, PickPlaceCan"):
        resolve_objects(spec)


@pytest.mark.parametrize("spec", ["robosuite:Lift,duck", "robosuite:Lift,robosuite:PickPlaceCan"])
def test_a_robosuite_task_runs_alone(spec):
    with pytest.raises(ObjectSetError, match="runs alone"):
        robosuite_task(resolve_objects(spec))


def test_scene_config_follows_the_objects():
    rs = scene_config(resolve_objects("robosuite:Lift"), 48, 64)
    assert is_robosuite(rs) and (rs.task, rs.height, rs.width) == ("Lift", 48, 64)
    pb = scene_config(resolve_objects("duck"), 48, 64, close="env")
    assert isinstance(pb, SceneConfig) and (pb.height, pb.width, pb.close) == (48, 64, "env")
    with pytest.raises(ValueError, match="robosuite has no close where a close lifts"):
        scene_config(resolve_objects("robosuite:Lift"), close="env")
    assert scene_config(resolve_objects("robosuite:Lift"), close="depth").close == "depth"
    with pytest.raises(ValueError, match="only on Lift"):
        scene_config(resolve_objects("robosuite:PickPlaceCan"), close="depth")
    assert expert_name(rs, "deadline") == "robosuite-scripted" and expert_name(pb, "capped") == "capped"


def test_config_dicts_round_trip_to_their_own_simulator():
    rs = RobosuiteConfig(task="PickPlaceCan", height=40, start_radius=(0.2, 0.25))
    back = config_from_dict(rs.to_dict())
    assert is_robosuite(back) and back == rs
    assert "close" not in rs.to_dict()  # the policy's close: dicts (env_args, cache keys) as before it had a choice
    depth = RobosuiteConfig(task="Lift", close="depth")
    assert depth.to_dict()["close"] == "depth" and config_from_dict(depth.to_dict()) == depth
    pb = SceneConfig(height=40, close="env")
    assert config_from_dict(pb.to_dict()) == pb
    assert not is_robosuite(config_from_dict(None))


def test_episode_cap_is_the_task_s_unless_set():
    assert RobosuiteConfig(task="Lift").max_steps == 40
    assert RobosuiteConfig(task="PickPlaceCan").max_steps == 60
    assert RobosuiteConfig(task="PickPlaceCan", max_steps=7).max_steps == 7
    assert RobosuiteConfig.from_dict({"task": "PickPlaceCan", "max_steps": None}).max_steps == 60  # older dicts


def test_config_from_meta_reads_either_simulator_s_env_args():
    camera = CameraInfo(K=np.eye(3), T_ee_cam=np.eye(4), height=32, width=24)
    mask = np.zeros((32, 24), bool)
    rs = DatasetMeta(camera=camera, gripper_mask=mask, action_scale=np.ones(6),
                     env_args={"env_name": "Lift", "type": 1, "spartn_config": RobosuiteConfig(task="Lift").to_dict()})
    cfg = config_from_meta(rs)
    assert is_robosuite(cfg) and (cfg.task, cfg.height, cfg.width) == ("Lift", 32, 24)
    pb = DatasetMeta(camera=camera, gripper_mask=mask, action_scale=np.ones(6),
                     env_args={"type": "spartn.sim", "env_kwargs": SceneConfig(close="env").to_dict()})
    cfg = config_from_meta(pb)
    assert isinstance(cfg, SceneConfig) and (cfg.close, cfg.height, cfg.width) == ("env", 32, 24)
