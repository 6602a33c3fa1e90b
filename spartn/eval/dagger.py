"""DAgger, the paper's online baseline (Table 1): an interactive alternative to Algorithm 1's offline D̃.

Round 0 trains BC on the expert demos D (Alg. 1 line 19 with D̃ = ∅). Each later round rolls the current
policy out in the benchmark, asks the expert to re-plan from the visited states (the relabel), adds those
(state, expert action) pairs to the aggregate D_dagger, and retrains BC on D ∪ D_dagger from scratch
(Ross et al. 2011, with β = 0: the policy alone drives after round 0), or with ``warm_start`` fine-tunes the
previous round's policy on it, as GA-DDPG's online training keeps one network.

Which states are relabelled (``DaggerConfig.label_steps``): GA-DDPG (``core/train_online.py``, ``get_flags``)
relabels only steps ``5 < t < min(18, plan length − 8)``, i.e. t = 6–11 of its 20-step plans, each with p = 0.5,
and its BC loss sees no other rollout state. The default, ``label_steps=(6, 12)``, is that window (every state in
it, no coin). ``None`` relabels every visited state up to the 40-step cap, the rule before 2026-12-18: most states of
a failing rollout then lie past the expert's deadline, where its label is the one-step lunge to the grasp. Each
relabelled sample keeps its rollout step in ``rollout_step`` (the remaining-time input's index,
:func:`spartn.policy.data.demo_steps`). Layout of ``out/``::

    round_0/checkpoint.pt            BC on D
    round_<r>/dagger.hdf5            the aggregate D_dagger after r rounds (DESIGN §3 file)
    round_<r>/checkpoint.pt          BC on D ∪ D_dagger
    checkpoint.pt                    a copy of the last round's policy
    summary.json                     per-round rollout success and sample counts
    progress.json                    the rounds finished so far (a rerun after a kill resumes after them)
"""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from spartn.atomic import atomic_path, write_text
from spartn.data import DatasetMeta, Demo, read_meta, write_demos
from spartn.geometry import clip_action


@dataclass
class DaggerConfig:
    """One DAgger run: the BC recipe (as :class:`spartn.policy.TrainConfig`) plus the rollout schedule."""

    data: str | Path
    out: str | Path = "runs/dagger"
    objects: str | list[str] = "train"
    rounds: int = 2
    episodes_per_round: int = 10
    steps: int = 2000
    encoder: str = "conv"
    loss: str = "mse"
    batch: int = 64
    lr: float = 5e-4
    ema: float = 0.0
    lr_schedule: str = "constant"
    grad_clip: float = 1.0
    keep: str = "last-stable"
    seed: int = 0
    #: rollout cap; None: the scene's own (40 on the bundled benchmark, DESIGN §5; robosuite's per task).
    max_steps: int | None = None
    #: ``(first, stop)``: relabel only the rollout steps ``first <= t < stop``; the default is GA-DDPG's window (module
    #: docstring); None relabels every visited state (the rule before 2026-12-18).
    label_steps: tuple[int, int] | None = (6, 12)
    #: the remaining-time input of every policy this run trains (:class:`spartn.policy.TrainConfig`).
    time_input: bool = False
    horizon: int = 20
    #: the expert that relabels the visited states (:data:`spartn.sim.expert.EXPERTS`); None: the one that collected
    #: ``data`` (its ``expert`` attribute), else ``"deadline"``.
    expert: str | None = None
    #: start from this BC checkpoint instead of training round 0.
    init_policy: str | Path | None = None
    #: each round's retraining starts from the previous round's policy (fine-tuning on D ∪ D_dagger) instead of a
    #: random initialisation: GA-DDPG trains one network online as the aggregate grows, and the DAgger policy of a
    #: seed stays the descendant of that seed's BC policy. False: Ross et al.'s retraining from scratch.
    warm_start: bool = False
    #: pretrained ResNet-18 weights for every (re)training (``TrainConfig.weights``); None: from scratch.
    weights: str | Path | None = None
    #: torch device of every (re)training (:class:`spartn.policy.TrainConfig`); rollouts run the policy on the CPU,
    #: one frame a step beside the simulator.
    device: str | None = None
    #: torch threads while training (as TrainConfig's).
    threads: int | None = 1
    quiet: bool = False

    def __post_init__(self) -> None:
        if self.label_steps is not None:
            first, stop = (int(v) for v in self.label_steps)
            if not 0 <= first < stop:
                raise ValueError(f"label_steps: need 0 <= first < stop, got {tuple(self.label_steps)}")
            self.label_steps = (first, stop)
        if self.rounds < 0 or self.episodes_per_round < 1:
            raise ValueError(f"need rounds >= 0 and episodes_per_round >= 1, got {self.rounds} and "
                             f"{self.episodes_per_round}")
        self.train_config(Path(self.out))  # the recipe fails here (bad keep, lr, ...), not after the first rollouts

    def train_config(self, out: Path, extra: str | Path | None = None, init: str | Path | None = None):
        """The :class:`spartn.policy.TrainConfig` of one (re)training into ``out`` (with ``extra``: D_dagger; with
        ``init``: starting from that checkpoint's weights)."""
        from spartn.policy import TrainConfig

        return TrainConfig(data=self.data, out=out, encoder=self.encoder, loss=self.loss, steps=self.steps,
                           batch=self.batch, lr=self.lr, ema=self.ema, lr_schedule=self.lr_schedule,
                           grad_clip=self.grad_clip, keep=self.keep, seed=self.seed, quiet=self.quiet, extra=extra,
                           ckpt_every=max(self.steps, 1), time_input=self.time_input, horizon=self.horizon,
                           device=self.device, threads=self.threads, init=init, weights=self.weights)

    def to_dict(self) -> dict:
        d = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(self).items()}
        if d["label_steps"] is None:  # runs made before the window existed keep their resume identity
            del d["label_steps"]
        else:
            d["label_steps"] = list(d["label_steps"])
        if not d["warm_start"]:  # neither do runs made before the warm start existed
            del d["warm_start"]
        if d["weights"] is None:  # nor runs made before pretrained weights could be passed
            del d["weights"]
        return d


def episode_plan(seed: int, round_index: int, n: int, n_objects: int) -> tuple[np.ndarray, np.ndarray]:
    """One round's rollouts from ``default_rng([seed, round])``: ((n,) object indices, (n,) scene seeds).

    Objects are drawn uniformly from the whole set (not its first n), scene seeds differ per round.
    """
    rng = np.random.default_rng([int(seed), int(round_index), 0xDA66E2])
    return rng.integers(0, n_objects, size=n), rng.integers(0, 2**31 - 1, size=n)


def relabelled_demo(record, name: str, object_name: str | None = None) -> Demo | None:
    """An :class:`EpisodeRecord` → a :class:`Demo` of the states the policy visited and the expert's labels.

    Each relabelled state (image, T_world_ee; the rows of ``expert_actions`` that are not NaN) is paired with the
    expert's re-planned action from that state, clipped to [−1, 1]. Returns None for an episode with no labelled
    state. ``extras["rollout_step"]`` is each sample's step in the rollout, the index the remaining-time input
    trains on (:func:`spartn.policy.data.demo_steps`).
    """
    if record.expert_actions is None:
        return None
    labels = np.asarray(record.expert_actions, dtype=np.float64)
    n = min(len(labels), len(record.images))
    steps = np.flatnonzero(np.isfinite(labels[:n]).all(axis=1))
    if len(steps) == 0:
        return None
    actions, _ = clip_action(labels[steps])
    return Demo(
        name=name,
        images=np.asarray(record.images, dtype=np.uint8)[steps],
        T_world_ee=np.asarray(record.T_world_ee, dtype=np.float64)[steps],
        actions=actions,
        object=object_name,
        success=bool(record.success),
        extras={"rollout_step": steps.astype(np.int64)},
        attrs={"dagger_policy_actions": np.asarray(record.actions, dtype=float)[steps].tolist()},
    )


def collect_relabels(policy, objects, seeds, scene_config=None, start_index: int = 0, max_steps: int = 40,
                     quiet: bool = True, expert: str = "deadline",
                     label_steps: tuple[int, int] | None = None) -> tuple[list[Demo], list[bool]]:
    """Roll ``policy`` out once per (object, seed) pair and relabel its visited states (those at steps in
    ``label_steps``, else all) with ``expert`` (a name in :data:`spartn.sim.expert.EXPERTS`).

    Returns (relabelled demos named ``demo_<start_index + i>``, per-episode success of the policy).
    """
    from spartn.eval.rollout import rollout_episode
    from spartn.progress import progress_bar
    from spartn.sim.benchmarks import make_expert, make_scene, reset_scene

    demos, success = [], []
    scene = make_scene(scene_config)
    try:
        with progress_bar(quiet) as bar:
            task = bar.add_task("dagger rollouts", total=len(seeds))
            for i, (obj, s) in enumerate(zip(objects, seeds, strict=True)):
                reset_scene(scene, obj, int(s))
                if hasattr(policy, "reset"):
                    policy.reset()
                record = rollout_episode(scene, policy, max_steps=max_steps,
                                         expert=make_expert(scene.config, expert, relabel=True),
                                         label_steps=label_steps)
                success.append(bool(record.success))
                demo = relabelled_demo(record, f"demo_{start_index + i}", obj.name)
                if demo is not None:
                    demo.attrs["scene"] = scene.scene_attrs()
                    demos.append(demo)
                bar.advance(task)
    finally:
        scene.close()
    return demos, success


def _finished_rounds(path: Path, identity: dict, last: int) -> tuple[list[dict], list[Demo]]:
    """(rounds 0..≤ ``last``, aggregate demos) that ``progress.json`` records for a run with these settings,
    else ([], []).

    Round r's rollouts depend only on (seed, r) and round r−1's policy, so resuming after the last finished round
    gives what an uninterrupted run gives. Rounds whose files are gone are dropped with everything after them.
    """
    from spartn.data import load_demos

    try:
        saved = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return [], []
    if saved.get("identity") != json.loads(json.dumps(identity)):
        return [], []
    rounds = []
    for r in saved.get("rounds", [])[: last + 1]:
        if not Path(r["checkpoint"]).exists() or ("aggregate" in r and not Path(r["aggregate"]).exists()):
            break
        rounds.append(r)
    aggregate = load_demos(rounds[-1]["aggregate"])[0] if rounds and "aggregate" in rounds[-1] else []
    return rounds, aggregate


def dagger(config: DaggerConfig) -> dict:
    """Run DAgger; returns the summary (also written to ``out/summary.json``) with the final checkpoint path."""
    from spartn.policy import Policy, train
    from spartn.sim.benchmarks import config_from_meta
    from spartn.sim.objects import resolve_objects

    cfg = config
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = read_meta(cfg.data)
    objects = resolve_objects(cfg.objects)
    scene_config = config_from_meta(meta)
    max_steps = int(cfg.max_steps or scene_config.max_steps)
    expert = cfg.expert or str(meta.attrs.get("expert", "deadline"))

    def bc(round_dir: Path, extra, init=None) -> Path:
        return train(cfg.train_config(round_dir, extra, init))

    # Resume after the rounds a killed run finished with the same settings (devices and verbosity aside).
    progress_path = out / "progress.json"
    identity = {k: v for k, v in cfg.to_dict().items() if k not in ("quiet", "device", "threads", "rounds")}
    identity["expert"] = expert
    identity["max_steps"] = max_steps  # resolved: the bundled benchmark's 40, as runs before the default was None
    rounds, aggregate = _finished_rounds(progress_path, identity, cfg.rounds)

    def save_progress() -> None:
        write_text(progress_path, json.dumps({"identity": identity, "rounds": rounds}, indent=2))

    if rounds:
        ckpt = Path(rounds[-1]["checkpoint"])
    elif cfg.init_policy is not None:
        ckpt = Path(cfg.init_policy)
        ckpt = ckpt / "checkpoint.pt" if ckpt.is_dir() else ckpt
    else:
        ckpt = bc(out / "round_0", None)
    if not rounds:
        rounds.append({"round": 0, "checkpoint": str(ckpt), "dagger_samples": 0, "rollout_success": None})
        save_progress()
    for r in range(len(rounds), cfg.rounds + 1):
        policy = Policy.load(ckpt)
        picks, seeds = episode_plan(cfg.seed, r, cfg.episodes_per_round, len(objects))
        demos, success = collect_relabels(policy, [objects[i] for i in picks], seeds, scene_config,
                                          start_index=len(aggregate),
                                          max_steps=max_steps, quiet=cfg.quiet, expert=expert,
                                          label_steps=cfg.label_steps)
        aggregate += demos
        round_dir = out / f"round_{r}"
        round_dir.mkdir(parents=True, exist_ok=True)
        dmeta = DatasetMeta(camera=meta.camera, gripper_mask=meta.gripper_mask, action_scale=meta.action_scale,
                            env_args=meta.env_args, attrs={"dagger_round": r, "dagger_seed": cfg.seed,
                                                           "source": str(cfg.data),
                                                           "expert": expert})
        # Every aggregated demo trains (D's own /mask/valid stays the validation split).
        agg_path = write_demos(round_dir / "dagger.hdf5", aggregate, dmeta, valid_fraction=0.0)
        ckpt = bc(round_dir, agg_path, ckpt if cfg.warm_start else None)
        rounds.append({"round": r, "checkpoint": str(ckpt), "dagger_samples": int(sum(len(d) for d in aggregate)),
                       "rollout_success": float(np.mean(success)) if success else None,
                       "episodes": len(success), "aggregate": str(agg_path)})
        save_progress()
    final = out / "checkpoint.pt"
    with atomic_path(final) as tmp:
        shutil.copyfile(ckpt, tmp)
    summary = {"config": cfg.to_dict(), "rounds": rounds, "checkpoint": str(final)}
    write_text(out / "summary.json", json.dumps(summary, indent=2))
    return summary
