"""The augmentation stage's entry point: ``augment(dataset, out, params)`` — Algorithm 1 over a whole dataset.

One job per source demo (fit the synthesizer, augment its window, write its shard), run on a local process
pool or Ray through :func:`spartn.distributed.map_jobs`; finished shards are skipped, so a killed run resumes per
demo (:mod:`spartn.data.shards`). The shard folder is removed once the set is merged, unless ``keep_shards``.

Everything that can be checked is checked before the first shard is written, so a bad request leaves nothing
behind: the source must be demonstrations, the demos and the step window must select something, and every
cached field in ``nerf_dir`` must be the field of its demo (:func:`spartn.nerf.demo.check_fields`). A shard is
reused only if it was made with the same source file and parameters and, for NeRF, with the field now cached.
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from spartn.augment.pipeline import AugmentParams, augment_demo, augmentation_steps
from spartn.augment.synthesizers import make_synthesizer
from spartn.augment.writer import params_hash, shard_is_done
from spartn.data import (
    DatasetError,
    DatasetMeta,
    StaleArtefactError,
    demo_key,
    demo_names,
    load_demos,
    read_meta,
    validate,
)
from spartn.data.shards import (
    merge_shards,
    prepare_shards,
    read_shard_stats,
    remove_shards,
    shard_demo_names,
    shard_path,
    write_shard,
)


@dataclass
class AugmentJob:
    dataset: str
    demo: str
    out: str
    params: AugmentParams
    synth_kwargs: dict
    digest: str
    #: torch intra-op threads in the worker (:func:`spartn.distributed.task_threads`), so parallel jobs do not
    #: oversubscribe the CPU.
    threads: int = 1
    #: this job's device for the synthesizer (a local pool deals plain ``cuda`` out over the GPUs); None: as
    #: ``synth_kwargs`` says.
    device: str | None = None


def fit_and_augment(demo, meta, synth, params: AugmentParams) -> tuple:
    """Fit ``synth`` on one demo and augment it; returns (augmented Demo, stats with ``samples``, ``clipped``,
    ``fit_seconds`` and ``augment_seconds``). The synthesizer's state is closed afterwards (oracle scenes)."""
    t0 = time.perf_counter()
    state = synth.fit(demo, meta.camera, meta.gripper_mask)
    labeler = label_state = None
    if params.label == "expert":  # simulator only, like the oracle synthesizer
        from spartn.augment.synthesizers import expert_labeler

        labeler = expert_labeler()
        label_state = labeler.fit(demo)
    t1 = time.perf_counter()
    try:
        out, stats = augment_demo(demo, meta.camera, meta.gripper_mask, synth, state, params, meta.action_scale,
                                  labeler, label_state)
    finally:
        if label_state is not None:
            label_state.close()
    stats.update(fit_seconds=t1 - t0, augment_seconds=time.perf_counter() - t1)
    if getattr(state, "field_action", ""):  # NeRF: what happened to the cached field, and which one was used
        stats.update(field=state.field_action, field_hash=state.field.input_hash)
    close = getattr(state, "close", None)
    if callable(close):
        close()
    return out, stats


def run_job(job: AugmentJob) -> dict:
    """Augment one demo into its shard (top-level so process pools and Ray can pickle it)."""
    import torch

    from spartn.distributed import usable_threads

    torch.set_num_threads(usable_threads(job.threads))
    (demo,), meta = load_demos(job.dataset, [job.demo], check=False)
    kwargs = job.synth_kwargs if job.device is None else {**job.synth_kwargs, "device": job.device}
    synth = make_synthesizer(job.params.synthesizer, **kwargs)
    out, stats = fit_and_augment(demo, meta, synth, job.params)
    stats["demo"] = job.demo
    write_shard(shard_path(Path(job.out), job.demo), out, meta, job.digest, stats)
    return stats


def augment(
    dataset,
    out,
    params: AugmentParams | None = None,
    demos: list[int] | None = None,
    synth_kwargs: dict | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    quiet: bool = False,
    keep_shards: bool = False,
    resources=None,
) -> dict:
    """Write the augmented set of ``dataset`` to ``out`` (DESIGN §3) and return a summary.

    Args:
        dataset: source DESIGN §3 file (validated, never modified).
        out: the augmented HDF5 to create.
        params: synthesizer, N_aug, α, β, window, seed.
        demos: source demo indices (default all).
        synth_kwargs: e.g. ``{"nerf_dir": "nerfs/"}`` where fields are read and missing ones saved,
            ``{"refit": True}`` to refit and save over fields fitted on other inputs, ``{"poses": "colmap"}``,
            ``{"device": "cuda"}`` to fit and render the fields there (plain ``cuda`` on a local pool is dealt
            round-robin over the GPUs).
        keep_shards: keep ``<out>.parts/`` (one file per demo) after the merge; by default it is removed.
            A killed run keeps it either way, and the next run with the same settings reuses its finished shards.
        workers, ray_address: the farm (:func:`spartn.distributed.map_jobs`); resources: each Ray task's request.
    Returns:
        ``{"out", "samples", "clipped_fraction", "frames_per_second", "demos", "skipped", "fields"
        ({"fitted": n, "reused": m, ...} for NeRF), "nerf_dir"}``.
    Raises:
        DatasetError: the source is not demonstrations, a demo is missing, the window selects no step.
        StaleArtefactError: a cached field was fitted on other inputs (and no refit): nothing is written.
    """
    from spartn.distributed import check_shared_folder, map_jobs, spread_devices, task_threads
    from spartn.nerf.train import device_kind

    params = params or AugmentParams()
    if make_synthesizer(params.synthesizer, **(synth_kwargs or {})).rotation_only:
        # What HA really draws (pipeline docstring), so the file's attrs say so: camera-centre rotations.
        params = dataclasses.replace(params, pivot="cam", beta=0.0)
    dataset, out = Path(dataset), Path(out)
    if out.resolve() == dataset.resolve():
        raise ValueError(f"{out}: the augmented set must not overwrite its source dataset")
    validate(dataset, kind="demonstrations")
    check_shared_folder(out.parent, ray_address)  # the tasks read the demos and write their shards there
    meta = read_meta(dataset)
    names = _selected_demos(dataset, demos)
    _check_window(dataset, names, params.steps)
    # JSON-able, as the set's attrs store them: paths as strings, a FieldConfig as its dict.
    synth_kwargs = {k: (str(v) if isinstance(v, Path) else v.to_dict() if hasattr(v, "to_dict") else v)
                    for k, v in (synth_kwargs or {}).items()}
    refit = bool(synth_kwargs.get("refit", False))
    # --refit says what to do with stale fields, not what the set is: it is not part of the set's identity. Nor
    # is the device, beyond its kind, and the CPU's not at all (sets made before devices were keyed keep theirs).
    device = synth_kwargs.get("device")
    identity = {k: v for k, v in synth_kwargs.items() if k not in ("refit", "device")}
    if device is not None and params.synthesizer == "nerf" and device_kind(device) != "cpu":
        identity["device"] = device_kind(device)
    attrs = {**params.to_attrs(), "source": str(dataset.name), "synth_kwargs": identity}
    digest = params_hash(dataset, attrs)
    nerf_dir = synth_kwargs.get("nerf_dir") if params.synthesizer == "nerf" else None
    todo = [n for n in names if not shard_is_done(shard_path(out, n), digest, _cached_field_hash(nerf_dir, n))]
    if nerf_dir is not None and synth_kwargs.get("poses", "calibration") == "calibration":
        from spartn.nerf.demo import check_fields

        synth = make_synthesizer("nerf", **synth_kwargs)
        # Raises before any output is made.
        check_fields(dataset, todo, nerf_dir, synth.config, refit=refit, device=device)
    created = prepare_shards(out)
    threads = task_threads(workers, ray_address, resources)
    devices = spread_devices(device, len(todo), ray_address)
    jobs = [AugmentJob(str(dataset), n, str(out), params, synth_kwargs, digest, threads, d)
            for n, d in zip(todo, devices, strict=True)]
    t0 = time.perf_counter()
    try:
        done = map_jobs(run_job, jobs, workers=workers, ray_address=ray_address, desc=f"augment ({params.synthesizer})",
                        quiet=quiet, resources=resources,
                        device=device if params.synthesizer == "nerf" else "cpu")
    except (DatasetError, StaleArtefactError):
        if created:  # a bad input found by a job (e.g. a COLMAP-posed field): leave nothing behind
            remove_shards(out)
        raise
    wall = time.perf_counter() - t0
    shards = [shard_path(out, n) for n in names]
    stats = [read_shard_stats(s) for s in shards]
    names_out = shard_demo_names(shards)
    merged = DatasetMeta(camera=meta.camera, gripper_mask=meta.gripper_mask, action_scale=meta.action_scale,
                         env_args=meta.env_args, attrs=attrs, valid=[n for n in names_out if n in set(meta.valid)])
    merge_shards(out, shards, merged)  # the source's validation demos stay validation demos
    validate(out)
    if not keep_shards:
        remove_shards(out)
    samples = sum(s["samples"] for s in stats)
    clipped = sum(s["clipped"] for s in stats)
    render_time = sum(s["augment_seconds"] for s in stats)
    return {
        "out": str(out),
        "demos": len(names),
        "skipped": len(names) - len(todo),
        "samples": samples,
        "clipped_fraction": clipped / samples if samples else 0.0,
        "frames_per_second": samples / render_time if render_time > 0 else None,
        "fit_seconds_total": sum(s["fit_seconds"] for s in stats),
        "wall_seconds": wall,
        # NeRF only: what this run did with each field ({"fitted": 2, "reused": 0, ...}); nerf_dir where saved.
        "fields": dict(Counter(j["field"] for j in done if j.get("field"))),
        "nerf_dir": nerf_dir,
    }


def _selected_demos(dataset: Path, demos: list[int] | None) -> list[str]:
    """The source demos to augment; asking for a demo the file lacks is an error, not a silent skip."""
    names = demo_names(dataset)
    if demos is None:
        return names
    missing = [i for i in demos if demo_key(i) not in set(names)]
    if missing:
        raise DatasetError(dataset, demo_key(missing[0]), None, f"no such demo in the file (it has {len(names)})")
    return [demo_key(i) for i in sorted(set(demos))]


def _check_window(dataset: Path, names: list[str], steps) -> None:
    """Refuse a step window (None: the static windows) that selects no step of any chosen demo."""
    demos, _ = load_demos(dataset, names, images=False, check=False)
    if any(len(augmentation_steps(d, steps)) for d in demos):
        return
    lengths = sorted(len(d) for d in demos)
    static = sorted(len(d.static_window()) for d in demos)

    def span(v):
        return f"{v[0]}" if v[0] == v[-1] else f"{v[0]}–{v[-1]}"

    which = "the static windows" if steps is None else f"steps {steps[0]}-{steps[1]}"
    raise DatasetError(dataset, None, None, f"{which} select no step of any demo (demos have "
                       f"{span(lengths)} steps, of which the first {span(static)} are before the gripper closes)")


def _cached_field_hash(nerf_dir, name: str) -> str | None:
    """The input hash of the field now cached for ``name`` (None: no nerf_dir or no readable field)."""
    if nerf_dir is None:
        return None
    from spartn.nerf.field import read_field_header

    header = read_field_header(Path(nerf_dir) / f"{name}.field")
    return None if header is None else header["input_hash"]
