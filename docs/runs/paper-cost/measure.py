"""Per-unit costs for `spartn bench cost` (issue 21): one stage per invocation, printed as one JSON line.

Run from the repository root with the project's venv, one invocation at a time:

    .venv/bin/python docs/runs/paper-cost/measure.py collect --episodes 4 [--dart] [--seed 0]
    .venv/bin/python docs/runs/paper-cost/measure.py grasps --count 3
    .venv/bin/python docs/runs/paper-cost/measure.py nerf --data D.hdf5 --demos 0,1 --out DIR
    .venv/bin/python docs/runs/paper-cost/measure.py augment --data D.hdf5 --demos 0,1 --synth nerf --nerfs DIR --out F
    .venv/bin/python docs/runs/paper-cost/measure.py train --data D.hdf5 [--aug F] --encoder resnet18 --batch 100 ...
    .venv/bin/python docs/runs/paper-cost/measure.py eval --policy CKPT --objects heldout-ood --trials 1
    .venv/bin/python docs/runs/paper-cost/measure.py dagger --policy CKPT --data D.hdf5 --episodes 4
    .venv/bin/python docs/runs/paper-cost/measure.py sizes FILE...

Why not the wall time of a whole command: the machine has 2 cores shared with other jobs, so wall time measures the
load, and a command's start-up (imports, scene build, object stat, data load) is a large share of a short run. Each
unit here is timed in-process after the start-up, as CPU time (``time.process_time``: user + system time of every
thread of this process), i.e. the core-seconds the unit occupied whatever else ran. Training is the marginal cost:
two trainings of N and 3N steps on the same data, their CPU-time difference over 2N steps. The peak RSS is this
process's ``VmHWM`` at the end (one stage per process, so it is that stage's peak, imports included).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path


def _cpu_wall():
    return time.process_time(), time.perf_counter()


def _since(t):
    c, w = _cpu_wall()
    return round(c - t[0], 3), round(w - t[1], 3)


def _vmhwm_bytes() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return 0


def _env() -> dict:
    import torch

    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    return {"date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "code": rev, "cpus": os.cpu_count(),
            "torch_threads": torch.get_num_threads(), "cuda": torch.cuda.is_available(),
            "loadavg": open("/proc/loadavg").read().split()[:3]}


def collect_cmd(a) -> dict:
    """Expert (or DART) episodes as a collect worker runs them (:func:`spartn.sim.collect.run_expert_episode` on one
    scene), each timed alone. The grasp candidates of each object (computed once per object, then cached in
    ``~/.cache/spartn/grasps``) are loaded first and timed apart, and so is the worker's scene build."""
    import tempfile

    import numpy as np

    from spartn.data import DatasetMeta, write_demos
    from spartn.sim.assets import cache_dir
    from spartn.sim.benchmarks import expert_name, make_expert, make_scene, scene_config
    from spartn.sim.collect import episode_objects, episode_seeds, run_expert_episode
    from spartn.sim.grasps import _key, load_grasps
    from spartn.sim.objects import resolve_objects

    objs = resolve_objects("train")
    seed = a.seed + (1 if a.dart else 0)  # the runner's DART collection uses seed + 1
    chosen = episode_objects(objs, a.episodes, seed)
    grasps = []
    for obj in dict.fromkeys(chosen):
        cached = (cache_dir() / "grasps" / f"{_key(obj)}.npz").exists()
        t = _cpu_wall()
        load_grasps(obj)
        grasps.append({"object": obj.name, "cached": cached, "cpu_s": _since(t)[0]})
    cfg = scene_config(objs, 96, 96, a.close)
    t = _cpu_wall()
    scene, expert = make_scene(cfg.to_dict()), make_expert(cfg.to_dict(), expert_name(cfg, "deadline"))
    setup = _since(t)
    episodes = []
    demos = []
    for i, obj in enumerate(chosen):
        scene_seed, dart_seed = episode_seeds(seed, i)
        rng = np.random.default_rng(dart_seed) if a.dart else None
        t = _cpu_wall()
        demo = run_expert_episode(scene, expert, obj, scene_seed, rng, name=f"demo_{i}")
        cpu, wall = _since(t)
        episodes.append({"object": obj.name, "steps": len(demo), "cpu_s": cpu, "wall_s": wall,
                         "success": bool(demo.success)})
        demos.append(demo)
    meta = DatasetMeta(camera=scene.camera_info(), gripper_mask=scene.gripper_mask(),
                       action_scale=np.asarray(cfg.action_scale, dtype=np.float64), env_args={}, attrs={})
    scene.close()
    with tempfile.TemporaryDirectory() as tmp:
        path = write_demos(Path(tmp) / "demos.hdf5", demos, meta)
        size = Path(path).stat().st_size
    cpu = [e["cpu_s"] for e in episodes]
    steps = [e["steps"] for e in episodes]
    cold = [g["cpu_s"] for g in grasps if not g["cached"]]
    return {"stage": "collect", "dart": a.dart, "close": a.close, "seed": seed, "scene_setup_cpu_wall_s": setup,
            "episodes": episodes, "episode_core_s": round(sum(cpu) / len(cpu), 3),
            "step_core_s": round(sum(cpu) / sum(steps), 4), "steps_per_episode_mean": round(float(np.mean(steps)), 2),
            "grasps": grasps, "grasp_compute_core_s_mean": round(sum(cold) / len(cold), 3) if cold else None,
            "file_bytes": size, "frame_bytes": round(size / sum(steps), 1)}


def grasps_cmd(a) -> dict:
    """The grasp candidates of ``--count`` training objects that have none cached yet (computed, not written: a
    collection on a fresh machine computes them once per object and caches them)."""
    from spartn.sim.assets import cache_dir
    from spartn.sim.grasps import _key, compute_grasps
    from spartn.sim.objects import resolve_objects

    objs = resolve_objects("train")
    cold = [o for o in objs if not (cache_dir() / "grasps" / f"{_key(o)}.npz").exists()]
    rows = []
    for obj in cold[: a.count]:
        t = _cpu_wall()
        compute_grasps(obj)
        cpu, wall = _since(t)
        rows.append({"object": obj.name, "cpu_s": cpu, "wall_s": wall})
    return {"stage": "grasps", "train_objects": len(objs), "uncached_train_objects": len(cold), "timed": rows,
            "grasp_compute_core_s_mean": round(sum(r["cpu_s"] for r in rows) / len(rows), 3) if rows else None}


def nerf_cmd(a) -> dict:
    """One field per demo, 1 torch thread (the local pool's share with a worker per core), on the CPU."""
    from spartn.nerf import fit_many
    from spartn.nerf.field import read_field_header

    demos = [int(i) for i in a.demos.split(",")]
    t = _cpu_wall()
    fit_many(a.data, demos[:1], a.out, workers=1, quiet=True, threads=1, device="cpu")
    first = _since(t)
    t = _cpu_wall()
    paths = fit_many(a.data, demos, a.out, workers=1, quiet=True, threads=1, device="cpu")
    rest = _since(t)  # the first field is reused: this call fits the others
    per = (rest[0]) / (len(demos) - 1) if len(demos) > 1 else first[0]
    files = {str(k): Path(p).stat().st_size for k, p in paths.items()}
    return {"stage": "nerf", "threads": 1, "fields": len(paths), "first_call_cpu_wall_s": first,
            "rest_call_cpu_wall_s": rest, "field_core_s": round(per, 3),
            "fit_seconds": {str(k): round(read_field_header(p)["info"]["fit_seconds"], 2) for k, p in paths.items()},
            "field_bytes": files}


def augment_cmd(a) -> dict:
    """Each demo of ``--demos`` augmented as one augment job does it (:func:`spartn.augment.run.fit_and_augment` with
    the paper's label rule: the synthesizer's per-demo fit, i.e. NeRF field load + splat bake or the oracle's scene
    rebuild, timed apart from noise, labels, renders and splice), in this process on ``--threads`` torch threads, with
    the profile's window and N_aug; then the augmented demos written as one DESIGN §3 file (the writer the shard
    merge uses) for its bytes per frame."""
    import torch

    from spartn.augment import AugmentParams
    from spartn.augment.pipeline import augment_demo
    from spartn.augment.synthesizers import make_synthesizer
    from spartn.data import DatasetMeta, load_demos, validate, write_demos

    torch.set_num_threads(a.threads)
    demos = [int(i) for i in a.demos.split(",")]
    params = AugmentParams(synthesizer=a.synth, n_aug=a.n_aug, steps=(a.first, a.last), seed=0)
    kwargs = {"renderer": "splat", "device": "cpu"} if a.synth == "nerf" else {}
    if a.synth == "nerf":
        kwargs["nerf_dir"] = a.nerfs
    if a.synth == "homography":
        kwargs["fill"] = "black"
    synth = make_synthesizer(a.synth, **kwargs)
    rows, outs = [], []
    loaded, meta = load_demos(a.data, [f"demo_{i}" for i in demos])
    for demo in loaded:
        t = _cpu_wall()
        state = synth.fit(demo, meta.camera, meta.gripper_mask)
        fit = _since(t)
        t = _cpu_wall()
        out, _ = augment_demo(demo, meta.camera, meta.gripper_mask, synth, state, params, meta.action_scale)
        render = _since(t)
        if callable(getattr(state, "close", None)):
            state.close()
        rows.append({"demo": demo.name, "frames": len(out), "fit_cpu_wall_s": fit, "render_cpu_wall_s": render,
                     "field": getattr(state, "field_action", None)})
        outs.append(out)
    frames = sum(r["frames"] for r in rows)
    cpu = sum(r["render_cpu_wall_s"][0] for r in rows)
    fit_cpu = sum(r["fit_cpu_wall_s"][0] for r in rows)
    aug_meta = DatasetMeta(camera=meta.camera, gripper_mask=meta.gripper_mask, action_scale=meta.action_scale,
                           env_args=meta.env_args, attrs={**params.to_attrs(), "source": Path(a.data).name,
                                                          "synth_kwargs": kwargs}, valid=[])
    path = write_demos(a.out, outs, aug_meta, valid_fraction=0.0)
    validate(path, kind="augmented")
    size = Path(path).stat().st_size
    return {"stage": "augment", "synth": a.synth, "n_aug": a.n_aug, "window": [a.first, a.last], "threads": a.threads,
            "demos": rows, "frames": frames, "fit_core_s_per_demo": round(fit_cpu / len(rows), 3),
            "frame_core_s": round(cpu / frames, 5), "frame_core_s_with_fit": round((cpu + fit_cpu) / frames, 5),
            "file": str(path), "file_bytes": size,
            "frame_bytes": round(size / frames, 1)}


def train_cmd(a) -> dict:
    """Two trainings on the same data, ``steps`` and ``3 × steps``: the CPU-time difference over the extra steps is
    the marginal cost of a step (data load, cache build and the closing validation cancel)."""
    import torch

    from spartn.policy import TrainConfig, train

    out = Path(a.out)
    common = {"data": a.data, "aug": a.aug, "encoder": a.encoder, "loss": a.loss, "batch": a.batch, "lr": a.lr,
              "image_aug": a.image_aug, "time_input": True, "horizon": 20, "quiet": True, "threads": a.threads,
              "device": "cpu", "eval_every": 10**9, "ckpt_every": 10**9, "log_every": 10**9}
    runs = []
    for steps in (a.steps, 3 * a.steps):
        t = _cpu_wall()
        ckpt = train(TrainConfig(out=out / f"s{steps}", steps=steps, **common))
        runs.append(_since(t))
    per = (runs[1][0] - runs[0][0]) / (2 * a.steps)
    cache = sorted(str(p) for p in Path(a.aug).parent.glob(Path(a.aug).name + ".images-*.npy")) if a.aug else []
    return {"stage": "train", "encoder": a.encoder, "loss": a.loss, "batch": a.batch, "image_aug": a.image_aug,
            "threads": a.threads, "torch_threads": torch.get_num_threads(), "steps": [a.steps, 3 * a.steps],
            "cpu_wall_s": runs, "step_core_s": round(per, 4), "checkpoint": str(ckpt),
            "checkpoint_bytes": Path(ckpt).stat().st_size,
            "image_cache": {p: Path(p).stat().st_size for p in cache}}


def eval_cmd(a) -> dict:
    """Closed-loop episodes of one policy on one thread, after one untimed warm-up episode."""
    import tempfile

    import numpy as np
    import torch

    from spartn.eval.rollout import evaluate
    from spartn.policy import Policy
    from spartn.sim.objects import resolve_objects

    torch.set_num_threads(1)
    policy = Policy.load(a.policy)
    objs = resolve_objects(a.objects)
    with tempfile.TemporaryDirectory() as tmp:
        evaluate(policy, objs[:1], trials=1, seed=a.seed + 1, out_dir=Path(tmp) / "warm", quiet=True, close=a.close)
        t = _cpu_wall()
        r = evaluate(policy, objs, trials=a.trials, seed=a.seed, out_dir=Path(tmp) / "e", quiet=True, close=a.close)
        cpu, wall = _since(t)
    n = len(r["trials"])
    lengths = [int(tr.get("steps", 0)) for tr in r["trials"]]
    return {"stage": "eval", "policy": a.policy, "encoder": policy.config.encoder, "objects": a.objects,
            "episodes": n, "cpu_wall_s": [cpu, wall], "episode_core_s": round(cpu / n, 3),
            "success_rate": r["success_rate"],
            "steps_mean": round(float(np.mean(lengths)), 2) if any(lengths) else None}


def dagger_cmd(a) -> dict:
    """DAgger's rollouts with the expert's relabels (GA-DDPG's window 6–11), as one round collects them."""
    import numpy as np
    import torch

    from spartn.data import read_meta
    from spartn.eval.dagger import collect_relabels, episode_plan
    from spartn.policy import Policy
    from spartn.sim.benchmarks import config_from_meta
    from spartn.sim.objects import resolve_objects

    torch.set_num_threads(1)
    policy = Policy.load(a.policy)
    meta = read_meta(a.data)
    cfg = config_from_meta(meta)
    objs = resolve_objects("train")
    picks, seeds = episode_plan(0, 1, a.episodes + 1, len(objs))
    chosen = [objs[i] for i in picks]
    collect_relabels(policy, chosen[:1], seeds[:1], cfg, expert="deadline", label_steps=(6, 12))  # warm-up
    t = _cpu_wall()
    demos, success = collect_relabels(policy, chosen[1:], seeds[1:], cfg, expert="deadline", label_steps=(6, 12))
    cpu, wall = _since(t)
    return {"stage": "dagger", "policy": a.policy, "encoder": policy.config.encoder, "episodes": a.episodes,
            "cpu_wall_s": [cpu, wall], "rollout_core_s": round(cpu / a.episodes, 3),
            "relabelled_frames": int(sum(len(d) for d in demos)),
            "rollout_success": float(np.mean(success)) if success else None}


def sizes_cmd(a) -> dict:
    """Bytes per stored frame and steps per demo of existing files (expert / DART demos, augmented sets)."""
    from spartn.data import load_demos

    rows = {}
    for f in a.files:
        demos, _ = load_demos(f, images=False)
        frames = sum(len(d) for d in demos)
        size = Path(f).stat().st_size
        rows[f] = {"bytes": size, "demos": len(demos), "frames": frames, "frame_bytes": round(size / frames, 1),
                   "steps_per_demo": [len(d) for d in demos],
                   "static_steps_per_demo": [len(d.static_window()) for d in demos]}
    return {"stage": "sizes", "files": rows}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect")
    c.add_argument("--episodes", type=int, default=4)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--dart", action="store_true")
    c.add_argument("--close", default="depth")
    gr = sub.add_parser("grasps")
    gr.add_argument("--count", type=int, default=3)
    n = sub.add_parser("nerf")
    n.add_argument("--data", required=True)
    n.add_argument("--demos", default="0,1")
    n.add_argument("--out", required=True)
    g = sub.add_parser("augment")
    g.add_argument("--data", required=True)
    g.add_argument("--demos", default="0,1")
    g.add_argument("--synth", default="nerf")
    g.add_argument("--nerfs", default=None)
    g.add_argument("--n-aug", type=int, default=100)
    g.add_argument("--first", type=int, default=5)
    g.add_argument("--last", type=int, default=13)
    g.add_argument("--threads", type=int, default=1)
    g.add_argument("--out", required=True)
    t = sub.add_parser("train")
    t.add_argument("--data", required=True)
    t.add_argument("--aug", default=None)
    t.add_argument("--encoder", default="conv")
    t.add_argument("--loss", default="mse")
    t.add_argument("--batch", type=int, default=64)
    t.add_argument("--lr", type=float, default=5e-4)
    t.add_argument("--steps", type=int, default=10)
    t.add_argument("--image-aug", action="store_true")
    t.add_argument("--threads", type=int, default=1)
    t.add_argument("--out", required=True)
    e = sub.add_parser("eval")
    e.add_argument("--policy", required=True)
    e.add_argument("--objects", default="heldout-ood")
    e.add_argument("--trials", type=int, default=1)
    e.add_argument("--seed", type=int, default=1000)
    e.add_argument("--close", default="depth")
    d = sub.add_parser("dagger")
    d.add_argument("--policy", required=True)
    d.add_argument("--data", required=True)
    d.add_argument("--episodes", type=int, default=4)
    s = sub.add_parser("sizes")
    s.add_argument("files", nargs="+")
    a = p.parse_args(argv)
    env = _env()
    result = {"collect": collect_cmd, "grasps": grasps_cmd, "nerf": nerf_cmd, "augment": augment_cmd,
              "train": train_cmd, "eval": eval_cmd, "dagger": dagger_cmd, "sizes": sizes_cmd}[a.cmd](a)
    result.update(env=env, peak_rss_bytes=_vmhwm_bytes(), loadavg_after=open("/proc/loadavg").read().split()[:3])
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
