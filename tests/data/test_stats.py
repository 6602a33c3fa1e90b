"""``action_stats`` / ``spartn info FILE --actions``: per-step rotation and translation of a dataset's actions."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from spartn.cli import app
from spartn.data import CameraInfo, DatasetMeta, Demo, write_demos
from spartn.data.stats import action_stats

runner = CliRunner()
#: A non-default scale: the statistics must decode with the file's own action_scale.
SCALE = np.array([0.1, 0.1, 0.1, np.pi / 4, np.pi / 4, np.pi / 4, 1.0])
AXIS = np.array([1.0, 2.0, -2.0]) / 3.0  # a unit axis that mixes every Euler angle


def _raw_action(angle_deg: float, translation_mm: float, gripper: float) -> np.ndarray:
    """A normalised action rotating ``angle_deg`` about AXIS and moving ``translation_mm`` along (3, 4, 0)/5."""
    euler = Rotation.from_rotvec(np.radians(angle_deg) * AXIS).as_euler("xyz")
    t = translation_mm / 1000.0 * np.array([0.6, 0.8, 0.0])
    return np.concatenate([t, euler, [gripper]]) / SCALE


def _write(path, demos, **attrs):
    cam = CameraInfo(K=np.array([[4.0, 0, 4], [0, 4, 4], [0, 0, 1]]), T_ee_cam=np.eye(4), height=8, width=8)
    meta = DatasetMeta(camera=cam, gripper_mask=np.zeros((8, 8), bool), action_scale=SCALE, attrs=attrs)
    return write_demos(path, demos, meta, valid_fraction=0.0)


def _demo(name, actions, extras=None):
    n = len(actions)
    return Demo(name=name, images=np.zeros((n, 8, 8, 3), np.uint8), T_world_ee=np.tile(np.eye(4), (n, 1, 1)),
                actions=np.asarray(actions), extras=extras or {})


@pytest.fixture
def demo_file(tmp_path):
    # Open steps rotate 1, 2, 3, 4, 10° and move 10, 20, 30, 40, 50 mm; two closing steps (a big rotation and
    # translation each) must be left out.
    open_steps = [_raw_action(a, t, -1.0) for a, t in zip((1, 2, 3, 4, 10), (10, 20, 30, 40, 50), strict=True)]
    close_steps = [_raw_action(40, 90, 1.0), _raw_action(40, 90, 1.0)]
    demos = [_demo("demo_0", open_steps[:3] + close_steps[:1]), _demo("demo_1", open_steps[3:] + close_steps[1:])]
    return _write(tmp_path / "demos.hdf5", demos)


def test_demo_actions_closed_form(demo_file):
    s = action_stats(demo_file)
    assert s["augmented"] is False and s["open_steps"] == 5 and s["close_steps_excluded"] == 2
    # Linear-interpolation p90 of 5 sorted values sits at rank 0.9·4 = 3.6: 4 + 0.6·(10 − 4) = 7.6.
    assert s["actions"]["rotation_deg"] == pytest.approx({"median": 3.0, "p90": 7.6, "max": 10.0}, abs=1e-4)
    assert s["actions"]["translation_mm"] == pytest.approx({"median": 30.0, "p90": 46.0, "max": 50.0}, abs=1e-3)
    assert "perturbation" not in s


def test_augmented_file_shows_labels_and_perturbations(tmp_path):
    # ε: translation (3, 0, 4) mm = 5 mm, 0.1 rad about x; and (0, 0, 2) mm, Euler (0, 0.2, 0): 0.2 rad.
    eps = np.array([[0.003, 0.0, 0.004, 0.1, 0.0, 0.0], [0.0, 0.0, 0.002, 0.0, 0.2, 0.0]])
    labels = [_raw_action(6, 12, -1.0), _raw_action(8, 16, -1.0)]
    aug = _write(tmp_path / "aug.hdf5", [_demo("demo_0", labels, {"source_step": np.array([5, 6]),
                                                                   "perturbation": eps})], synthesizer="oracle")
    s = action_stats(aug)
    assert s["augmented"] is True and s["open_steps"] == 2 and s["close_steps_excluded"] == 0
    assert s["actions"]["rotation_deg"] == pytest.approx({"median": 7.0, "p90": 7.8, "max": 8.0}, abs=1e-4)
    assert s["actions"]["translation_mm"]["median"] == pytest.approx(14.0, abs=1e-3)
    assert s["perturbation"]["rotation_deg"] == pytest.approx(
        {"median": np.degrees(0.15), "p90": np.degrees(0.19), "max": np.degrees(0.2)}, abs=1e-6)
    assert s["perturbation"]["translation_mm"] == pytest.approx({"median": 3.5, "p90": 4.7, "max": 5.0}, abs=1e-6)


def test_info_actions_cli_table_and_json(demo_file):
    r = runner.invoke(app, ["info", str(demo_file), "--actions"])
    assert r.exit_code == 0, r.output
    assert "actions: 5 open-gripper steps (2 close steps excluded)" in r.output
    assert "actions: rotation (°)" in r.output and "7.60" in r.output
    r = runner.invoke(app, ["info", str(demo_file), "--actions", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert out["demos"] == 2 and out["action_stats"]["actions"]["translation_mm"]["max"] == pytest.approx(50.0)
    r = runner.invoke(app, ["info", str(demo_file), "--json"])
    assert "action_stats" not in json.loads(r.output)


def test_all_closed_file_has_no_open_statistics(tmp_path):
    path = _write(tmp_path / "closed.hdf5", [_demo("demo_0", [_raw_action(5, 5, 1.0)])])
    s = action_stats(path)
    assert s["open_steps"] == 0 and s["close_steps_excluded"] == 1
    assert s["actions"]["rotation_deg"] == {"median": None, "p90": None, "max": None}
    r = runner.invoke(app, ["info", str(path), "--actions"])
    assert r.exit_code == 0 and "—" in r.output
