"""robosuite through the benchmark's own stages (issue 25, part 4): collection with DART noise, the oracle
synthesizer, closed-loop evaluation and DAgger's relabelling, all given ``robosuite:Lift`` as their objects.
Skipped without the ``[robosuite]`` extra (CI does not install MuJoCo)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")

from spartn.augment.synthesizers import OracleSynthesizer  # noqa: E402
from spartn.data import load_demos, validate  # noqa: E402
from spartn.envs.robosuite import RobosuiteConfig, RobosuiteScene  # noqa: E402
from spartn.envs.robosuite_expert import RobosuiteExpert  # noqa: E402
from spartn.eval.dagger import collect_relabels  # noqa: E402
from spartn.eval.rollout import RandomPolicy, evaluate  # noqa: E402
from spartn.sim.collect import collect  # noqa: E402
from spartn.sim.objects import resolve_objects  # noqa: E402


@pytest.fixture(scope="module")
def dart_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("rs") / "dart.hdf5"
    return collect("robosuite:Lift", episodes=2, seed=0, out=out, dart=True, image_size=48, quiet=True)


def test_collect_writes_robosuite_demos_in_our_layout(dart_file):
    s = validate(dart_file)
    assert s["demos"] == 2
    demos, meta = load_demos(dart_file)
    assert meta.env_args["spartn_config"]["task"] == "Lift" and meta.env_args["dart"] is True
    assert meta.attrs["expert"] == "robosuite-scripted"
    assert meta.camera.height == 48 and meta.gripper_mask.shape == (48, 48) and meta.gripper_mask.any()
    for d in demos:
        assert d.object == "Lift" and d.images.shape[1:] == (48, 48, 3)
        assert d.attrs["scene"]["config"]["benchmark"] == "robosuite"
        assert np.abs(d.actions).max() <= 1.0
    # DART: at least one noised step in the window, and only there
    steps = [k for d in demos for k in d.attrs["dart_steps"]]
    assert steps and all(5 <= k <= 13 for k in steps)


def test_oracle_rebuilds_a_robosuite_demo_and_renders_what_it_saw(dart_file):
    demos, meta = load_demos(dart_file)
    demo = demos[0]
    state = OracleSynthesizer().fit(demo, meta.camera, meta.gripper_mask)
    try:
        rgb = OracleSynthesizer().render(state, demo.T_world_ee[0] @ meta.camera.T_ee_cam)[0]
    finally:
        state.close()
    diff = np.abs(rgb.astype(int) - demo.images[0].astype(int)).max(axis=-1)
    assert (diff[~meta.gripper_mask] <= 2).mean() > 0.99


def test_evaluate_the_expert_on_a_robosuite_task(tmp_path):
    r = evaluate("expert", "robosuite:Lift", trials=2, seed=5, out_dir=tmp_path, quiet=True)
    assert r["objects"] == "robosuite:Lift" and r["max_steps"] == 40 and len(r["trials"]) == 2
    assert r["success_rate"] == 1.0  # the expert lifts 99 of 100 (docs/robosuite.md)
    random = evaluate("random", "robosuite:Lift", trials=1, seed=5, out_dir=tmp_path / "random", quiet=True,
                      max_steps=3)
    assert random["trials"][0]["steps"] == 3 and not random["trials"][0]["success"]


def test_depth_close_through_collect_and_evaluate(tmp_path):
    """``close="depth"`` travels from collect into the file's env_args, demos still close by the expert's g (their
    labels hold a close), and evaluate's scene closes for the expert's motion by the heuristic, well before the cap."""
    from spartn.data import read_meta
    from spartn.sim.benchmarks import config_from_meta

    path = collect("robosuite:Lift", episodes=1, seed=0, out=tmp_path / "d.hdf5", image_size=48, quiet=True,
                   close="depth")
    meta = read_meta(path)
    assert config_from_meta(meta).close == "depth"
    (demo,), _ = load_demos(path)
    assert demo.success and (demo.actions[:, 6] > 0).any()
    r = evaluate("expert", "robosuite:Lift", trials=2, seed=5, out_dir=tmp_path / "ev", quiet=True, close="depth")
    assert r["success_rate"] == 1.0 and all(t["steps"] < 15 for t in r["trials"])  # the cap is 40


def test_dagger_relabels_robosuite_rollouts_with_robosuite_s_expert():
    cfg = RobosuiteConfig(task="Lift", height=48, width=48)
    objs = resolve_objects("robosuite:Lift")
    demos, success = collect_relabels(RandomPolicy(seed=1), objs, [11], cfg, max_steps=3,
                                      expert="robosuite-scripted", label_steps=(1, 3))
    (demo,) = demos
    assert success == [False] and list(demo.extras["rollout_step"]) == [1, 2]
    # the label at a visited state is the expert's action there: replay the rollout to step 1 and ask it
    with RobosuiteScene(cfg) as scene:
        scene.reset(11)
        scene.step(RandomPolicy(seed=1).act(None, None))
        np.testing.assert_allclose(scene.ee_pose(), demo.T_world_ee[0], atol=1e-9)
        np.testing.assert_allclose(RobosuiteExpert().act(scene), demo.actions[0], atol=1e-9)
