"""Closed-loop evaluation (paper §4, Table 1): roll a policy π(a | I, T_world_ee) out in the bundled benchmark.

The output of Algorithm 1 (a trained policy) is judged here. Every trial's scene seed is derived from
(seed, object name, trial index) only, so every method is scored on the very same scenes. Also the DAgger
primitive :func:`rollout_episode`, which can relabel every visited state with the expert.

A *policy* is any object with ``act(image uint8 (H, W, 3), T_world_ee (4, 4)) -> (7,)`` normalised action
(DESIGN §2) and optionally ``reset()``; if ``act`` takes a ``step`` argument it gets the step index within the
episode (0 at reset), which a policy with the remaining-time input needs. ``"expert"`` and ``"random"`` are
built in; any other string is a checkpoint path loaded with ``spartn.policy.Policy.load``.
"""

from __future__ import annotations

import inspect
import json
import shutil
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from spartn.atomic import atomic_path, exit_on_sigterm, sweep_stale, workers_stopped_on_sigterm, write_text
from spartn.data.shards import digest, file_digest
from spartn.sim.benchmarks import make_scene, reset_scene, scene_config, scene_object_name
from spartn.sim.objects import ObjectSpec, resolve_objects


@dataclass
class EpisodeRecord:
    """One closed-loop episode over N steps: what the policy saw and did, and (optionally) the expert's labels.

    ``images`` (N, H, W, 3) uint8, ``T_world_ee`` (N, 4, 4), ``actions`` (N, 7) the policy's normalised
    actions, ``expert_actions`` (N, 7) or None (NaN rows at steps the expert was not asked, see
    :func:`rollout_episode`'s ``label_steps``), ``gripper_qpos`` (N, 2).
    """

    images: np.ndarray
    T_world_ee: np.ndarray
    actions: np.ndarray
    expert_actions: np.ndarray | None
    gripper_qpos: np.ndarray
    success: bool
    steps: int
    object: str | None = None
    seed: int | None = None
    scene: dict = field(default_factory=dict)


class RandomPolicy:
    """Uniform random normalised actions in [−1, 1]⁷ (the benchmark's lower bound)."""

    def __init__(self, seed: int = 0):
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(self.seed if seed is None else seed)

    def act(self, image: np.ndarray, T_world_ee: np.ndarray, step: int | None = None) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 7)


class ExpertPolicy:
    """The scripted expert as a policy; it reads the simulator state, so it is bound to the scene it acts in (and
    is that scene's simulator's expert, :func:`spartn.sim.benchmarks.make_expert`)."""

    def __init__(self):
        self.expert = None
        self.scene = None

    def bind_scene(self, scene) -> None:
        from spartn.sim.benchmarks import make_expert

        if self.scene is not scene:
            self.scene, self.expert = scene, make_expert(scene.config)

    def reset(self, seed: int | None = None) -> None:
        if self.expert is not None:
            self.expert.reset()

    def act(self, image: np.ndarray, T_world_ee: np.ndarray, step: int | None = None) -> np.ndarray:
        if self.scene is None:
            raise RuntimeError("ExpertPolicy.act needs bind_scene(scene) first")
        return self.expert.act(self.scene)


def make_policy(policy, threads: int | None = 1):
    """``"expert"`` / ``"random"`` / a checkpoint path → a policy object; objects pass through unchanged.
    ``threads``: torch threads a loaded checkpoint sets (:meth:`spartn.policy.Policy.load`; None leaves them)."""
    if not isinstance(policy, str | Path):
        return policy
    if str(policy) == "expert":
        return ExpertPolicy()
    if str(policy) == "random":
        return RandomPolicy()
    path = Path(policy)
    if not path.exists():
        raise FileNotFoundError(2, "no such policy checkpoint", str(path))
    from spartn.policy import Policy  # lazy: the policy stage comes after sim/eval in Algorithm 1

    return Policy.load(str(path), threads=threads)


def _reset_policy(policy, seed: int) -> None:
    reset = getattr(policy, "reset", None)
    if reset is None:
        return
    try:
        reset(seed=seed)
    except TypeError:
        reset()


def _takes_step(policy) -> bool:
    """Whether ``policy.act`` accepts ``step=`` (policies written before the time input do not)."""
    try:
        params = inspect.signature(policy.act).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == "step" or p.kind is inspect.Parameter.VAR_KEYWORD for p in params)


def rollout_episode(scene, policy, max_steps: int = 40, expert=None, record_images: bool = True,
                    label_steps: tuple[int, int] | None = None) -> EpisodeRecord:
    """Run ``policy`` from the scene's current (freshly reset) state until it grasps or ``max_steps`` pass.

    Args:
        scene: a reset scene (:class:`spartn.sim.scene.GraspScene`, or robosuite's, :mod:`spartn.sim.benchmarks`).
        policy: ``act(image, T_world_ee[, step=t]) -> (7,)``; bound to the scene first if it has ``bind_scene``.
            ``step`` is the number of actions taken so far in this episode.
        max_steps: episode cap (DESIGN §5: 40, twice the expert's ~20).
        expert: optional :class:`spartn.sim.expert.Expert`; its action at every visited state is recorded
            in ``expert_actions`` (DAgger's relabelling).
        record_images: keep the images (False saves memory in plain evaluation).
        label_steps: ``(first, stop)``: ask the expert only at steps ``first <= t < stop`` (its other rows of
            ``expert_actions`` are NaN); None asks it at every step.
    Returns:
        :class:`EpisodeRecord`.
    """
    if hasattr(policy, "bind_scene"):
        policy.bind_scene(scene)
    if expert is not None:
        expert.reset()
    H, W = scene.config.height, scene.config.width
    images, poses, actions, labels, qpos = [], [], [], [], []
    done = False
    takes_step = _takes_step(policy)
    while not done and len(actions) < max_steps:
        image, T_world_ee = scene.observe()
        t = len(actions)
        if expert is not None:
            asked = label_steps is None or label_steps[0] <= t < label_steps[1]
            labels.append(expert.act(scene) if asked else np.full(7, np.nan))
        raw = policy.act(image, T_world_ee, step=t) if takes_step else policy.act(image, T_world_ee)
        action = np.asarray(raw, dtype=np.float64).reshape(7)
        if record_images:
            images.append(image)
        poses.append(T_world_ee)
        actions.append(action)
        qpos.append(scene.gripper_qpos())
        done = scene.step(action)
    n = len(actions)
    return EpisodeRecord(
        images=np.stack(images) if images else np.zeros((0, H, W, 3), np.uint8),
        T_world_ee=np.stack(poses) if poses else np.zeros((0, 4, 4)),
        actions=np.stack(actions) if actions else np.zeros((0, 7)),
        expert_actions=np.stack(labels) if expert is not None and labels else None,
        gripper_qpos=np.stack(qpos) if qpos else np.zeros((0, 2)),
        success=bool(scene.success),
        steps=n,
        object=scene_object_name(scene),
        seed=scene.seed,
        scene=scene.scene_attrs(),
    )


def first_close(actions: np.ndarray) -> int | None:
    """The first step whose action asks to close (g > 0) in an episode's (N, 7) actions, or None: a failure that
    never asked is "lost" (or hesitant), one that did closed in the wrong place (the report's Diagnostics)."""
    closes = np.flatnonzero(np.asarray(actions).reshape(-1, 7)[:, 6] > 0)
    return int(closes[0]) if len(closes) else None


def trial_seed(seed: int, object_name: str, trial: int) -> int:
    """The scene seed of one trial: a function of (seed, object name, trial) only, identical for every method."""
    return int(np.random.SeedSequence([int(seed), zlib.crc32(object_name.encode()), int(trial)]).generate_state(1)[0])


def write_video(path: Path, frames: np.ndarray, fps: int = 5, upscale: int = 3) -> Path:
    """(N, H, W, 3) uint8 → mp4 (nearest-neighbour upscaled so 96² frames are watchable)."""
    import imageio.v2 as imageio

    big = np.repeat(np.repeat(frames, upscale, axis=1), upscale, axis=2)
    with atomic_path(path, suffix=".mp4") as tmp, \
            imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=1, quality=8) as w:
        for f in big:
            w.append_data(f)
        for _ in range(fps):  # hold the last frame a second
            w.append_data(big[-1])
    return path


# ---------------------------------------------------------------------- evaluation jobs
_WORKER: dict = {}


def _worker_init(policy_spec, config_dict: dict | None) -> None:
    exit_on_sigterm()  # a pool worker: SIGTERM unwinds it like Ctrl-C (a video being written is removed)
    _WORKER["scene"] = make_scene(config_dict)
    _WORKER["policy"] = make_policy(policy_spec)


def _run_trial(job: tuple) -> dict:
    obj_dict, t, scene_seed, video, max_steps = job
    scene, policy = _WORKER["scene"], _WORKER["policy"]
    reset_scene(scene, ObjectSpec.from_dict(obj_dict), scene_seed)
    _reset_policy(policy, scene_seed)
    rec = rollout_episode(scene, policy, max_steps=max_steps, record_images=video)
    out = {"object": obj_dict["name"], "trial": t, "seed": scene_seed, "success": rec.success, "steps": rec.steps,
           "first_close": first_close(rec.actions)}
    if video:
        frames = list(rec.images)
        final, _ = scene.observe()
        frames.append(final)
        out["frames"] = np.stack(frames)
    return out


#: A pooled evaluation worker is replaced after this many episodes, and an in-process evaluation builds a fresh
#: scene (PyBullet client) as often. Resets once grew a client by ~0.1 MB each; scripts/rss_probe.py now measures
#: one process flat over 2,002 episodes (docs/reliability.md), so this only bounds what a future leak could cost.
RECYCLE_EPISODES = 250


def trials_dir(out_dir) -> Path:
    """``out_dir/trials.parts``: one finished trial per file while an evaluation runs (its resume point)."""
    return Path(out_dir) / "trials.parts"


def _policy_identity(policy) -> str | None:
    """What a trial's result depends on besides its scene: a checkpoint's sha256, a built-in's name, or None for a
    policy object (whose trials are then not resumable)."""
    if str(policy) in ("expert", "random"):
        return str(policy)
    if isinstance(policy, str | Path):
        return file_digest(policy)
    return None


def _trial_file(out_dir, job: tuple) -> Path:
    return trials_dir(out_dir) / f"{job[0]['name']}__{job[1]}.json"


def _load_done_trial(path: Path, key: str) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data.get("record") if data.get("key") == key else None


def _finish_trial(out_dir, job: tuple, record: dict, key: str | None) -> dict:
    """Write a finished trial's video (if it has frames) and its resume file; returns the record without frames."""
    frames = record.pop("frames", None)
    if frames is not None:
        name = f"{record['object']}_trial{record['trial']}_{'ok' if record['success'] else 'fail'}.mp4"
        record["video"] = str(write_video(Path(out_dir) / "videos" / name, frames))
    if key is not None:
        write_text(_trial_file(out_dir, job), json.dumps({"key": key, "record": record}))
    return record


def evaluate(policy, objects, trials: int, seed: int, out_dir, videos: int = 0, workers: int = 1,
             quiet: bool = False, config=None, max_steps: int | None = None, keep_trials: bool = False,
             close: str = "policy") -> dict:
    """Evaluate ``policy`` on ``trials`` trials per object; write ``out_dir/results.json`` (+ videos).

    Resumes per trial: each finished trial is kept in ``out_dir/trials.parts/`` (tagged with the policy's
    checkpoint digest, the trial's scene seed, the episode cap and the scene config), a rerun after a kill skips
    those, and the folder is removed once ``results.json`` is written (``keep_trials`` keeps it). The results are
    the same whether a run was interrupted or not: every trial depends on its scene seed only.

    Args:
        policy: ``"expert"``, ``"random"``, a checkpoint path, or a policy object (workers must be 1 then,
            unless it pickles).
        objects: an ``--objects`` spec or a list of :class:`ObjectSpec`.
        trials: trials per object.
        seed: evaluation seed; trial scene seeds come from (seed, object, trial).
        out_dir: output folder (``results.json``, ``videos/*.mp4``).
        videos: number of rollouts (the first ``videos`` trials in order) saved as mp4.
        workers: processes.
        config: :class:`spartn.sim.scene.SceneConfig` or :class:`spartn.envs.robosuite.RobosuiteConfig` (default:
            the one ``objects`` need, :mod:`spartn.sim.benchmarks`, at the image size a checkpoint was trained on).
        keep_trials: keep ``trials.parts/`` after success.
        close: who closes the gripper, ``"policy"`` or ``"env"`` (:attr:`SceneConfig.close`; without ``config``).
    Returns:
        the results dict: ``success_rate`` (0–1), ``stderr``, ``per_object`` {name: rate},
        ``trials`` [{object, trial, seed, success, steps}], ``policy``, ``objects``, ``seed``, ``n_trials``,
        ``max_steps`` (the episode cap the trials ran under).
    """
    from spartn.progress import progress_bar

    if trials <= 0:
        raise ValueError(f"trials must be positive, got {trials}")
    objs = objects if (isinstance(objects, list) and objects and isinstance(objects[0], ObjectSpec)) \
        else resolve_objects(objects)
    policy_spec = policy if isinstance(policy, str | Path) else None
    pooled = workers > 1 and policy_spec is not None
    # Load the policy here even when workers will load their own: a missing or unreadable checkpoint then
    # fails as one error before any output exists (inside a pool's initializer it was a BrokenProcessPool).
    resolved = make_policy(policy, threads=None if pooled else 1)
    size = getattr(resolved, "image_size", None)  # the wrist camera renders at the size the policy was trained on
    height, width = (96, 96) if size is None else (int(size[0]), int(size[1]))
    cfg = config or scene_config(objs, height, width, close)
    steps_cap = int(max_steps or cfg.max_steps)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    for obj in objs:
        for t in range(trials):
            jobs.append((obj.to_dict(), t, trial_seed(seed, obj.name, t), len(jobs) < videos, steps_cap))
    identity = _policy_identity(policy_spec if policy_spec is not None else policy)

    def trial_key(job: tuple) -> str | None:
        if identity is None:
            return None
        return digest({"policy": identity, "object": job[0], "trial": job[1], "scene_seed": job[2],
                       "video": job[3], "max_steps": job[4], "config": cfg.to_dict()})

    results: dict[int, dict] = {}
    if identity is not None:
        trials_dir(out_dir).mkdir(exist_ok=True)
        sweep_stale(folder=trials_dir(out_dir))
        for i, job in enumerate(jobs):
            done = _load_done_trial(_trial_file(out_dir, job), trial_key(job))
            if done is not None and (not job[3] or Path(done.get("video", "")).exists()):
                results[i] = done
    todo = [i for i in range(len(jobs)) if i not in results]
    with progress_bar(quiet) as bar:
        task = bar.add_task("eval", total=len(jobs), completed=len(results))
        if todo and not pooled:
            _WORKER["scene"] = make_scene(cfg)
            _WORKER["policy"] = resolved
            try:
                for n, i in enumerate(todo):
                    if n and n % RECYCLE_EPISODES == 0:  # as a pooled worker is replaced: a fresh physics client
                        _WORKER["scene"].close()
                        _WORKER["scene"] = make_scene(cfg)
                    results[i] = _finish_trial(out_dir, jobs[i], _run_trial(jobs[i]), trial_key(jobs[i]))
                    bar.update(task, advance=1)
            finally:
                _WORKER.pop("scene").close()
                _WORKER.pop("policy", None)
        elif todo:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_worker_init,
                                     initargs=(str(policy_spec), cfg.to_dict()),
                                     max_tasks_per_child=RECYCLE_EPISODES) as pool, workers_stopped_on_sigterm():
                for i, r in zip(todo, pool.map(_run_trial, [jobs[i] for i in todo], chunksize=1), strict=True):
                    results[i] = _finish_trial(out_dir, jobs[i], r, trial_key(jobs[i]))
                    bar.update(task, advance=1)
    ordered = [results[i] for i in range(len(jobs))]
    video_paths = [r.pop("video") for r in ordered if "video" in r]
    summary = summarize(ordered)
    summary.update({
        "policy": str(policy_spec) if policy_spec is not None else type(policy).__name__,
        "objects": objects if isinstance(objects, str) else [o.name for o in objs],
        "seed": int(seed),
        "n_trials": trials,
        "max_steps": steps_cap,  # a failed trial with this many steps ran out of time (the report counts them)
        "videos": video_paths,
    })
    write_text(out_dir / "results.json", json.dumps(summary, indent=2))
    if not keep_trials:
        shutil.rmtree(trials_dir(out_dir), ignore_errors=True)
    return summary


def summarize(trials: list[dict]) -> dict:
    """Success statistics of trial records: overall rate, its standard error, and the per-object rates."""
    success = np.array([bool(t["success"]) for t in trials], dtype=float)
    per_object: dict[str, list[float]] = {}
    for t in trials:
        per_object.setdefault(t["object"], []).append(float(t["success"]))
    n = len(success)
    rate = float(success.mean()) if n else 0.0
    return {
        "success_rate": rate,
        "stderr": float(np.sqrt(rate * (1 - rate) / n)) if n else 0.0,
        "per_object": {k: float(np.mean(v)) for k, v in per_object.items()},
        "trials": [{k: t[k] for k in ("object", "trial", "seed", "success", "steps", "first_close") if k in t}
                   for t in trials],
    }


def results_table(results: dict, title: str = "evaluation"):
    """A rich table: one row per object plus the total."""
    from rich.table import Table

    table = Table(title=title)
    table.add_column("object")
    table.add_column("success", justify="right")
    counts: dict[str, int] = {}
    for t in results["trials"]:
        counts[t["object"]] = counts.get(t["object"], 0) + 1
    for name, rate in results["per_object"].items():
        table.add_row(name, f"{100 * rate:.0f}% of {counts.get(name, 0)}")
    table.add_row("[bold]all", f"[bold]{100 * results['success_rate']:.1f}% ± {100 * results['stderr']:.1f}")
    return table
