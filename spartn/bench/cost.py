"""``spartn bench cost``: what an experiment profile costs, per stage of Algorithm 1, from measured per-unit costs.

:func:`estimate` counts the units of work a profile asks for, the way :func:`spartn.experiments.runner.run_experiment`
makes them, and multiplies each count by a measured per-unit cost:

- **collect**: ``collect.episodes`` expert + ``collect.dart_episodes`` DART episodes, plus the grasp candidates of
  each object used (computed once per object, then cached);
- **nerf**: one field per expert demo when a method renders with NeRF (``spartn``);
- **augment**: per synthesizer of the methods (``nerf``, ``homography``, ``oracle``), N_aug × the steps of each demo
  inside ``augment.window`` ∩ its static window (:func:`window_steps`), plus one synthesizer fit per demo;
- **train**: ``train.steps`` for each method but DAgger, per seed (``-imgaug`` methods at their own rate);
- **dagger**: per seed, ``rounds × episodes_per_round`` rollouts and ``rounds × train.steps`` retraining steps, plus
  round 0's training when no ``bc`` policy of the seed can stand in for it (:func:`spartn.eval.dagger.dagger`);
- **eval**: methods × seeds × Σ over ``eval.sets`` of objects × trials per object.

``units`` is a flat ``{name: value}`` mapping (:func:`load_units` reads the committed file, where every entry also
says its unit, the command that measured it, the date and the machine). A unit that is not there is *not measured*:
the stage's figure is ``None``, never 0. Names (``{enc}``: ``train.encoder``, ``{b}``: ``train.batch``, ``{synth}``:
a synthesizer)::

    collect.episode_core_s, collect.dart_episode_core_s, collect.grasp_object_core_s   core-s per unit
    collect.steps_per_episode, collect.dart_steps_per_episode                          frames per demo
    collect.frame_bytes, collect.dart_frame_bytes, collect.peak_rss_bytes
    collect.static_steps_per_demo                   a list: steps before the first close, one per measured demo
    nerf.field_core_s, nerf.field_gpu_s, nerf.field_bytes, nerf.peak_rss_bytes
    augment.frame_core_s.{synth}, augment.fit_core_s.{synth}, augment.frame_gpu_s.nerf (fits included)
    augment.frame_bytes.{synth}, augment.image_cache_frame_bytes, augment.peak_rss_bytes.{synth}
    train.step_core_s.{enc}.b{b}[.imgaug], train.step_gpu_s.{enc}.b{b}[.imgaug]
    train.checkpoint_bytes.{enc}, train.peak_rss_bytes.{enc}.b{b}[.imgaug]
    dagger.rollout_core_s.{enc}, dagger.peak_rss_bytes.{enc}
    eval.episode_core_s.{enc}, eval.peak_rss_bytes.{enc}, eval.video_bytes

CPU core-hours count every unit of a stage run on CPU cores; GPU-hours count the CUDA units (fields, NeRF renders,
training steps) of the stages the profile puts on a GPU (``nerf.device``, ``train.device`` not ``cpu``) on one GPU,
``None`` ("not measured") until someone measures them, e.g. with
``scripts/gpu_check.sh`` (:func:`units_from_gpu_check`). A training step without image augmentation may take the
``.imgaug`` rate when its own is not measured: augmentation only adds work, so that is an upper bound (noted).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from spartn.errors import SpartnInputError

STAGES = ("collect", "nerf", "augment", "train", "dagger", "eval")
#: What each entry of a units file must say.
UNIT_FIELDS = ("value", "unit", "command", "date", "machine")
#: The committed measurements (docs/runs/paper-cost/units.json in the repository).
DEFAULT_UNITS = Path(__file__).resolve().parents[2] / "docs" / "runs" / "paper-cost" / "units.json"
#: Stages with work on a GPU in a CUDA profile (collect and eval run on the CPU whatever the device).
GPU_STAGES = ("nerf", "augment", "train", "dagger")


def load_units(path) -> dict:
    """``{name: value}`` of a units file ``{"units": {name: {"value", "unit", "command", "date", "machine", ...}}}``.

    An entry without one of :data:`UNIT_FIELDS`, or whose value is not a finite number (or, for a per-demo list, a
    list of them), is refused in one line naming the file and the entry."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except OSError as err:
        raise SpartnInputError(f"{p}: cannot read the units file ({err.strerror or err})") from None
    except ValueError as err:
        raise SpartnInputError(f"{p}: not JSON ({err})") from None
    entries = data.get("units") if isinstance(data, dict) else None
    if not isinstance(entries, dict):
        raise SpartnInputError(f"{p}: expected an object with a \"units\" table")
    out = {}
    for name, entry in entries.items():
        if not isinstance(entry, dict):
            raise SpartnInputError(f"{p}: unit {name!r}: expected an object with {', '.join(UNIT_FIELDS)}")
        missing = [f for f in UNIT_FIELDS if f not in entry]
        if missing:
            raise SpartnInputError(f"{p}: unit {name!r}: missing {', '.join(missing)}")
        value = entry["value"]
        values = value if isinstance(value, list) else [value]
        if not values or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                                 for v in values):
            raise SpartnInputError(f"{p}: unit {name!r}: value {value!r} is not a finite number")
        out[name] = value
    return out


def units_from_gpu_check(result: dict) -> dict:
    """GPU per-unit rates from ``scripts/gpu_check.sh``'s JSON line (:func:`spartn.bench.gpu.gpu_check`).

    - ``nerf.field_gpu_s``: the mean of ``nerf_fit_s_per_field``;
    - ``augment.frame_gpu_s.nerf``: ``augment_s / augment_frames`` (field loads and bakes included; the check renders
      N_aug 16, so at N_aug 100 this over-counts the per-demo part: an upper bound);
    - ``train.step_gpu_s.resnet18.b100.imgaug``: ``1 / bc_steps_per_s`` (its recipe: ResNet-18, point-matching,
      batch 100, image augmentation).

    A ``small`` run or one on the CPU measured no GPU rate and is refused (``ValueError``)."""
    if result.get("small") or not str(result.get("device", "")).startswith("cuda"):
        raise ValueError("gpu_check result: not a full run on CUDA (small, or device "
                         f"{result.get('device')!r}): it measured no GPU rate")
    out = {}
    fits = result.get("nerf_fit_s_per_field") or []
    if fits:
        out["nerf.field_gpu_s"] = sum(fits) / len(fits)
    if result.get("augment_frames") and result.get("augment_s"):
        out["augment.frame_gpu_s.nerf"] = float(result["augment_s"]) / int(result["augment_frames"])
    if result.get("bc_steps_per_s") and result.get("bc_recipe") == "resnet18/point-matching":
        out["train.step_gpu_s.resnet18.b100.imgaug"] = 1.0 / float(result["bc_steps_per_s"])
    return out


def window_steps(static_steps, window) -> list[int]:
    """Steps each demo has augmented: its static window (steps ``0 … k−1`` before the gripper first closes, §3.3)
    ∩ the inclusive ``window = (first, last)`` (:func:`spartn.augment.pipeline.augmentation_steps`); ``None`` or
    ``"static"``: the whole static window. E.g. ``window_steps([20, 10, 4], (5, 13)) == [9, 5, 0]``."""
    if window is None or window == "static":
        return [int(k) for k in static_steps]
    first, last = (int(v) for v in window)
    return [max(0, min(last, int(k) - 1) - first + 1) for k in static_steps]


class _Cost:
    """A sum of count × unit terms; a term whose unit is not measured leaves the sum ``None`` and is listed."""

    def __init__(self, units: dict):
        self.units, self.total, self.missing, self.notes = units, 0.0, [], []

    def add(self, count, name: str, fallback: str | None = None) -> None:
        if count is None:
            self.missing.append(name)
            return
        if not count:
            return
        value = self.units.get(name)
        if value is None and fallback is not None and self.units.get(fallback) is not None:
            value = self.units[fallback]
            self.notes.append(f"{name} not measured: {fallback} used (an upper bound)")
        if value is None:
            self.missing.append(name)
            return
        self.total += float(count) * float(value)

    def value(self, scale: float = 1.0):
        return None if self.missing else self.total * scale


def _peak(units: dict, names: list[str]):
    """The largest measured peak RSS of ``names`` (None when none of them is measured)."""
    values = [float(units[n]) for n in names if units.get(n) is not None]
    return max(values) if values else None


def _set_sizes(profile: dict) -> tuple[int, dict]:
    """(objects of ``collect.objects``, {eval set: objects evaluated}), as the runner resolves them."""
    from spartn.sim.objects import resolve_objects

    ev = profile["eval"]
    limit = int(ev.get("max_objects", 0))
    sizes = {}
    for name in ev["sets"]:
        objs = resolve_objects(name)
        sizes[name] = len(objs[:limit] if limit else objs)
    return len(resolve_objects(profile["collect"]["objects"])), sizes


def estimate(profile: dict, units: dict) -> dict:
    """Per-stage cost of a loaded profile (:func:`spartn.experiments.config.load_profile`) at ``units``' rates.

    Returns ``{"profile", "stages": {stage: {"units": count, "unit", "units_text", "detail", "core_hours", "gpu_hours",
    "gpu_stage", "disk_bytes", "peak_rss_bytes", "missing": [unit names], "notes": [...]}}, "total": {...}}``;
    a figure whose unit is not measured is ``None``. ``gpu_stage`` says whether the stage has CUDA work at all.
    """
    from spartn.experiments.runner import parse_method, trials_per_object

    col, aug, tr, ev = (profile[k] for k in ("collect", "augment", "train", "eval"))
    methods = [parse_method(m) for m in profile["methods"]["run"]]
    seeds = list(profile["experiment"]["seeds"])
    dg = {"rounds": 1, "episodes_per_round": 10, **profile.get("dagger", {})}  # the runner's defaults
    n_objects, set_sizes = _set_sizes(profile)
    episodes, dart = int(col["episodes"]), int(col.get("dart_episodes", 0))
    synths = sorted({m.synthesizer for m in methods if m.synthesizer})
    enc, batch, steps = str(tr["encoder"]), int(tr["batch"]), int(tr["steps"])
    rate = f"{enc}.b{batch}"
    # Stages on a CUDA device (``auto`` may be one) have GPU-hours; on the CPU they have none to report.
    nerf_gpu = str(profile.get("nerf", {}).get("device", "cpu")) != "cpu"
    train_gpu = str(tr.get("device", "cpu")) != "cpu"
    stages = {}

    def stage(name, count, unit, detail, core, gpu, disk, peak, extra=""):
        """One stage's row; ``gpu`` is None for a stage without CUDA work (its GPU-hours are not applicable)."""
        missing = sorted(set(core.missing + (gpu.missing if gpu is not None else []) + disk.missing))
        text = "not measured" if count is None else f"{count:,} {unit}{extra}"
        stages[name] = {"units": count, "unit": unit, "units_text": text, "detail": detail,
                        "core_hours": core.value(1 / 3600),
                        "gpu_hours": gpu.value(1 / 3600) if gpu is not None else None,
                        "gpu_stage": gpu is not None and bool(count), "disk_bytes": disk.value(),
                        "peak_rss_bytes": peak, "missing": missing,
                        "notes": sorted(set(core.notes + (gpu.notes if gpu else [])))}

    # ---- collect: expert and DART demos (the runner collects DART whenever the profile budgets it)
    core, disk = _Cost(units), _Cost(units)
    grasped = min(n_objects, episodes + dart)
    core.add(episodes, "collect.episode_core_s")
    core.add(dart, "collect.dart_episode_core_s")
    core.add(grasped, "collect.grasp_object_core_s")
    for n, steps_key, bytes_key in ((episodes, "collect.steps_per_episode", "collect.frame_bytes"),
                                    (dart, "collect.dart_steps_per_episode", "collect.dart_frame_bytes")):
        if n and units.get(steps_key) is None:
            disk.missing.append(steps_key)
        elif n:
            disk.add(n * float(units[steps_key]), bytes_key)
    stage("collect", episodes + dart, "episodes",
          f"{episodes:,} expert + {dart:,} DART episodes; grasps of {grasped:,} objects",
          core, None, disk, _peak(units, ["collect.peak_rss_bytes"]))

    # ---- nerf: one field per expert demo, only when a method renders with NeRF
    fields = episodes if "nerf" in synths else 0
    core, gpu, disk = _Cost(units), _Cost(units), _Cost(units)
    core.add(fields, "nerf.field_core_s")
    gpu.add(fields, "nerf.field_gpu_s")
    disk.add(fields, "nerf.field_bytes")
    stage("nerf", fields, "fields", f"{fields:,} fields (one per expert demo)" if fields else "no NeRF method",
          core, gpu if nerf_gpu else None, disk, _peak(units, ["nerf.peak_rss_bytes"]) if fields else None)

    # ---- augment: N_aug × in-window steps per demo, per synthesizer
    static = units.get("collect.static_steps_per_demo")
    per_demo = None
    if static is not None:
        counts = window_steps(static if isinstance(static, list) else [static], aug.get("window"))
        per_demo = sum(counts) / len(counts)
    frames = None if per_demo is None else round(int(aug["n_aug"]) * per_demo * episodes)
    core, gpu, disk = _Cost(units), _Cost(units), _Cost(units)
    if frames is None and synths:
        for c in (core, gpu, disk):
            c.missing.append("collect.static_steps_per_demo")
    for s in synths if frames is not None else ():
        core.add(frames, f"augment.frame_core_s.{s}")
        core.add(episodes, f"augment.fit_core_s.{s}")
        disk.add(frames, f"augment.frame_bytes.{s}")
        disk.add(frames, "augment.image_cache_frame_bytes")  # the .npy a training maps, written once per set
        if s == "nerf":
            gpu.add(frames, "augment.frame_gpu_s.nerf")
    n_frames = None if frames is None else frames * len(synths)
    stage("augment", n_frames, "frames",
          (f"{len(synths)} set(s) ({', '.join(synths)}) × " + (f"{frames:,}" if frames is not None else "?")
           + f" frames (N_aug {aug['n_aug']})") if synths else "no augmented method",
          core, gpu if nerf_gpu and "nerf" in synths else None, disk,
          _peak(units, [f"augment.peak_rss_bytes.{s}" for s in synths]) if synths else None)

    # ---- train: every method but DAgger, per seed
    trained = [m for m in methods if m.data != "dagger"]
    core, gpu, disk = _Cost(units), _Cost(units), _Cost(units)
    for m in trained:
        key = f"{rate}.imgaug" if m.image_aug else rate
        fallback = None if m.image_aug else f"{rate}.imgaug"
        core.add(len(seeds) * steps, f"train.step_core_s.{key}",
                 fallback and f"train.step_core_s.{fallback}")
        gpu.add(len(seeds) * steps, f"train.step_gpu_s.{key}", fallback and f"train.step_gpu_s.{fallback}")
    disk.add(len(trained) * len(seeds), f"train.checkpoint_bytes.{enc}")
    peaks = [f"train.peak_rss_bytes.{rate}" + (".imgaug" if m.image_aug else "") for m in trained]
    stage("train", len(trained) * len(seeds) * steps, "steps",
          f"{len(trained)} methods × {len(seeds)} seeds × {steps:,} steps ({enc}, batch {batch})",
          core, gpu if train_gpu else None, disk, _peak(units, peaks) if trained else None)

    # ---- dagger: rollouts (CPU) and retraining (the train device), per seed
    dagger_seeds = len(seeds) if any(m.data == "dagger" for m in methods) else 0
    rounds, per_round = int(dg["rounds"]), int(dg["episodes_per_round"])
    round0 = 0 if any(m.name == "bc" for m in methods) else 1  # round 0 is the seed's BC policy when it exists
    rollouts = dagger_seeds * rounds * per_round
    dagger_steps = dagger_seeds * (rounds + round0) * steps
    core, gpu, disk = _Cost(units), _Cost(units), _Cost(units)
    core.add(rollouts, f"dagger.rollout_core_s.{enc}")
    core.add(dagger_steps, f"train.step_core_s.{rate}", f"train.step_core_s.{rate}.imgaug")
    gpu.add(dagger_steps, f"train.step_gpu_s.{rate}", f"train.step_gpu_s.{rate}.imgaug")
    label = dg.get("label_steps")
    relabels = None if label is None else int(label[1]) - int(label[0])  # every state of the window is relabelled
    if dagger_seeds:
        # round r writes the whole aggregate again: r × per_round rollouts' relabels
        agg = None if relabels is None else dagger_seeds * per_round * relabels * rounds * (rounds + 1) // 2
        disk.add(agg, "collect.frame_bytes")
        if relabels is None:
            disk.missing[-1] = "dagger.relabels_per_rollout (label_steps = every step)"
        disk.add(dagger_seeds * (rounds + round0 + 1), f"train.checkpoint_bytes.{enc}")  # + the final copy
    stage("dagger", rollouts, "rollouts",
          f"{dagger_seeds} seeds × {rounds} rounds × {per_round} rollouts + {dagger_steps:,} training steps"
          if dagger_seeds else "no DAgger method",
          core, gpu if train_gpu and dagger_seeds else None, disk,
          _peak(units, [f"dagger.peak_rss_bytes.{enc}", f"train.peak_rss_bytes.{rate}"]) if dagger_seeds else None,
          extra=f" + {dagger_steps:,} steps")

    # ---- eval: every method × seed × set, trials per object as the runner budgets them
    per_policy = sum(n * trials_per_object(ev, n) for n in set_sizes.values())
    n_eval = len(methods) * len(seeds) * per_policy
    core, disk = _Cost(units), _Cost(units)
    core.add(n_eval, f"eval.episode_core_s.{enc}")
    disk.add(len(methods) * len(ev["sets"]) * int(ev.get("videos", 0)), "eval.video_bytes")  # first seed only
    sets = " + ".join(f"{set_sizes[s]} × {trials_per_object(ev, set_sizes[s])}" for s in ev["sets"])
    stage("eval", n_eval, "episodes", f"{len(methods)} methods × {len(seeds)} seeds × ({sets}) episodes",
          core, None, disk, _peak(units, [f"eval.peak_rss_bytes.{enc}"]))

    def total(key):
        values = [s[key] for s in stages.values() if key != "gpu_hours" or s["gpu_stage"]]
        return None if any(v is None for v in values) else sum(values)

    return {
        "profile": profile["experiment"].get("profile"),
        "stages": stages,
        "total": {"core_hours": total("core_hours"), "gpu_hours": total("gpu_hours"),
                  "gpu_stage": any(s["gpu_stage"] for s in stages.values()), "disk_bytes": total("disk_bytes"),
                  "peak_rss_bytes": _peak({s: v["peak_rss_bytes"] for s, v in stages.items()}, list(STAGES))},
        "missing": sorted({k for s in stages.values() for k in s["missing"]}),
    }


def fmt_hours(value) -> str:
    if value is None:
        return "not measured"
    return f"{value:,.0f}" if value >= 100 else f"{value:,.2f}" if value < 10 else f"{value:,.1f}"


def fmt_bytes(value) -> str:
    if value is None:
        return "not measured"
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if value >= size:
            return f"{value / size:,.1f} {unit}"
    return f"{value:.0f} B"


def table_rows(result: dict, cores: int | None = None) -> list[list[str]]:
    """The rows ``spartn bench cost`` prints: stage, units, CPU core-hours (and, with ``cores``, the wall hours on that
    many cores all kept busy), GPU-hours, disk, peak RSS of one process; the last row the totals. A stage with no
    work shows "—"; a figure whose unit is not measured, "not measured"."""
    rows = []
    for name, s in result["stages"].items():
        if s["units"] == 0:
            rows.append([name, "—", "—", *(["—"] if cores else []), "—", "—", "—"])
            continue
        row = [name, s["units_text"], fmt_hours(s["core_hours"])]
        if cores:
            row.append(fmt_hours(None if s["core_hours"] is None else s["core_hours"] / cores))
        gpu = fmt_hours(s["gpu_hours"]) if s["gpu_stage"] else "—"
        rows.append([*row, gpu, fmt_bytes(s["disk_bytes"]), fmt_bytes(s["peak_rss_bytes"])])
    t = result["total"]
    row = ["total", "", fmt_hours(t["core_hours"])]
    if cores:
        row.append(fmt_hours(None if t["core_hours"] is None else t["core_hours"] / cores))
    gpu = fmt_hours(t["gpu_hours"]) if t["gpu_stage"] else "—"
    rows.append([*row, gpu, fmt_bytes(t["disk_bytes"]), fmt_bytes(t["peak_rss_bytes"])])
    return rows
