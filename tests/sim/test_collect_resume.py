"""A killed ``collect`` resumes per episode to the bytes an uninterrupted run writes, and leaves no junk; two
collections filling an empty ``$SPARTN_CACHE`` at once both succeed.

Small on purpose: the earlier (``capped``) expert, which plans in ~1 s an episode, and 16² images.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import spartn.sim.collect as collect_mod
from spartn.data import load_demos
from spartn.sim.assets import cache_dir
from spartn.sim.collect import collect
from spartn.sim.objects import resolve_objects

ROOT = Path(__file__).resolve().parents[2]
OBJECTS, EPISODES, SEED = "random_010,duck", 3, 4
ARGS = dict(objects=resolve_objects(OBJECTS),  # as the CLI passes them
             episodes=EPISODES, seed=SEED, image_size=16, expert="capped", quiet=True)


def cli(out, *extra, episodes: int = EPISODES) -> list[str]:
    return [sys.executable, "-m", "spartn.cli", "collect", "--objects", OBJECTS, "--episodes", str(episodes),
            "--seed", str(SEED), "--image-size", "16", "--expert", "capped", "--quiet", "--out", str(out), *extra]


def env(**kw) -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT), **kw}


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if ".tmp-" in p.name or p.name.endswith(".parts"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> bytes:
    """The file an uninterrupted run writes."""
    return collect(out=tmp_path_factory.mktemp("ref") / "demos.hdf5", **ARGS).read_bytes()


def test_an_interrupted_collection_resumes_per_episode_to_the_same_bytes(tmp_path, monkeypatch, reference):
    out = tmp_path / "demos.hdf5"
    real = collect_mod.run_expert_episode
    ran = []

    def interrupted_at_the_third(*a, **kw):
        if len(ran) == 2:
            raise KeyboardInterrupt  # Ctrl-C between units of work
        ran.append(kw["name"])
        return real(*a, **kw)

    monkeypatch.setattr(collect_mod, "run_expert_episode", interrupted_at_the_third)
    with pytest.raises(KeyboardInterrupt):
        collect(out=out, **ARGS)
    assert not out.exists()
    assert sorted(p.name for p in (tmp_path / "demos.hdf5.parts").iterdir()) == ["demo_0.hdf5", "demo_1.hdf5"]

    ran.clear()
    monkeypatch.setattr(collect_mod, "run_expert_episode", lambda *a, **kw: ran.append(kw["name"]) or real(*a, **kw))
    collect(out=out, **ARGS)
    assert ran == ["demo_2"]  # only the episode that never finished was run again
    assert out.read_bytes() == reference
    assert list(tmp_path.iterdir()) == [out]  # the shard folder went with the merge
    ran.clear()
    collect(out=out, **ARGS)  # the same command once more: the finished file is the answer, nothing runs
    assert ran == [] and out.read_bytes() == reference


def test_a_collection_made_by_other_simulator_code_is_not_reused(tmp_path, monkeypatch, reference):
    """Neither a finished file nor its shards are the answer once spartn/sim's sources (or pybullet) changed."""
    out = tmp_path / "demos.hdf5"
    out.write_bytes(reference)
    real = collect_mod.run_expert_episode
    ran = []
    monkeypatch.setattr(collect_mod, "run_expert_episode", lambda *a, **kw: ran.append(kw["name"]) or real(*a, **kw))
    collect(out=out, keep_shards=True, **ARGS)
    assert ran == [] and out.read_bytes() == reference  # the same code: nothing runs
    monkeypatch.setattr(collect_mod, "code_fingerprint", lambda robosuite=False: "other simulator code")
    collect(out=out, keep_shards=True, **ARGS)
    assert ran == [f"demo_{i}" for i in range(EPISODES)]
    ran.clear()
    out.unlink()  # only the other code's shards are left: they are not reused either
    monkeypatch.undo()
    monkeypatch.setattr(collect_mod, "run_expert_episode", lambda *a, **kw: ran.append(kw["name"]) or real(*a, **kw))
    collect(out=out, **ARGS)
    assert ran == [f"demo_{i}" for i in range(EPISODES)] and out.read_bytes() == reference


def test_kill_9_of_the_process_group_then_the_same_command_completes_identically(tmp_path, reference):
    """``kill -9`` of a ``--workers 2`` collection (main process and workers) once an episode is in; the rerun,
    with one worker, reuses that episode's shard, sweeps the dead writers' temp files and writes the same bytes."""
    out, parts = tmp_path / "demos.hdf5", tmp_path / "demos.hdf5.parts"
    proc = subprocess.Popen(cli(out, "--workers", "2"), env=env(), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not list(parts.glob("demo_*.hdf5")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = {p.name: p.stat().st_ino for p in parts.glob("demo_*.hdf5")}
    assert done and not out.exists(), "the kill came too late to test a resume"
    # What a kill -9 can leave: a temp file of the output or of a shard, its writer dead.
    (tmp_path / f"demos.hdf5.tmp-{proc.pid}").write_bytes(b"torn")
    (parts / f"demo_2.hdf5.tmp-{proc.pid}").write_bytes(b"torn")

    rerun = subprocess.run(cli(out, "--keep-shards"), env=env(), capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert out.read_bytes() == reference
    assert {p.name: p.stat().st_ino for p in parts.glob("demo_*.hdf5") if p.name in done} == done  # reused
    assert sorted(p.name for p in parts.iterdir()) == [f"demo_{i}.hdf5" for i in range(EPISODES)]
    assert [p for p in tmp_path.rglob("*.tmp-*")] == []


def test_two_collections_fill_an_empty_cache_at_once(tmp_path, reference):
    """Textures, meshes and the Panda URDF are written by both processes at the same time; each reads only whole
    files, so both succeed with the data a warm cache gives. The grasp candidates are copied in from the warm cache
    the reference run filled: sampling them cold takes minutes of CPU per object (it kept CI's two cores busy
    for over 6 min), and their file goes through the same atomic writer as the rest."""
    cache = tmp_path / "cache"
    (cache / "grasps").mkdir(parents=True)
    for f in (cache_dir() / "grasps").glob("*.npz"):
        if f.name.startswith(("random_010_", "duck_")):
            shutil.copy2(f, cache / "grasps" / f.name)
    assert len(list((cache / "grasps").glob("*.npz"))) >= 2
    outs = [tmp_path / "a.hdf5", tmp_path / "b.hdf5"]
    procs = [subprocess.Popen(cli(o, episodes=1), env=env(SPARTN_CACHE=str(cache)), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for o in outs]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    assert outs[0].read_bytes() == outs[1].read_bytes()
    ref = tmp_path / "ref.hdf5"
    ref.write_bytes(reference)
    (got, *_), _ = load_demos(outs[0])
    (want, *_), _ = load_demos(ref, ["demo_0"])
    np.testing.assert_array_equal(got.images, want.images)
    np.testing.assert_array_equal(got.actions, want.actions)
    assert (cache / "grasps").is_dir() and any(cache.glob("texture_*.png")) and any(cache.glob("box_*.obj"))
    assert leftovers(tmp_path) == []
