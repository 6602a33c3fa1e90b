"""Demonstration collection (Algorithm 1, line 1: the expert demonstrations τ), optionally with DART noise.

Each episode ``i`` of a collection seeded ``S`` is fixed by ``(S, i)`` alone: its object, its scene seed and its
DART noise stream, so ``--workers`` never changes a byte of the output. Failed expert episodes are kept, with
``success = False``, so the dataset is an honest record of what the expert did.

Each episode is written to its own shard as soon as it ends (:mod:`spartn.data.shards`), so a killed collection
resumes per episode: the next run with the same settings reuses every finished episode and writes the same file
an uninterrupted run writes.

Episodes run in this process, on a local process pool (``workers``) or, with a Ray address, as one Ray task each
(:func:`spartn.distributed.map_jobs`); the file is the same bytes on all three.

DART (Laskey et al. 2017, DESIGN §5): at steps 5–13 (``dart_steps``), with probability 0.5, the executed motion
is the expert's relative action composed with ε (t ~ U(±4 cm), Euler angles ~ U(±0.2 rad)); the *label* stays the
expert's action at the visited (noisy) state, and the expert re-plans from wherever the noise took the hand.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from spartn.atomic import exit_on_sigterm, workers_stopped_on_sigterm
from spartn.data import DatasetMeta, Demo
from spartn.data.schema import SPARTN_VERSION
from spartn.data.shards import (
    digest,
    done_shard_stats,
    merge_shards,
    prepare_shards,
    remove_shards,
    shard_dir,
    shard_path,
    write_shard,
)
from spartn.geometry import decode_action, sample_noise
from spartn.progress import progress_bar
from spartn.sim.benchmarks import (
    ROBOSUITE_EXPERT,
    expert_name,
    is_robosuite,
    make_expert,
    make_scene,
    reset_scene,
    scene_config,
)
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


def code_fingerprint(robosuite: bool = False) -> str:
    """sha256 (16 hex) of what a collected dataset depends on besides its arguments: the simulator's sources
    (``spartn/sim/*.py``, ``spartn/geometry.py``) and the installed pybullet; for robosuite demos also the adapter's
    sources (``spartn/envs/*.py``) and the installed robosuite and MuJoCo. The experiment runner keys its collect
    stage with it, so a run never reuses demos made by other simulator code (a reused collect of older code is one
    way a result stops being reproducible)."""
    import hashlib
    from importlib import metadata

    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256(metadata.version("pybullet").encode())
    paths = sorted((root / "sim").glob("*.py")) + [root / "geometry.py"]
    if robosuite:
        h.update(f"robosuite {metadata.version('robosuite')} mujoco {metadata.version('mujoco')}".encode())
        paths += sorted((root / "envs").glob("*.py"))
    for path in paths:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def run_expert_episode(scene, expert, obj: ObjectSpec, scene_seed: int, dart_rng: np.random.Generator | None,
                       depth: bool = False, name: str = "demo_0", dart_steps: tuple[int, int] = DART_STEPS,
                       scan: int = 0) -> Demo:
    """One expert demonstration (optionally DART-noised at the inclusive step window ``dart_steps``) as a
    :class:`spartn.data.Demo`.

    Returns arrays over N steps: images (N, H, W, 3), ``T_world_ee`` (N, 4, 4), actions (N, 7) = the expert's
    normalised command at each visited state, gripper_qpos (N, 2), rewards/dones, optional depth (N, H, W), and
    with ``scan`` > 0 the pre-demo scan views (:func:`spartn.sim.scan.scan_views`; they change nothing else).
    """
    reset_scene(scene, obj, scene_seed)
    expert.reset()
    scan_group = None
    if scan:
        from spartn.sim.scan import scan_views

        scan_group = scan_views(scene, scan)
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
            if dart_steps[0] <= k <= dart_steps[1] and coin < DART_PROB and g <= 0:
                T_ee_eedes = T_ee_eedes @ eps
                perturbed = True
        noisy.append(perturbed)
        # The expert's close ends its demo in every close mode. Under "depth" the scene would otherwise ignore it
        # until the heuristic fires or the step cap: the hand then waits at the grasp, and the demo repeats that
        # one state with a zero-motion close label to the cap (docs/sim.md, the expert table's close row).
        done = scene.apply(T_ee_eedes, float(g), obey_close=True)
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
        scan=scan_group,
    )


# ---------------------------------------------------------------------- worker processes
_WORKER: dict = {}


def _worker_init(config_dict: dict, expert: str, meta: DatasetMeta, out: str, key_digest: str,
                 pool: bool = False) -> None:
    if pool:  # a pool worker: SIGTERM unwinds it like Ctrl-C, so a shard being written is removed, not torn
        exit_on_sigterm()
    _WORKER.update(scene=make_scene(config_dict), expert=make_expert(config_dict, expert), meta=meta,
                   out=out, digest=key_digest)


def _worker_episode(job: tuple) -> tuple[int, bool]:
    """Run episode ``i`` of the job and write it to its shard; returns (i, success)."""
    i, obj_dict, seed, dart, depth, dart_steps, scan = job
    scene_seed, dart_seed = episode_seeds(seed, i)
    rng = np.random.default_rng(dart_seed) if dart else None
    demo = run_expert_episode(_WORKER["scene"], _WORKER["expert"], ObjectSpec.from_dict(obj_dict), scene_seed,
                              rng, depth=depth, name=f"demo_{i}", dart_steps=dart_steps, scan=scan)
    success = bool(demo.success)
    write_shard(shard_path(_WORKER["out"], demo.name), demo, _WORKER["meta"], _WORKER["digest"],
                {"success": success})
    return i, success


def _ray_episode(job: tuple) -> tuple[int, bool]:
    """One episode as a Ray task (:func:`_worker_episode`), with this worker's scene and expert for the job's
    (config, expert): built by the first such task the worker runs and reused by the next ones, of this collection
    or another with the same scene (a task for another config or expert replaces them)."""
    (config_dict, expert, meta, out, key_digest), episode = job
    scene_key = digest({"config": config_dict, "expert": expert})
    if _WORKER.get("scene_key") != scene_key:
        _WORKER.pop("scene_key", None)
        old = _WORKER.pop("scene", None)
        if old is not None:
            old.close()
        _worker_init(config_dict, expert, meta, out, key_digest)
        _WORKER["scene_key"] = scene_key
    else:
        _WORKER.update(meta=meta, out=out, digest=key_digest)
    return _worker_episode(episode)


def _episodes(jobs: list[tuple], init_args: tuple, workers: int, ray_address: str | None = None,
              resources=None, desc: str = "collect", quiet: bool = False) -> Iterator[tuple[int, bool]]:
    """Run the jobs (each writes its shard) and yield (episode, success) as each one finishes (on Ray: all of them
    once the last one has, while :func:`spartn.distributed.map_jobs` draws its own bar over the episodes)."""
    if not jobs:
        return
    if ray_address is not None:
        from spartn.distributed import map_jobs

        # No fresh_process: a Ray worker keeps its scene across the episodes it runs, as a pool process does. The
        # ~10 MB-per-episode pybullet leak that made eval and DAgger jobs one per process is fixed (the table and
        # floor meshes load from OBJ files, docs/results.md), and scripts/rss_probe.py measured one process flat
        # over 2,002 episodes (docs/reliability.md); a fresh worker per episode would pay a worker start and a
        # scene build (a robosuite task's MuJoCo model) for every episode of a few seconds. No torch threads to
        # set (usable_threads): an episode runs no torch, and pybullet's TinyRenderer is single-threaded.
        yield from map_jobs(_ray_episode, [(init_args, job) for job in jobs], workers=workers,
                            ray_address=ray_address, desc=desc, quiet=quiet, resources=resources, device="cpu")
        return
    if workers <= 1 or len(jobs) <= 1:
        _worker_init(*init_args)
        try:
            for job in jobs:
                yield _worker_episode(job)
        finally:
            _WORKER.pop("scene").close()
        return
    import multiprocessing as mp

    pool = ProcessPoolExecutor(min(workers, len(jobs)), mp_context=mp.get_context("spawn"),
                               initializer=_worker_init, initargs=(*init_args, True))
    try:
        with workers_stopped_on_sigterm():  # SIGTERM: stop the workers now, a cold episode can take minutes
            for fut in as_completed([pool.submit(_worker_episode, job) for job in jobs]):
                yield fut.result()
    finally:
        # On an error or Ctrl-C, start no new episode; those running finish and keep their shards.
        pool.shutdown(wait=True, cancel_futures=True)


def collection_digest(objs: list[ObjectSpec], seed: int, dart: bool, depth: bool, config: dict,
                      expert: str, robosuite: bool = False, dart_steps: tuple[int, int] = DART_STEPS,
                      scan: int = 0) -> str:
    """Identity of a collection's episodes: everything that fixes episode ``i`` except ``i`` (so a run with
    more ``--episodes`` reuses the first ones), the object files' sizes and mtimes, the code version and the
    simulator's sources (:func:`code_fingerprint`: before it was here, a finished file or shard made by other
    simulator code was reused, whatever the runner's own key said)."""
    files = []
    for o in objs:
        try:
            st = os.stat(o.path)
            files.append([st.st_size, st.st_mtime_ns])
        except OSError:
            files.append(None)
    key = {"objects": [o.to_dict() for o in objs], "files": files, "seed": int(seed), "dart": bool(dart),
           "depth": bool(depth), "config": config, "expert": expert, "spartn_version": SPARTN_VERSION,
           "sim_code": code_fingerprint(robosuite)}
    if dart and tuple(dart_steps) != DART_STEPS:  # the default window keys as before the option existed
        key["dart_steps"] = list(dart_steps)
    if scan:  # likewise: collections without a scan key as before
        key["scan"] = int(scan)
    return digest(key)


def check_settings(config, expert: str, depth: bool, scan: int = 0) -> None:
    """Raise ``ValueError`` (``"expert …"``, ``"depth: …"``, ``"scan: …"``: the option it names first) when
    ``expert``, ``depth`` or ``scan`` do not fit the simulator of the scene ``config``."""
    from spartn.sim.expert import EXPERTS
    from spartn.sim.scan import check_scan_size

    robosuite = is_robosuite(config)
    if robosuite and expert not in ("deadline", ROBOSUITE_EXPERT):
        raise ValueError(f"expert {expert!r}: a robosuite task has one expert, {ROBOSUITE_EXPERT}")
    if not robosuite and expert not in EXPERTS:
        raise ValueError(f"expert {expert!r}: choose one of {', '.join(EXPERTS)}")
    if robosuite and depth:
        raise ValueError("depth: robosuite collections store RGB only")
    if robosuite and scan:
        raise ValueError("scan: robosuite collections have no pre-demo scan")
    check_scan_size(scan)


def collect(objects, episodes: int, seed: int, out, dart: bool = False, workers: int = 1, image_size: int = 96,
            depth: bool = False, quiet: bool = False, config=None, expert: str = "deadline",
            keep_shards: bool = False, close: str = "policy", dart_steps: tuple[int, int] | None = None,
            scan: int = 0, ray_address: str | None = None, resources=None) -> Path:
    """Collect ``episodes`` expert demonstrations into a DESIGN §3 file at ``out`` (atomic write), resumably.

    Every episode is written to ``<out>.parts/demo_<i>.hdf5`` when it ends; a run with the same settings reuses
    the finished ones (a killed run resumes per episode), then merges them into ``out`` and removes the folder.

    Args:
        objects: an ``--objects`` spec (``"train"``, paths, …) or a list of :class:`ObjectSpec`.
        episodes: number of demos (failed ones kept, flagged ``success = False``).
        seed: collection seed; demo ``i`` depends only on (seed, i).
        dart: inject DART noise at steps ``dart_steps`` (the labels stay the expert's).
        workers: processes (each owns one scene), or on Ray the expected concurrency; the output does not depend
            on it.
        image_size: square image side (pixels).
        depth: also store ``obs/robot0_eye_in_hand_depth`` (PyBullet only).
        config: a :class:`spartn.sim.scene.SceneConfig` or :class:`spartn.envs.robosuite.RobosuiteConfig`
            (overrides ``image_size``); by default the one ``objects`` need (:mod:`spartn.sim.benchmarks`).
        expert: ``"deadline"`` (GA-DDPG's 20-step planner, the default) or ``"capped"`` (the earlier expert);
            see :mod:`spartn.sim.expert`. A robosuite task has one expert, its scripted one
            (``"robosuite-scripted"``; the default name stands for it too).
        keep_shards: keep ``<out>.parts/`` after the merge (by default it is removed).
        close: who closes the gripper, ``"policy"`` or ``"env"`` (:attr:`SceneConfig.close`; without ``config``).
        dart_steps: DART's inclusive step window ``(first, last)``; None: :data:`DART_STEPS` (5–13, GA-DDPG's).
            A robosuite Lift demo closes at about step 7, so its noise belongs earlier.
        scan: pre-demo scan views per demo (paper §5.1, :mod:`spartn.sim.scan`; 0 = none, at most
            :data:`spartn.sim.scan.MAX_SCAN`), stored as the demo's ``scan`` group: no actions, no samples.
        ray_address: None (the local pool), ``"local"`` or a cluster address: one Ray task per episode, each asking
            for ``resources`` (:class:`spartn.distributed.Resources`, default 1 CPU; never a GPU). The tasks write
            the shards, so on a cluster ``out`` must be on a filesystem every node shares, at the same path.
    Returns:
        the output path.
    """
    if episodes <= 0:
        raise ValueError(f"episodes must be positive, got {episodes}")
    objs = objects if (isinstance(objects, list) and objects and isinstance(objects[0], ObjectSpec)) \
        else resolve_objects(objects)
    cfg = config or scene_config(objs, image_size, image_size, close)
    robosuite = is_robosuite(cfg)
    check_settings(cfg, expert, depth, scan)
    expert = expert_name(cfg, expert)
    window = DART_STEPS if dart_steps is None else (int(dart_steps[0]), int(dart_steps[1]))
    if not 0 <= window[0] <= window[1]:
        raise ValueError(f"dart_steps: need 0 <= first <= last, got {tuple(dart_steps)}")
    probe = make_scene(cfg)
    camera, mask = probe.camera_info(), probe.gripper_mask()
    env_args = probe.env_args() if robosuite else \
        {"env_name": "spartn-sim-grasp", "type": "spartn.sim", "env_kwargs": cfg.to_dict()}
    probe.close()
    spec = objects if isinstance(objects, str) else [o.name for o in objs]
    meta = DatasetMeta(
        camera=camera,
        gripper_mask=mask,
        action_scale=np.asarray(cfg.action_scale, dtype=np.float64),
        env_args={**env_args, "objects": spec, "dart": dart, "seed": int(seed), "expert": expert,
                  **({"dart_steps": list(window)} if dart else {})},
        attrs={"collector": "expert", "expert": expert, "dart": bool(dart), "seed": int(seed),
               **({"scan": int(scan)} if scan else {})},
    )
    out = Path(out)
    from spartn.distributed import check_shared_folder

    check_shared_folder(out.parent, ray_address)  # the tasks write the shards beside the output (no-op off a cluster)
    key = collection_digest(objs, seed, dart, depth, cfg.to_dict(), expert, robosuite, window, scan)
    meta.attrs["collection_hash"] = key
    if _already_collected(out, key, episodes):  # the same command again after it completed: nothing to do
        if not keep_shards:
            remove_shards(out)
        return out
    chosen = episode_objects(objs, episodes, seed)
    prepare_shards(out)
    finished = {i: done_shard_stats(shard_path(out, f"demo_{i}"), key) for i in range(episodes)}
    successes = sum(bool(s["success"]) for s in finished.values() if s is not None)
    jobs = [(i, chosen[i].to_dict(), int(seed), bool(dart), bool(depth), window, int(scan))
            for i, s in finished.items() if s is None]
    # A Ray task (on any node) writes its shard at the absolute path; the local pool keeps the path as given.
    where = str(out) if ray_address is None else os.path.abspath(out)
    with progress_bar(quiet) as bar:
        task = bar.add_task(f"collect ({successes} ok)", total=episodes, completed=episodes - len(jobs))
        for _, success in _episodes(jobs, (cfg.to_dict(), expert, meta, where, key), workers, ray_address,
                                    resources, "collect (DART)" if dart else "collect", quiet):
            successes += int(success)
            bar.update(task, advance=1, description=f"collect ({successes} ok)")
    if ray_address is not None and (missing := [i for i in range(episodes)
                                                 if not shard_path(out, f"demo_{i}").exists()]):
        # A task on a node that does not share the output folder wrote its shard there, not here.
        raise RuntimeError(f"collect: {len(missing)} episode(s) ran on Ray but their shards are not in "
                           f"{shard_dir(out)}: with --ray ADDRESS the output must be on a filesystem every node "
                           "shares, at the same path")
    merge_shards(out, [shard_path(out, f"demo_{i}") for i in range(episodes)], meta, valid_fraction=0.1)
    if not keep_shards:
        remove_shards(out)
    return out


def _already_collected(out: Path, key: str, episodes: int) -> bool:
    """``out`` is the finished collection of these settings and episode count (its ``collection_hash``)."""
    import h5py

    if not out.exists():
        return False
    try:
        with h5py.File(out, "r") as f:
            return f["data"].attrs.get("collection_hash") == key and len(f["data"]) == episodes
    except (OSError, KeyError):
        return False
