"""Demonstration collection (Algorithm 1, line 1: the expert demonstrations τ), optionally with DART noise.

Each episode ``i`` of a collection seeded ``S`` is fixed by ``(S, i)`` alone: its object, its scene seed and its
DART noise stream, so ``--workers`` never changes a byte of the output. Failed expert episodes are kept, with
``success = False``, so the dataset is an honest record of what the expert did.

DART (Laskey et al. 2017, DESIGN §5): at steps 5–13, with probability 0.5, the executed motion is the expert's
relative action composed with ε (t ~ U(±4 cm), Euler angles ~ U(±0.2 rad)); the *label* stays the expert's
action at the visited (noisy) state, and the expert re-plans from wherever the noise took the hand.
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from spartn.data import DatasetMeta, DatasetWriter, Demo
from spartn.geometry import decode_action, sample_noise
from spartn.progress import progress_bar
from spartn.sim.objects import ObjectSpec, resolve_objects

DART_STEPS = (5, 13)  # inclusive step window
DART_PROB = 0.5
DART_TRANS = 0.04
DART_ROT = 0.2


def episode_seeds(seed: int, i: int) -> tuple[int, int]:
    """(scene seed, DART noise seed) of episode ``i`` — derived from (seed, i) only."""
    a, b = np.random.SeedSequence([int(seed), int(i)]).generate_state(2)
    return int(a), int(b)


def episode_objects(objects: list[ObjectSpec], episodes: int, seed: int) -> list[ObjectSpec]:
    """Which object each episode uses: cycles through a seeded permutation so every object is used evenly."""
    perm = np.random.default_rng(np.random.SeedSequence([int(seed), 7])).permutation(len(objects))
    return [objects[perm[i % len(objects)]] for i in range(episodes)]


def run_expert_episode(scene, expert, obj: ObjectSpec, scene_seed: int, dart_rng: np.random.Generator | None,
                       depth: bool = False, name: str = "demo_0") -> Demo:
    """One expert demonstration (optionally DART-noised) as a :class:`spartn.data.Demo`.

    Returns arrays over N steps: images (N, H, W, 3), ``T_world_ee`` (N, 4, 4), actions (N, 7) = the expert's
    normalised command at each visited state, gripper_qpos (N, 2), rewards/dones, optional depth (N, H, W).
    """
    scene.reset(obj, scene_seed)
    expert.reset()
    images, poses, actions, qpos, depths, noisy = [], [], [], [], [], []
    done = False
    while not done:
        if depth:
            image, d, T_world_ee = scene.observe_depth()
            depths.append(d)
        else:
            image, T_world_ee = scene.observe()
        action = expert.act(scene)
        images.append(image)
        poses.append(T_world_ee)
        actions.append(action)
        qpos.append(scene.gripper_qpos())
        k = len(actions) - 1
        T_ee_eedes, g = decode_action(action, scene.action_scale)
        perturbed = False
        if dart_rng is not None:
            # Draw the coin and the noise at every step so the stream does not depend on the window.
            coin = dart_rng.random()
            eps = sample_noise(dart_rng, 1, DART_ROT, DART_TRANS)[0]
            if DART_STEPS[0] <= k <= DART_STEPS[1] and coin < DART_PROB and g <= 0:
                T_ee_eedes = T_ee_eedes @ eps
                perturbed = True
        noisy.append(perturbed)
        done = scene.apply(T_ee_eedes, float(g))
    n = len(actions)
    rewards = np.zeros(n)
    rewards[-1] = float(scene.success)
    return Demo(
        name=name,
        images=np.stack(images),
        T_world_ee=np.stack(poses),
        actions=np.stack(actions),
        gripper_qpos=np.stack(qpos),
        rewards=rewards,
        dones=np.arange(n) == n - 1,
        depth=np.stack(depths) if depth else None,
        object=obj.name,
        success=bool(scene.success),
        attrs={"scene": scene.scene_attrs(), "dart_steps": np.flatnonzero(noisy).tolist()},
    )


# ---------------------------------------------------------------------- worker processes
_WORKER: dict = {}


def _worker_init(config_dict: dict, expert: str = "deadline") -> None:
    from spartn.sim.expert import make_expert
    from spartn.sim.scene import GraspScene, SceneConfig

    _WORKER["scene"] = GraspScene(SceneConfig.from_dict(config_dict))
    _WORKER["expert"] = make_expert(expert)


def _worker_episode(job: tuple) -> Demo:
    i, obj_dict, seed, dart, depth = job
    scene_seed, dart_seed = episode_seeds(seed, i)
    rng = np.random.default_rng(dart_seed) if dart else None
    return run_expert_episode(_WORKER["scene"], _WORKER["expert"], ObjectSpec.from_dict(obj_dict), scene_seed,
                              rng, depth=depth, name=f"demo_{i}")


def _episodes(jobs: list[tuple], config_dict: dict, workers: int, expert: str = "deadline") -> Iterator[Demo]:
    if workers <= 1:
        _worker_init(config_dict, expert)
        try:
            for job in jobs:
                yield _worker_episode(job)
        finally:
            _WORKER.pop("scene").close()
        return
    import multiprocessing as mp

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_worker_init,
                             initargs=(config_dict, expert)) as pool:
        yield from pool.map(_worker_episode, jobs, chunksize=1)


def collect(objects, episodes: int, seed: int, out, dart: bool = False, workers: int = 1, image_size: int = 96,
            depth: bool = False, quiet: bool = False, config=None, expert: str = "deadline") -> Path:
    """Collect ``episodes`` expert demonstrations into a DESIGN §3 file at ``out`` (atomic write).

    Args:
        objects: an ``--objects`` spec (``"train"``, paths, …) or a list of :class:`ObjectSpec`.
        episodes: number of demos (failed ones kept, flagged ``success = False``).
        seed: collection seed; demo ``i`` depends only on (seed, i).
        dart: inject DART noise at steps 5–13 (the labels stay the expert's).
        workers: processes (each owns one scene); the output does not depend on it.
        image_size: square image side (pixels).
        depth: also store ``obs/robot0_eye_in_hand_depth``.
        config: a :class:`spartn.sim.scene.SceneConfig` (overrides ``image_size``).
        expert: ``"deadline"`` (GA-DDPG's 20-step planner, the default) or ``"capped"`` (the earlier expert);
            see :mod:`spartn.sim.expert`.
    Returns:
        the output path.
    """
    from spartn.sim.expert import EXPERTS
    from spartn.sim.scene import GraspScene, SceneConfig

    if episodes <= 0:
        raise ValueError(f"episodes must be positive, got {episodes}")
    if expert not in EXPERTS:
        raise ValueError(f"unknown expert {expert!r}: choose one of {', '.join(EXPERTS)}")
    objs = objects if (isinstance(objects, list) and objects and isinstance(objects[0], ObjectSpec)) \
        else resolve_objects(objects)
    cfg = config or SceneConfig(height=image_size, width=image_size)
    probe = GraspScene(cfg)
    camera, mask = probe.camera_info(), probe.gripper_mask()
    probe.close()
    spec = objects if isinstance(objects, str) else [o.name for o in objs]
    meta = DatasetMeta(
        camera=camera,
        gripper_mask=mask,
        action_scale=np.asarray(cfg.action_scale, dtype=np.float64),
        env_args={"env_name": "spartn-sim-grasp", "type": "spartn.sim", "env_kwargs": cfg.to_dict(),
                  "objects": spec, "dart": dart, "seed": int(seed), "expert": expert},
        attrs={"collector": "expert", "expert": expert, "dart": bool(dart), "seed": int(seed)},
    )
    chosen = episode_objects(objs, episodes, seed)
    jobs = [(i, chosen[i].to_dict(), int(seed), bool(dart), bool(depth)) for i in range(episodes)]
    successes = 0
    with DatasetWriter(out, meta) as writer, progress_bar(quiet) as bar:
        task = bar.add_task("collect", total=episodes)
        for demo in _episodes(jobs, cfg.to_dict(), workers, expert):
            writer.write_demo(demo)
            successes += int(bool(demo.success))
            bar.update(task, advance=1, description=f"collect ({successes} ok)")
    return Path(out)
