"""The experiment runner: Algorithm 1 end to end on the bundled benchmark, cached and resumable.

Stages (each a folder under ``--out`` with a ``done.json`` holding the hash of the settings it was made with, so a
re-run skips finished work and a killed run resumes; ``force=("train",)`` redoes a stage):

    collect  → demos.hdf5 (expert) and dart.hdf5 (DART)                      spartn.sim.collect
    nerf     → nerfs/demo_<i>.field, one radiance field per demo               spartn.nerf.fit_many
    augment  → aug_<synth>.hdf5 for nerf / homography / oracle                spartn.augment.augment
    train    → policies/<method>/seed_<s>/ (BC on original + augmented, 50/50) spartn.policy.train
    eval     → eval/<method>/seed_<s>/<set>/results.json (same scene seeds)   spartn.eval.rollout.evaluate
    report   → results.json, results.md (Tables 1 and 2), plots, timings      spartn.experiments.report
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

from spartn.atomic import write_text
from spartn.errors import SpartnInputError
from spartn.experiments.cache import file_digest, marked_checkpoint
from spartn.experiments.config import load_profile

STAGES = ("collect", "nerf", "augment", "train", "eval", "report")


@dataclass(frozen=True)
class Method:
    """A row of Table 1: which demonstrations, which augmented set, with or without image augmentation."""

    name: str
    data: str  # "demos" | "dart" | "dagger"
    synthesizer: str | None
    image_aug: bool
    input: str = "RGB"


_BASE = {
    "bc": ("demos", None),
    "ha": ("demos", "homography"),
    "dart": ("dart", None),
    "spartn": ("demos", "nerf"),
    "spartn-oracle": ("demos", "oracle"),
    "dagger": ("dagger", None),
}


def parse_method(name: str) -> Method:
    """``bc``, ``ha``, ``dart``, ``spartn``, ``spartn-oracle``, ``dagger``, each optionally ``-imgaug``."""
    base, image_aug = (name[: -len("-imgaug")], True) if name.endswith("-imgaug") else (name, False)
    if base not in _BASE:
        raise ValueError(f"unknown method {name!r}: use {', '.join(_BASE)} (optionally with -imgaug)")
    data, synth = _BASE[base]
    return Method(name, data, synth, image_aug)


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


class Cache:
    """``done.json`` markers keyed by a settings hash; ``force`` names stages to redo.

    Keys hold no absolute paths (run-folder paths are relative to the run, checkpoints are identified by
    content), and a marker names its checkpoint relative to its own folder, so a run folder that was moved or
    copied resumes from its caches. ``legacy`` keys are the format of older runs, accepted so that they stay
    cached where they are.
    """

    def __init__(self, root: Path, force=()):
        self.root, self.force = root, set(force)

    def done(self, stage: str, unit: Path, key, legacy=None) -> dict | None:
        marker = Path(unit) / "done.json"
        if stage in self.force or not marker.exists():
            return None
        info = json.loads(marker.read_text())
        ok = info.get("key") == _digest(key) or (legacy is not None and info.get("key") == _digest(legacy))
        return info if ok else None

    @staticmethod
    def mark(unit: Path, key, info: dict) -> dict:
        write_text(Path(unit) / "done.json", json.dumps({"key": _digest(key), **info}, indent=2, default=str))
        return info


def _augment_key(aug_cfg: dict, synth: str) -> dict:
    """The augment settings that decide ``synth``'s set, for cache keys. HA ignores the pivot (its ε always
    turns about the camera centre), and the default pivot is left out, so changing the pivot redoes only the
    sets it changes and runs made before the option existed keep their caches."""
    key = dict(aug_cfg)
    if synth == "homography" or key.get("pivot", "ee") == "ee":
        key.pop("pivot", None)
    if synth != "nerf":
        key.pop("renderer", None)  # only the NeRF synthesizer has a renderer to choose
    if synth != "homography" or key.get("ha_fill", "black") == "black":
        key.pop("ha_fill", None)  # only HA fills out-of-view pixels; the default keys like older runs
    if key.get("label", "paper") == "paper":  # the paper's rule keys like runs made before label rules existed
        key.pop("label", None)
        key.pop("label_k", None)
    return key


def _augment_unit_key(col: dict, nerf_cfg: dict, aug_cfg: dict, synth: str) -> dict:
    """Cache key of ``synth``'s augmented set: the demos it augments (collect), its own augment settings, and for
    the NeRF synthesizer the fields it renders with (the nerf settings). HA and the oracle never read a field."""
    key = {"collect": col, "augment": _augment_key(aug_cfg, synth), "synth": synth}
    if synth == "nerf":
        key["nerf"] = nerf_cfg
    return key


#: Stages whose Ray tasks a profile's ``[resources]`` table sizes (:class:`spartn.distributed.Resources`).
RESOURCE_STAGES = ("collect", "nerf", "augment", "train", "dagger", "eval", "report")


def _device(value, where: str) -> str:
    """A profile's device setting checked (``cpu``, ``cuda``, ``cuda:1``; ``auto``: CUDA if this driver sees one)."""
    import torch

    from spartn.nerf.field import resolve_device

    text = str(value)
    try:
        return str(resolve_device(text)) if text == "auto" else str(torch.device(text))
    except (RuntimeError, ValueError):
        raise ValueError(f"{where}={text!r}: not a torch device (cpu, cuda, cuda:1, auto)") from None


def _keyed(settings: dict, device: str) -> dict:
    """``settings`` for a cache key, with the device's kind when it is not the CPU: CPU and CUDA results differ in
    their last bits, and CPU keys stay what they were before devices were keyed (so existing caches stay valid)."""
    from spartn.nerf.train import device_kind

    kind = device_kind(device)
    return settings if kind == "cpu" else {**settings, "device": kind}


def stage_resources(config: dict) -> dict:
    """``{stage: Resources}`` from the profile's optional ``[resources]`` table (stages it leaves out: defaults)."""
    from spartn.distributed import Resources

    table = config.get("resources", {}) or {}
    unknown = set(table) - set(RESOURCE_STAGES)
    if unknown:
        raise ValueError(f"[resources]: unknown stage(s) {', '.join(sorted(unknown))} "
                         f"(have {', '.join(RESOURCE_STAGES)})")
    return {stage: Resources.from_dict(table.get(stage), f"resources.{stage}") for stage in RESOURCE_STAGES}


def _log(quiet: bool, msg: str) -> None:
    if not quiet:
        from rich.console import Console

        Console(stderr=True).print(f"[bold cyan]spartn experiment[/] {msg}")


#: Optional [train] keys of the training recipe, passed on only when a profile sets them (so runs made before they
#: existed keep their cache keys).
RECIPE_KEYS = ("ema", "lr_schedule")


def _recipe(tr: dict) -> dict:
    """The optional training settings a BC or DAgger job gets: the recipe keys the profile sets, the remaining-time
    input only when it is on (a profile with it off keys like a run made before it existed), and always the gradient
    clip and the weights kept (the profile's, else TrainConfig's defaults: policies trained before they existed were
    not clipped and kept their last weights, so their keys must not match)."""
    from spartn.policy.trainer import TrainConfig

    out = {k: tr[k] for k in RECIPE_KEYS if k in tr}
    out["grad_clip"] = float(tr.get("grad_clip", TrainConfig.grad_clip))
    out["keep"] = str(tr.get("keep", TrainConfig.keep))
    if tr.get("time_input"):
        out.update(time_input=True, horizon=int(tr.get("horizon", 20)))
    if tr.get("weights"):
        if tr.get("encoder", "conv") != "resnet18":
            raise SpartnInputError(f"train.weights is for train.encoder = \"resnet18\" (this profile's is "
                                   f"{tr.get('encoder', 'conv')!r}, which trains from scratch)")
        out["weights"] = pretrained_weights(tr["weights"])
    return out


def pretrained_weights(path) -> str:
    """``train.weights`` as the absolute path every job (a pool worker, a Ray task) opens; it must exist now, not
    fail in the first training an hour in. A policy's cache key also holds the file's digest
    (:func:`_weights_digest`), so other weights under the same name retrain."""
    p = Path(path).expanduser().resolve()
    if not p.is_file():
        raise SpartnInputError(f"train.weights {str(path)!r}: no such file ({p})")
    return str(p)


def _weights_digest(recipe: dict) -> dict:
    """``{"weights_sha256": ...}`` of a recipe with pretrained weights, else ``{}`` (keys of runs without them stay)."""
    return {"weights_sha256": file_digest(recipe["weights"])} if recipe.get("weights") else {}


def trials_per_object(ev: dict, n_objects: int) -> int:
    """Trials per object of one evaluation set: ``⌈episodes / n_objects⌉`` when the profile budgets ``episodes``
    per set (DESIGN §5: >= 100 per set per seed, whatever the set's size), else its ``trials``."""
    if "episodes" in ev:
        return max(1, math.ceil(int(ev["episodes"]) / max(1, n_objects)))
    return int(ev["trials"])


#: A policy folder's record of the key its unfinished training runs under (removed when ``done.json`` is written).
STARTED = "started.json"


def _train_job(job: dict) -> str:
    """Train one policy and mark its unit done at once, so a run killed mid-stage keeps every finished policy.

    A policy killed mid-training resumes from its last checkpoint (every ``ckpt_every`` steps), with the weights an
    uninterrupted run ends with, when ``started.json`` shows that checkpoint was made under the same key; one left
    by other settings is trained over from step 0."""
    from spartn.policy import TrainConfig, train
    from spartn.policy.trainer import CHECKPOINT_NAME

    job = dict(job)
    unit, key = Path(job.pop("_unit")), job.pop("_key")
    started = unit / STARTED
    try:
        same = json.loads(started.read_text()).get("key") == _digest(key)
    except (OSError, ValueError):
        same = False
    resume = same and (unit / CHECKPOINT_NAME).exists()
    write_text(started, json.dumps({"key": _digest(key)}))
    ckpt = str(train(TrainConfig(**job, resume=resume)))
    Cache.mark(unit, key, {"checkpoint": os.path.relpath(ckpt, unit)})
    started.unlink(missing_ok=True)
    return ckpt


def _dagger_job(job: dict) -> str:
    """One seed's DAgger run (rounds of rollouts, expert labels, retraining), marked done when it ends."""
    from spartn.eval.dagger import DaggerConfig, dagger

    job = dict(job)
    unit, key = job.pop("_unit"), job.pop("_key")
    summary = dagger(DaggerConfig(**job))
    Cache.mark(unit, key, {"checkpoint": os.path.relpath(summary["checkpoint"], unit), "rounds": summary["rounds"]})
    return summary["checkpoint"]


def _eval_job(job: dict) -> dict:
    """Evaluate one policy on one set and mark its unit done at once (see :func:`_train_job`)."""
    import torch

    from spartn.eval.rollout import evaluate
    from spartn.policy import Policy

    job = dict(job)
    unit, key = job.pop("_unit"), job.pop("_key")
    from spartn.distributed import usable_threads

    torch.set_num_threads(usable_threads(job.pop("threads", 1)))
    policy = Policy.load(job["checkpoint"])
    result = evaluate(
        policy,
        job["objects"],
        trials=job["trials"],
        seed=job["seed"],
        out_dir=job["out"],
        videos=job["videos"],
        workers=1,
        quiet=True,
        close=job.get("close", "policy"),
    )
    Cache.mark(unit, key, {"success_rate": result["success_rate"], "episodes": len(result["trials"])})
    return result


def run_experiment(
    profile: str = "quick",
    out="runs/quick",
    overrides: list[str] | None = None,
    force=(),
    workers: int | None = None,
    ray_address: str | None = None,
    quiet: bool = False,
    device: str | None = None,
) -> dict:
    """Run (or resume) every stage of a profile under ``out``; returns the content of ``results.json``.

    ``device`` (``--device``) sets ``nerf.device`` and ``train.device`` before ``overrides`` apply: where fields
    are fitted and rendered, and where BC and DAgger train. Evaluation rollouts run their policy on the CPU.
    """
    from spartn.distributed import check_shared_folder, map_jobs, spread_devices, task_threads

    pre = [f"nerf.device={device}", f"train.device={device}"] if device is not None else []
    config = load_profile(profile, pre + list(overrides or []))
    bad = set(force) - set(STAGES)
    if bad:
        raise ValueError(f"--force {sorted(bad)}: stages are {', '.join(STAGES)}")
    # A bad train.weights (no such file, not a ResNet-18 state dict) fails now, before any output, not at the train
    # stage hours later; the file is read and hashed once.
    recipe = _recipe(config["train"])
    if recipe.get("weights"):
        from spartn.policy.model import read_resnet18_weights

        try:
            read_resnet18_weights(recipe["weights"])
        except ValueError as err:
            raise SpartnInputError(f"train.weights: {err}") from None
    weights_key = _weights_digest(recipe)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    check_shared_folder(out, ray_address)  # a remote cluster must see the run folder: before any output
    write_text(out / "config.json", json.dumps(config, indent=2))
    cache = Cache(out, force)
    exp, col, aug_cfg, tr, ev = (config[k] for k in ("experiment", "collect", "augment", "train", "eval"))
    # Devices leave the settings that key the caches; _keyed puts a non-CPU device's kind back in.
    nerf_cfg = dict(config.get("nerf", {}))
    nerf_device = _device(nerf_cfg.pop("device", "cpu"), "nerf.device")
    tr = dict(tr)
    train_device = _device(tr.pop("device", "cpu"), "train.device")
    nerf_key = _keyed(nerf_cfg, nerf_device)
    resources = stage_resources(config)
    # The remaining-time input joins the policy jobs (and so their cache keys) only when on: runs made before the
    # option existed, or with it off, keep their caches.
    if not tr.get("time_input"):
        tr = {k: v for k, v in tr.items() if k not in ("time_input", "horizon")}
    # DAgger's section; the defaults only fill what the profile leaves out (a profile that sets both keys keys as
    # before).
    dg = {"rounds": 1, "episodes_per_round": 10, **config.get("dagger", {})}
    workers = workers or int(exp.get("workers", 1))
    methods = [parse_method(m) for m in config["methods"]["run"]]
    seeds = list(exp["seeds"])
    timings: dict[str, dict] = {}

    timings_path = out / "timings.json"
    old_timings = json.loads(timings_path.read_text()) if timings_path.exists() else {}

    def timed(stage, fn):
        t0 = time.perf_counter()
        info = fn()
        if (info or {}).get("cached") and stage in old_timings:
            timings[stage] = old_timings[stage]  # a resumed run keeps the first run's time for a skipped stage
        else:
            timings[stage] = {"seconds": round(time.perf_counter() - t0, 1), **(info or {})}
        # Written after every stage, so a run killed later still has the times of the stages it finished.
        write_text(timings_path, json.dumps({**old_timings, **timings}, indent=2))
        return info

    # ---- held-out DART demos (a stage after collect): the report's offline action error on unseen states --------
    # dart.hdf5 trains `dart`, so its action error there is a training error. report.heldout_dart_episodes > 0
    # collects that many more DART demos on other scenes (seed report.heldout_dart_seed, by default one past the
    # expert's and DART's collect seeds) for the Diagnostics table; its own stage and key, so no collect reruns.
    rep = config.get("report", {})
    heldout_n = int(rep.get("heldout_dart_episodes", 0))
    heldout_path = out / "heldout" / "heldout-dart.hdf5" if heldout_n > 0 else None
    dart_seed = int(col.get("dart_seed", int(col["seed"]) + 1))
    heldout_seed = int(rep.get("heldout_dart_seed", max(int(col["seed"]), dart_seed) + 1))
    if heldout_n > 0 and heldout_seed in (int(col["seed"]), dart_seed):  # before any stage runs
        raise ValueError(f"report.heldout_dart_seed = {heldout_seed} is a training collect's seed: its scenes are not "
                         "held out")

    # ---- collect -------------------------------------------------------------------------------------------
    demos_path, dart_path = out / "collect" / "demos.hdf5", out / "collect" / "dart.hdf5"
    # DART's demos train the `dart` method and are the report's held-out frames for the offline action error
    # (Diagnostics), so they are collected whenever the profile budgets them, whichever methods run.
    need_dart = int(col.get("dart_episodes", 0)) > 0

    # The simulator's code keys every stage that runs it: the collect (a collect made by other code is never
    # reused), DAgger's rollouts and the evaluations. A change that leaves the demos' bytes as they were (the solid
    # table of 262b62e did) still changes every rollout.
    from spartn.sim.benchmarks import robosuite_task
    from spartn.sim.collect import code_fingerprint
    from spartn.sim.objects import resolve_objects

    sim_code = code_fingerprint(robosuite_task(resolve_objects(col["objects"])) is not None)

    def collect_dart(episodes: int, seed: int, path: Path) -> None:
        """DART demos as the profile's collect section sets them (its window only if set): DART's and held-out."""
        from spartn.sim.collect import collect

        collect(
            col["objects"], episodes=episodes, seed=seed, out=path, dart=True, workers=workers,
            ray_address=ray_address, resources=resources["collect"], image_size=int(col["image_size"]), quiet=quiet,
            expert=str(col.get("expert", "deadline")), close=str(col.get("close", "policy")),
            **({"dart_steps": tuple(col["dart_steps"])} if "dart_steps" in col else {}),  # only if set
        )

    def collect_stage():
        from spartn.sim.collect import collect

        key = {"collect": col, "dart": need_dart, "sim_code": sim_code}
        if (info := cache.done("collect", out / "collect", key)) is not None:
            return {**info, "cached": True}
        _log(
            quiet, f"collect: {col['episodes']} expert demos" + (f" + {col['dart_episodes']} DART" if need_dart else "")
        )
        collect(
            col["objects"],
            episodes=int(col["episodes"]),
            seed=int(col["seed"]),
            out=demos_path,
            workers=workers,
            ray_address=ray_address,
            resources=resources["collect"],
            image_size=int(col["image_size"]),
            quiet=quiet,
            expert=str(col.get("expert", "deadline")),
            close=str(col.get("close", "policy")),
            **({"scan": int(col["scan"])} if col.get("scan") else {}),  # the demos that get fields; DART never
        )
        if need_dart:
            # seed + 1 by default: other objects and start scenes than the expert demos. dart_seed = seed gives
            # DART the expert demos' own scenes, so at a few demos DART - BC is the noise's, not the draw's.
            collect_dart(int(col["dart_episodes"]), dart_seed, dart_path)
        from spartn.data import validate

        s = validate(demos_path)
        return cache.mark(
            out / "collect", key, {"demos": s["demos"], "steps": s["steps"], "expert_success_rate": s["success_rate"]}
        )

    timed("collect", collect_stage)

    def heldout_stage():
        key = {"objects": col["objects"], "episodes": heldout_n, "seed": heldout_seed, "sim_code": sim_code,
               **{k: col[k] for k in ("image_size", "expert", "close", "dart_steps") if k in col}}
        if (info := cache.done("collect", heldout_path.parent, key)) is not None:  # --force collect redoes it
            return {**info, "cached": True}
        _log(quiet, f"heldout-dart: {heldout_n} DART demos on unseen scenes (seed {heldout_seed}) for the action error")
        collect_dart(heldout_n, heldout_seed, heldout_path)
        return cache.mark(heldout_path.parent, key, {"demos": heldout_n, "seed": heldout_seed})

    if heldout_path is not None:
        timed("heldout-dart", heldout_stage)
    # Every later stage is keyed by the demos' bytes, not only by the settings that made them.
    col_key = {**col, "data_sha256": {p.name: file_digest(p) for p in (demos_path, dart_path) if p.exists()}}

    # ---- nerf ---------------------------------------------------------------------------------------------
    synths = sorted({m.synthesizer for m in methods if m.synthesizer})
    nerf_dir = out / "nerfs"

    def nerf_stage():
        from spartn import nerf

        key = {"collect": col_key, "nerf": nerf_key}
        if (info := cache.done("nerf", nerf_dir, key)) is not None:
            return {**info, "cached": True}
        steps = int(nerf_cfg.get("steps", 0))
        cfg = nerf.FieldConfig(steps=steps) if steps else None
        _log(quiet, f"nerf: fitting one radiance field per demo into {nerf_dir}")
        # refit: this stage's key already says the run's demos changed; its old fields are its own to replace.
        fields = nerf.fit_many(
            demos_path, None, nerf_dir, config=cfg, workers=workers, ray_address=ray_address, quiet=quiet, refit=True,
            device=nerf_device, resources=resources["nerf"],
            **({"scan": bool(nerf_cfg["scan"])} if "scan" in nerf_cfg else {}),  # only if set
        )
        return cache.mark(nerf_dir, key, {"nerfs_fitted": len(fields)})

    if "nerf" in synths:
        timed("nerf", nerf_stage)

    # ---- augment ------------------------------------------------------------------------------------------
    def augment_stage():
        from spartn.augment import AugmentParams, augment
        from spartn.sim.scene import named_pivot

        info_all, ran = {}, 0
        noise = None  # (α, β, record): resolved from the demos once, and only if some set must be made
        for synth in synths:
            unit = out / "augment" / synth
            key = _augment_unit_key(col_key, nerf_key, aug_cfg, synth)
            # Runs made before the NeRF settings left the HA and oracle keys keep their sets.
            legacy = {"collect": col_key, "nerf": nerf_key, "augment": _augment_key(aug_cfg, synth),
                      "synth": synth}
            if (info := cache.done("augment", unit, key, legacy)) is not None:
                info_all[synth] = info
                continue
            _log(quiet, f"augment: {synth}, N_aug={aug_cfg['n_aug']}")
            if noise is None:
                from spartn.augment.noise import resolve_noise

                noise = resolve_noise(demos_path, aug_cfg["alpha"], aug_cfg["beta"],
                                      float(aug_cfg.get("noise_multiple", 1.0)))
            alpha, beta, noise_record = noise
            params = AugmentParams(
                synthesizer=synth,
                n_aug=int(aug_cfg["n_aug"]),
                alpha=alpha,
                beta=beta,
                noise_auto=json.dumps(noise_record) if noise_record else "",
                steps=tuple(aug_cfg["window"]),
                seed=int(aug_cfg["seed"]),
                pivot=named_pivot(aug_cfg.get("pivot", "ee")),
                label=aug_cfg.get("label", "paper"),
                label_k=int(aug_cfg.get("label_k", 3)),
            )
            s = augment(
                demos_path,
                unit / f"aug_{synth}.hdf5",
                params,
                synth_kwargs={"nerf_dir": nerf_dir, "renderer": aug_cfg.get("renderer", "volume"),
                              "fill": aug_cfg.get("ha_fill", "black"), "device": nerf_device},
                workers=workers,
                ray_address=ray_address,
                quiet=quiet,
                resources=resources["augment"],
            )
            info_all[synth] = cache.mark(unit, key, s)
            ran += 1
        return {
            "frames_rendered": sum(i["samples"] for i in info_all.values()),
            "clipped_fraction": {k: round(v["clipped_fraction"], 4) for k, v in info_all.items()},
            "cached": ran == 0,
        }

    if synths:
        timed("augment", augment_stage)

    # ---- train --------------------------------------------------------------------------------------------
    def policy_dir(m: Method, seed: int) -> Path:
        return out / "policies" / m.name / f"seed_{seed}"

    def train_stage():
        jobs = []
        threads = task_threads(workers, ray_address, resources["train"])
        for m in methods:
            if m.data == "dagger":
                continue
            for seed in seeds:
                data = dart_path if m.data == "dart" else demos_path
                aug = out / "augment" / m.synthesizer / f"aug_{m.synthesizer}.hdf5" if m.synthesizer else None
                job = {
                    "data": str(data),
                    "aug": str(aug) if aug else None,
                    "encoder": tr["encoder"],
                    "loss": tr["loss"],
                    "steps": int(tr["steps"]),
                    "batch": int(tr["batch"]),
                    "lr": float(tr["lr"]),
                    "seed": int(seed),
                    "out": str(policy_dir(m, seed)),
                    "image_aug": m.image_aug,
                    "quiet": True,
                    **_recipe(tr),
                }
                aug_key = _augment_key(aug_cfg, m.synthesizer) if aug else None
                paths = {k: os.path.relpath(job[k], out) if job[k] else None for k in ("data", "aug", "out")}
                key = {"job": {**job, **paths}, "collect": col_key, "augment": aug_key, **weights_key}
                legacy = {"job": job, "collect": col_key, "augment": aug_key}
                if m.synthesizer == "nerf":
                    # The NeRF set is made from the fields: their settings decide this policy's data too. (No
                    # legacy key here: a policy cached without them may have been trained on other fields.)
                    key["nerf"] = nerf_key
                    legacy = None
                if "device" in _keyed({}, train_device):
                    key, legacy = _keyed(key, train_device), None  # runs before devices were keyed trained on CPU
                if cache.done("train", policy_dir(m, seed), key, legacy) is None:
                    jobs.append({**job, "threads": threads, "_unit": str(policy_dir(m, seed)), "_key": key})
        for job, dev in zip(jobs, spread_devices(train_device, len(jobs), ray_address), strict=True):
            job["device"] = dev
        on = "" if train_device == "cpu" else f", {train_device}"
        _log(quiet, f"train: {len(jobs)} BC policies ({tr['encoder']}, {tr['steps']} steps{on})")
        map_jobs(_train_job, jobs, workers=workers, ray_address=ray_address, desc="train", quiet=quiet,
                 resources=resources["train"], device=train_device)
        dagger_jobs = [j for m in methods if m.data == "dagger" for seed in seeds
                       if (j := _dagger_job_for(m, seed)) is not None]
        if dagger_jobs:
            _log(quiet, f"train: DAgger for {len(dagger_jobs)} seed(s), {dg.get('rounds')} rounds × "
                        f"{dg.get('episodes_per_round')} episodes")
        for job, dev in zip(dagger_jobs, spread_devices(train_device, len(dagger_jobs), ray_address), strict=True):
            job.update(device=dev, threads=task_threads(workers, ray_address, resources["dagger"]))
        map_jobs(_dagger_job, dagger_jobs, workers=workers, ray_address=ray_address, desc="dagger", quiet=quiet,
                 fresh_process=True, resources=resources["dagger"], device=train_device)
        return {"policies_trained": len(jobs) + len(dagger_jobs), "cached": not jobs and not dagger_jobs}

    def _dagger_job_for(m: Method, seed: int) -> dict | None:
        """The DAgger job of one seed, or None when cached."""
        unit = policy_dir(m, seed)
        recipe = _recipe(tr)
        key = {"dagger": dg, "train": _keyed({**tr, **recipe}, train_device), "collect": col_key, "seed": seed,
               "sim_code": sim_code, **weights_key}
        if cache.done("train", unit, key) is not None:
            return None
        # Round 0 of DAgger is the plain BC policy of the same seed when this run trained one.
        bc = policy_dir(parse_method("bc"), seed) / "done.json"
        init = marked_checkpoint(bc.parent) if bc.exists() else None
        return {
            "_unit": str(unit),
            "_key": key,
            "data": str(demos_path),
            "out": str(unit),
            "objects": col["objects"],
            "rounds": int(dg["rounds"]),
            "episodes_per_round": int(dg["episodes_per_round"]),
            "steps": int(tr["steps"]),
            "encoder": tr["encoder"],
            "loss": tr["loss"],
            "batch": int(tr["batch"]),
            "lr": float(tr["lr"]),
            "seed": int(seed),
            "init_policy": init,
            "quiet": True,
            **recipe,
            # explicit: a profile without it relabels every step, as runs before the window did (their keys)
            "label_steps": list(dg["label_steps"]) if dg.get("label_steps") is not None else None,
            # (the unit's key holds it through dg only when the profile sets it, so older runs keep their keys)
            "warm_start": bool(dg.get("warm_start", False)),
        }

    timed("train", train_stage)

    # ---- eval ---------------------------------------------------------------------------------------------
    def eval_stage():
        jobs, digests, planned = [], {}, []
        # One thread on a local pool (the simulator, not torch, is the cost); on Ray the task's CPUs.
        eval_threads = task_threads(1, ray_address, resources["eval"]) if ray_address is not None else 1
        for set_name in ev["sets"]:
            limit = int(ev.get("max_objects", 0))
            # A limited set is the first `limit` objects (fixed order): every method sees the same ones.
            set_objects = resolve_objects(set_name)[:limit] if limit else resolve_objects(set_name)
            objects = set_objects if limit else set_name
            trials = trials_per_object(ev, len(set_objects))
            for m in methods:
                for seed in seeds:
                    unit = out / "eval" / m.name / f"seed_{seed}" / set_name
                    planned.append(unit)
                    ckpt = marked_checkpoint(policy_dir(m, seed))
                    job = {
                        "checkpoint": ckpt,
                        "objects": objects,
                        "trials": trials,
                        "seed": int(ev["seed"]),
                        "out": str(unit),
                        "videos": int(ev.get("videos", 0)) if seed == seeds[0] else 0,
                    }
                    if col.get("close", "policy") != "policy":  # only then: earlier runs keep their eval keys
                        job["close"] = str(col["close"])
                    if ckpt not in digests:  # one hash per checkpoint, however many sets evaluate it
                        digests[ckpt] = file_digest(ckpt)
                    rel = {"checkpoint": os.path.relpath(ckpt, out), "out": os.path.relpath(unit, out)}
                    key = {"job": {**job, **rel}, "train": tr, "checkpoint_sha256": digests[ckpt], "sim_code": sim_code}
                    if cache.done("eval", unit, key) is None:  # no legacy key: those did not record the simulator
                        jobs.append({**job, "threads": eval_threads, "_unit": str(unit), "_key": key})
        per = f"{ev['episodes']} episodes per set" if "episodes" in ev else f"{ev['trials']} trials per object"
        _log(quiet, f"eval: {len(jobs)} policy × set evaluations, {per}")
        results = map_jobs(_eval_job, jobs, workers=workers, ray_address=ray_address, desc="eval", quiet=quiet,
                           fresh_process=True,  # bounds a simulator leak (docs/reliability.md: none left now)
                           resources=resources["eval"], device="cpu")
        # The report reads these files: one a task wrote where this process cannot see it is an error, not a gap.
        if missing := [u for u in planned if not (u / "results.json").exists()]:
            raise RuntimeError(f"eval: {len(missing)} evaluation(s) finished but wrote no results.json here, e.g. "
                               f"{missing[0]} (on --ray ADDRESS the run folder must be shared by every node)")
        return {"episodes": sum(len(r["trials"]) for r in results), "cached": not jobs}

    timed("eval", eval_stage)

    # ---- report -------------------------------------------------------------------------------------------
    from spartn.experiments.report import write_report

    t0 = time.perf_counter()
    results = write_report(out, config, methods, seeds, timings, policy_dir=policy_dir, workers=workers,
                           ray_address=ray_address, resources=resources["report"], error_data=heldout_path)
    timings["report"] = {"seconds": round(time.perf_counter() - t0, 1)}
    write_text(timings_path, json.dumps(timings, indent=2))
    return results
