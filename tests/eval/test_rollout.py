"""Closed-loop evaluation: identical trials for every method, the results.json schema, videos, DAgger relabels."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spartn.eval.rollout import ExpertPolicy, RandomPolicy, evaluate, rollout_episode, trial_seed
from spartn.sim.expert import Expert
from spartn.sim.objects import resolve_objects
from spartn.sim.scene import GraspScene, SceneConfig


def test_trial_seeds_depend_only_on_seed_object_trial():
    assert trial_seed(0, "duck", 3) == trial_seed(0, "duck", 3)
    assert len({trial_seed(0, "duck", t) for t in range(10)}) == 10
    assert trial_seed(0, "duck", 0) != trial_seed(0, "mug", 0) != trial_seed(1, "mug", 0)


def test_results_schema_and_identical_trials_across_policies(tmp_path):
    objs = resolve_objects("duck,random_900")
    expert = evaluate("expert", objs, trials=2, seed=7, out_dir=tmp_path / "expert", videos=1, quiet=True)
    random = evaluate("random", objs, trials=2, seed=7, out_dir=tmp_path / "random", quiet=True)
    on_disk = json.loads((tmp_path / "expert" / "results.json").read_text())
    assert on_disk == json.loads(json.dumps(expert))
    assert {"success_rate", "per_object", "trials"} <= set(on_disk)
    assert 0.0 <= on_disk["success_rate"] <= 1.0
    assert set(on_disk["per_object"]) == {"duck", "random_900"}
    for t in on_disk["trials"]:
        assert {"object", "seed", "success", "steps"} <= set(t)
        assert isinstance(t["success"], bool) and 1 <= t["steps"] <= 40
    assert [(t["object"], t["seed"]) for t in expert["trials"]] == [(t["object"], t["seed"]) for t in random["trials"]]
    assert expert["success_rate"] == 1.0
    assert random["success_rate"] <= 0.1
    videos = list((tmp_path / "expert" / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_random_policy_fails(tmp_path):
    objs = resolve_objects("cube,sphere,random_950")
    results = evaluate(RandomPolicy(0), objs, trials=3, seed=0, out_dir=tmp_path, quiet=True)
    assert results["success_rate"] <= 0.1


def test_rollout_episode_records_expert_relabels():
    with GraspScene(SceneConfig()) as scene:
        scene.reset(resolve_objects("random_010")[0], 1)
        rec = rollout_episode(scene, ExpertPolicy(), max_steps=40, expert=Expert())
        assert rec.success and rec.steps == len(rec.actions) == len(rec.images) == len(rec.T_world_ee)
        assert rec.images.shape[1:] == (96, 96, 3) and rec.images.dtype == np.uint8
        np.testing.assert_allclose(rec.actions, rec.expert_actions)  # the expert relabels its own states
        scene.reset(resolve_objects("random_010")[0], 1)
        rec = rollout_episode(scene, RandomPolicy(3), max_steps=5, expert=Expert())
        assert rec.steps <= 5 and rec.expert_actions.shape == (rec.steps, 7)
        assert np.all(np.abs(rec.expert_actions) <= 1.0)


def test_unreadable_checkpoint_is_one_error_before_any_output_even_with_workers(tmp_path):
    import subprocess
    import sys

    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    out = tmp_path / "eval"
    proc = subprocess.run([sys.executable, "-m", "spartn.cli", "eval", "--policy", str(junk), "--objects",
                           "heldout-ood", "--trials", "1", "--workers", "2", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "junk.pt: not a readable checkpoint" in proc.stderr
    assert "Traceback" not in proc.stderr and "BrokenProcessPool" not in proc.stderr
    assert not out.exists()


def test_an_interrupted_evaluation_resumes_per_trial_with_the_same_results(tmp_path, monkeypatch):
    """A failure between trials keeps the finished ones in trials.parts/; the rerun runs only the rest and writes
    the results.json an uninterrupted run writes (then removes trials.parts/)."""
    import spartn.eval.rollout as rollout

    objs = resolve_objects("cube,random_950")
    whole = evaluate("random", objs, trials=2, seed=3, out_dir=tmp_path / "whole", quiet=True, max_steps=3)
    assert not rollout.trials_dir(tmp_path / "whole").exists()

    run_trial, ran, limit = rollout._run_trial, [], [3]

    def dies_after_three(job):
        if len(ran) == limit[0]:
            raise RuntimeError("killed")
        ran.append((job[0]["name"], job[1]))
        return run_trial(job)

    monkeypatch.setattr(rollout, "_run_trial", dies_after_three)
    with pytest.raises(RuntimeError, match="killed"):
        evaluate("random", objs, trials=2, seed=3, out_dir=tmp_path / "cut", quiet=True, max_steps=3)
    assert len(list(rollout.trials_dir(tmp_path / "cut").glob("*.json"))) == 3
    assert not (tmp_path / "cut" / "results.json").exists()
    ran.clear()
    limit[0] = None
    resumed = evaluate("random", objs, trials=2, seed=3, out_dir=tmp_path / "cut", quiet=True, max_steps=3)
    assert ran == [("random_950", 1)]  # only the trial the kill left
    assert (tmp_path / "cut" / "results.json").read_text() == (tmp_path / "whole" / "results.json").read_text()
    assert resumed == whole and not rollout.trials_dir(tmp_path / "cut").exists()
    # Finished trials of another evaluation (here: another episode cap) are not reused.
    ran.clear()
    evaluate("random", objs, trials=2, seed=3, out_dir=tmp_path / "whole", quiet=True, max_steps=4, keep_trials=True)
    assert len(ran) == 4 and len(list(rollout.trials_dir(tmp_path / "whole").glob("*.json"))) == 4


def test_an_in_process_evaluation_builds_a_fresh_scene_every_recycle_episodes_with_the_same_results(
        tmp_path, monkeypatch):
    """One process, many episodes: a fresh PyBullet client every RECYCLE_EPISODES (as a pooled worker is replaced)
    keeps memory flat, and since a trial depends only on its scene seed, the results do not change."""
    import spartn.eval.rollout as rollout
    import spartn.sim.scene as scene_mod

    objs = resolve_objects("cube,random_950")
    once = evaluate("expert", objs, trials=3, seed=5, out_dir=tmp_path / "once", quiet=True, max_steps=6)
    built = []
    real = scene_mod.GraspScene

    class Counted(real):
        def __init__(self, *a, **k):
            built.append(1)
            super().__init__(*a, **k)

    monkeypatch.setattr(scene_mod, "GraspScene", Counted)
    monkeypatch.setattr(rollout, "RECYCLE_EPISODES", 2)
    recycled = evaluate("expert", objs, trials=3, seed=5, out_dir=tmp_path / "recycled", quiet=True, max_steps=6)
    assert len(built) == 3  # 6 episodes: scenes for 1-2, 3-4, 5-6
    assert recycled == once


def test_a_checkpoint_is_evaluated_at_the_image_size_it_was_trained_on(tmp_path):
    """A policy trained on 32x32 demos is evaluated on 32x32 renders (it refused the scene's default 96x96)."""
    from spartn.policy import TrainConfig, train
    from tests.policy.synthetic import SMALL_NET, write_synthetic

    ckpt = train(TrainConfig(data=write_synthetic(tmp_path / "d.hdf5", size=32), out=tmp_path / "p", steps=2,
                             batch=4, quiet=True, **SMALL_NET))
    r = evaluate(str(ckpt), resolve_objects("cube"), trials=1, seed=0, out_dir=tmp_path / "e", quiet=True,
                 max_steps=2, videos=1)
    assert len(r["trials"]) == 1 and 1 <= r["trials"][0]["steps"] <= 2
    import imageio.v3 as iio

    assert iio.imread(r["videos"][0], index=0).shape[:2] == (32 * 3, 32 * 3)  # frames upscaled 3x by write_video
