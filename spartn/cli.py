"""``spartn`` command line: a thin typer shell over the library functions of each stage.

Every command imports its stage lazily so ``spartn --help`` stays fast. Library errors that describe bad
input (``DatasetError``, ``SpartnInputError``) become one line on stderr and exit code 2.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(
    name="spartn",
    help="SPARTN: NeRF-based corrective augmentation for eye-in-hand behaviour cloning.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks that print measured numbers (JSON with --json).", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


class SpartnInputError(ValueError):
    """Bad user input outside a dataset file (a flag, a path, a range): reported as one line, exit 2."""


def fail(message: str, code: int = 2):
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def parse_range(text: str | None, n: int | None = None) -> list[int] | None:
    """``"0-9"`` → [0..9], ``"3"`` → [3], ``"1,4,7-8"`` → [1, 4, 7, 8]; None → None (all)."""
    if text is None or text == "all":
        return None
    out: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                a, b = part.split("-", 1)
                out.extend(range(int(a), int(b) + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise SpartnInputError(f"bad range {text!r} (expected e.g. 0-9 or 1,4,7-8)") from None
    if n is not None and any(i < 0 or i >= n for i in out):
        raise SpartnInputError(f"range {text!r} outside 0-{n - 1}")
    return out


# ----------------------------------------------------------------------------------------- data (issue 2)
@app.command()
def validate(file: Annotated[Path, typer.Argument(help="A DESIGN §3 dataset (original or augmented).")]):
    """Check every rule of the dataset layout; print a one-line verdict (exit 2 on the first broken rule)."""
    from spartn.data import validate as validate_file

    summary = validate_file(file)
    kind = "augmented set" if summary["augmented"] else "dataset"
    typer.echo(
        f"ok: {file}: {kind}, {summary['demos']} demos, {summary['steps']} steps, "
        f"{summary['height']}x{summary['width']} images"
    )


@app.command()
def info(
    file: Annotated[Path, typer.Argument(help="A DESIGN §3 dataset.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
    actions: Annotated[bool, typer.Option("--actions", help=(
        "Also the per-step rotation (deg) and translation (mm) of the actions, median/p90/max over "
        "open-gripper steps; on an augmented file the labels' and the perturbations'."))] = False,
):
    """Summarise a dataset: demos, steps, image size, success rate, objects (and, with --actions, its actions)."""
    from rich.console import Console
    from rich.table import Table

    from spartn.data import validate as validate_file

    s = validate_file(file)
    stats = None
    if actions:
        from spartn.data.stats import action_stats

        stats = action_stats(file)
    if as_json:
        typer.echo(json.dumps({**s, **({"action_stats": stats} if stats else {})}, default=str))
        return
    table = Table(title=str(file), show_header=False)
    rate = "unknown" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f}%"
    rows = [
        ("kind", "augmented" if s["augmented"] else "demonstrations"),
        ("demos", str(s["demos"])),
        ("steps", str(s["steps"])),
        ("image size", f"{s['height']}x{s['width']}"),
        ("success rate", rate),
        ("objects", f"{len(s['objects'])}: " + ", ".join(s["objects"][:8]) + (" ..." if len(s["objects"]) > 8 else "")),
    ]
    for key in ("synthesizer", "alpha", "beta", "n_aug", "seed"):
        if key in s["attrs"]:
            rows.append((key, str(s["attrs"][key])))
    for k, v in rows:
        table.add_row(k, v)
    Console().print(table)
    if stats:
        from spartn.data.stats import action_stats_heading, action_stats_table

        typer.echo(action_stats_heading(stats))
        Console().print(action_stats_table(stats))


@app.command("export-transforms")
def export_transforms(
    file: Annotated[Path, typer.Argument(help="A DESIGN §3 dataset.")],
    demo: Annotated[int, typer.Option(help="Demo index.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder (transforms.json + images/ + mask.png).")] = Path(
        "transforms"
    ),
):
    """Export one demo as a nerfstudio/instant-ngp transforms.json folder (OpenGL c2w)."""
    from spartn.data.transforms_json import export_demo

    path = export_demo(file, demo, out)
    typer.echo(f"wrote {path}")


# ------------------------------------------------------------------------------- sim + eval (issue 3)
# --- sim commands ---
def _objects_or_fail(spec: str):
    from spartn.sim.objects import ObjectSetError, resolve_objects

    try:
        return resolve_objects(spec)
    except ObjectSetError as err:
        raise SpartnInputError(str(err)) from None


@app.command()
def collect(
    objects: Annotated[str, typer.Option(
        help="train | heldout-id | heldout-ood | object names | URDF/OBJ paths or globs (comma-separated).")] = "train",
    episodes: Annotated[int, typer.Option(min=1, help="Number of demos (failed ones are kept, flagged).")] = 10,
    seed: Annotated[int, typer.Option(help="Collection seed: demo i depends only on (seed, i).")] = 0,
    out: Annotated[Path, typer.Option(help="Output DESIGN §3 HDF5 file.")] = Path("demos.hdf5"),
    dart: Annotated[bool, typer.Option(
        "--dart/--no-dart", help="DART noise at steps 5-13 (labels stay the expert's).")] = False,
    workers: Annotated[int, typer.Option(min=1, help="Worker processes (output does not depend on it).")] = 1,
    depth: Annotated[bool, typer.Option("--depth/--no-depth", help="Also store depth images.")] = False,
    image_size: Annotated[int, typer.Option(min=16, max=512, help="Square image side in pixels.")] = 96,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
    expert: Annotated[str, typer.Option(
        help="deadline (GA-DDPG's 20-step planner) | capped (the earlier per-step-capped expert).")] = "deadline",
):
    """Collect scripted-expert grasping demonstrations in the bundled PyBullet benchmark."""
    from spartn.data import validate as validate_file
    from spartn.sim.collect import collect as run_collect
    from spartn.sim.expert import EXPERTS

    if expert not in EXPERTS:
        raise SpartnInputError(f"--expert {expert!r}: choose one of {', '.join(EXPERTS)}")
    objs = _objects_or_fail(objects)
    path = run_collect(objs, episodes, seed, out, dart=dart, workers=workers,
                       image_size=image_size, depth=depth, quiet=quiet, expert=expert)
    s = validate_file(path)
    rate = "unknown" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f}%"
    typer.echo(f"wrote {path}: {s['demos']} demos, {s['steps']} steps, expert success {rate}")


@app.command("eval")
def eval_cmd(
    policy: Annotated[str, typer.Option(help="expert | random | a policy checkpoint path.")] = "expert",
    objects: Annotated[str, typer.Option(
        help="train | heldout-id | heldout-ood | names | paths/globs.")] = "heldout-ood",
    trials: Annotated[int, typer.Option(min=1, help="Trials per object.")] = 10,
    seed: Annotated[int, typer.Option(help="Evaluation seed (scene seeds derive from seed, object, trial).")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder (results.json, videos/).")] = Path("eval"),
    videos: Annotated[int, typer.Option(min=0, help="Save the first K rollouts as mp4.")] = 0,
    workers: Annotated[int, typer.Option(min=1, help="Worker processes.")] = 1,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
):
    """Closed-loop evaluation: success rate per object, written to OUT/results.json and printed as a table."""
    from rich.console import Console

    from spartn.eval.rollout import evaluate, results_table

    if policy not in ("expert", "random") and not Path(policy).exists():
        raise SpartnInputError(f"--policy {policy!r}: not expert, random, nor an existing checkpoint")
    objs = _objects_or_fail(objects)
    results = evaluate(policy, objs, trials, seed, out, videos=videos, workers=workers, quiet=quiet)
    results["objects"] = objects
    Console().print(results_table(results, title=f"{policy} on {objects} ({trials} trials/object, seed {seed})"))
    typer.echo(f"success rate: {100 * results['success_rate']:.1f}% ({out / 'results.json'})")


@bench_app.command("collect")
def bench_collect(
    episodes: Annotated[int, typer.Option(min=1, help="Episodes to collect.")] = 20,
    workers: Annotated[int, typer.Option(min=1, help="Worker processes.")] = 1,
    objects: Annotated[str, typer.Option(help="Object set.")] = "train",
    dart: Annotated[bool, typer.Option("--dart/--no-dart")] = False,
    seed: Annotated[int, typer.Option()] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
):
    """Time demonstration collection: episodes/s and render ms/frame (measured, on this machine)."""
    import tempfile
    import time

    import numpy as np

    from spartn.sim.collect import collect as run_collect
    from spartn.sim.scene import GraspScene, SceneConfig

    objs = _objects_or_fail(objects)
    with GraspScene(SceneConfig()) as scene:
        scene.reset(objs[0], seed)
        scene.observe()
        t0 = time.perf_counter()
        for _ in range(20):
            scene.observe()
        obs_ms = (time.perf_counter() - t0) / 20 * 1e3
        T = scene.ee_pose() @ scene.T_ee_cam
        t0 = time.perf_counter()
        for _ in range(20):
            scene.render_wrist(T)
        oracle_ms = (time.perf_counter() - t0) / 20 * 1e3
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path = run_collect(objs, episodes, seed, Path(tmp) / "bench.hdf5", dart=dart, workers=workers, quiet=True)
        wall = time.perf_counter() - t0
        from spartn.data import load_demos

        demos, _ = load_demos(path, images=False)
    steps = sum(len(d) for d in demos)
    result = {
        "episodes": episodes, "workers": workers, "dart": dart, "wall_s": round(wall, 2),
        "episodes_per_s": round(episodes / wall, 3), "steps_per_s": round(steps / wall, 1),
        "success_rate": float(np.mean([bool(d.success) for d in demos])),
        "observe_ms": round(obs_ms, 2), "render_wrist_ms": round(oracle_ms, 2),
        "projected_200_demos_s": round(200 / (episodes / wall), 1),
    }
    if as_json:
        typer.echo(json.dumps(result))
    else:
        for k, v in result.items():
            typer.echo(f"{k}: {v}")
# --- end sim ---

# ------------------------------------------------------------------------------------- nerf (issue 4)
# --- nerf commands ---
def _nerf_config(steps_budget: int | None, holdout: int, seed: int):
    from spartn.nerf import FieldConfig

    kw = {"holdout_every": holdout, "seed": seed}
    if steps_budget is not None:
        kw["steps"] = steps_budget
    return FieldConfig(**kw)


@app.command("fit-nerf")
def fit_nerf(
    dataset: Annotated[Path | None, typer.Argument(help="A DESIGN §3 dataset (omit with --transforms).")] = None,
    demos: Annotated[str | None, typer.Option(help="Demo indices, e.g. 0-9 or 1,4 (default all).")] = None,
    out: Annotated[Path, typer.Option(help="Output folder (dataset) or field file (--transforms).")] = Path("nerfs"),
    transforms: Annotated[Path | None, typer.Option(help="A nerfstudio/instant-ngp transforms.json.")] = None,
    workers: Annotated[int, typer.Option(help="Local processes (each fit gets cpu_count/workers threads).")] = 1,
    ray: Annotated[str | None, typer.Option("--ray", help="Run on Ray: 'local' or a cluster ADDRESS.")] = None,
    device: Annotated[str | None, typer.Option(help="cpu, cuda, cuda:1 … (default: CUDA if available).")] = None,
    steps: Annotated[str | None, typer.Option(help="Demo step range A-B to train on (default: static window).")] = None,
    iters: Annotated[int | None, typer.Option(help="Optimisation steps per field (default FieldConfig.steps).")] = None,
    holdout: Annotated[int, typer.Option(help="Hold out every k-th static-window frame for audit-nerf (0: none).")] = 0,
    threads: Annotated[int | None, typer.Option(help="torch threads per fit (default cpu_count/workers).")] = None,
    seed: Annotated[int, typer.Option(help="Training seed.")] = 0,
    refit: Annotated[bool, typer.Option("--refit", help="Refit and save over fields in --out that were fitted on "
                                        "other inputs (default: refuse them).")] = False,
    quiet: Annotated[bool, typer.Option(help="No progress bars.")] = False,
):
    """Fit one radiance field per demo (Alg. 1 line 4), cached per demo; or one field from a transforms.json."""
    config = _nerf_config(iters, holdout, seed)
    if transforms is not None:
        from spartn.data.transforms_json import read_transforms
        from spartn.nerf import fit

        views = read_transforms(transforms)
        if threads:
            import torch

            torch.set_num_threads(threads)
        field = fit(views.images, views.T_nerf_cam, views.K, views.mask, config, device=device, quiet=quiet)
        path = field.save(out if out.suffix else out.with_suffix(".field"))
        typer.echo(f"wrote {path} ({field.info['fit_seconds']:.1f} s, train PSNR {field.info['train_psnr']:.1f} dB)")
        return
    if dataset is None:
        raise SpartnInputError("give a dataset file or --transforms")
    from spartn.data import StaleArtefactError
    from spartn.nerf import fit_many

    step_list = parse_range(steps)
    try:
        paths = fit_many(dataset, parse_range(demos), out, config, workers=workers, ray_address=ray, quiet=quiet,
                         device=device, steps=step_list, threads=threads, refit=refit)
    except StaleArtefactError as err:
        raise SpartnInputError(f"{err}; use --refit or another --out") from None
    done = list(paths.actions.values())
    typer.echo(f"{len(paths)} fields in {out}: {done.count('fitted')} fitted, {done.count('refitted')} refitted "
               f"(other settings or --refit), {done.count('reused')} reused")


@app.command("render-nerf")
def render_nerf(
    field: Annotated[Path, typer.Argument(help="A .field file from fit-nerf.")],
    transforms: Annotated[Path, typer.Option(help="transforms.json whose frame poses to render.")],
    out: Annotated[Path, typer.Option(help="Output folder: one PNG per frame, named as the frame.")] = Path("renders"),
    device: Annotated[str | None, typer.Option(help="cpu, cuda … (default: CUDA if available).")] = None,
):
    """Render every frame pose of a transforms.json into OUT under the frame's file name (nerfstudio eval)."""
    import os

    import imageio.v3 as iio

    from spartn.data.transforms_json import read_transforms
    from spartn.nerf import Field, render

    if not field.exists():
        raise SpartnInputError(f"{field}: no such field file")
    views = read_transforms(transforms, load_images=False)
    f = Field.load(field, device=device)
    meta = json.loads((transforms if transforms.is_file() else transforms / "transforms.json").read_text())
    H, W = int(meta.get("h", round(2 * views.K[1, 2]))), int(meta.get("w", round(2 * views.K[0, 2])))
    rgb, _ = render(f, views.T_nerf_cam, views.K, H, W)
    out.mkdir(parents=True, exist_ok=True)
    for name, img in zip(views.names, rgb, strict=True):
        target = out / (name if Path(name).suffix else f"{name}.png")
        tmp = target.with_name(f".{target.stem}.tmp-{os.getpid()}{target.suffix}")
        iio.imwrite(tmp, img)
        os.replace(tmp, target)
    typer.echo(f"wrote {len(rgb)} images to {out}")


@app.command("audit-nerf")
def audit_nerf(
    dataset: Annotated[Path, typer.Argument(help="The dataset the fields were fitted on.")],
    nerfs: Annotated[Path, typer.Option(help="Folder of demo_<i>.field files.")],
    demos: Annotated[str | None, typer.Option(help="Demo indices (default: every field present).")] = None,
    floor: Annotated[float, typer.Option(help="Flag fields below this PSNR (dB).")] = 25.0,
    alpha: Annotated[float, typer.Option(help="Rotation bound α (rad) of the perturbations.")] = 0.2,
    beta: Annotated[float, typer.Option(help="Translation bound β (m) of the perturbations.")] = 0.003,
    device: Annotated[str | None, typer.Option(help="cpu, cuda … (default: CUDA if available).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
):
    """PSNR/SSIM of each field on held-out frames and at SPARTN perturbations vs the oracle; writes audit.json."""
    from spartn.nerf.audit import audit_fields

    report = audit_fields(dataset, nerfs, parse_range(demos), alpha=alpha, beta=beta, psnr_floor=floor,
                          device=device)
    if as_json:
        typer.echo(json.dumps(report))
        return

    def fmt(v):
        return "-" if v is None else f"{v:.2f}"

    for r in report["fields"]:
        typer.echo(f"{r['demo']}: held-out PSNR {fmt(r.get('psnr_heldout'))} SSIM {fmt(r.get('ssim_heldout'))}, "
                   f"perturbed PSNR {fmt(r.get('psnr_perturbed'))} SSIM {fmt(r.get('ssim_perturbed'))} "
                   f"(observed pixels only {fmt(r.get('psnr_perturbed_observed'))}, "
                   f"without far-plane pixels {fmt(r.get('psnr_perturbed_near'))})"
                   + ("  FLAGGED" if r["flagged"] else ""))
    typer.echo(f"mean: held-out {fmt(report['psnr_heldout_mean'])} dB, perturbed {fmt(report['psnr_perturbed_mean'])}"
               f" dB; {len(report['flagged'])} flagged below {floor} dB; wrote {nerfs / 'audit.json'}")


@bench_app.command("nerf")
def bench_nerf_cmd(
    demos: Annotated[int, typer.Option(help="Benchmark demos to fit.")] = 10,
    data: Annotated[Path | None, typer.Option(help="Use this dataset instead of collecting demos.")] = None,
    iters: Annotated[int | None, typer.Option(help="Optimisation steps per field.")] = None,
    threads: Annotated[int | None, typer.Option(help="torch threads (default: torch's choice).")] = None,
    device: Annotated[str | None, typer.Option(help="cpu, cuda … (default: CUDA if available).")] = None,
    seed: Annotated[int, typer.Option(help="Collection and training seed.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """Fit time, held-out/perturbed PSNR+SSIM and batched render speed of demo fields."""
    from spartn.nerf.audit import bench_nerf

    result = bench_nerf(demos, data=data, config=_nerf_config(iters, 4, seed), device=device, threads=threads,
                        seed=seed, quiet=False)
    if as_json:
        typer.echo(json.dumps(result))
        return
    for k, v in result.items():
        if k not in ("config", "fit_seconds"):
            typer.echo(f"{k}: {v}")
# --- end nerf ---

# --------------------------------------------------------------------------------- augment (issue 5)
# --- augment commands ---
@app.command()
def augment(
    data: Annotated[Path, typer.Argument(help="Source demonstrations (DESIGN §3; never modified).")],
    out: Annotated[Path, typer.Option(help="Augmented HDF5 to write.")] = Path("aug.hdf5"),
    synth: Annotated[str, typer.Option(help="Synthesizer: nerf | homography | oracle.")] = "nerf",
    n_aug: Annotated[int, typer.Option(help="Augmented samples per step (N_aug).")] = 100,
    alpha: Annotated[str, typer.Option(
        help="Rotation bound α, radians (sim 0.2, real 0.05), or auto: --noise-multiple × the demos' p90 "
             "rotation per step.")] = "0.2",
    beta: Annotated[str, typer.Option(
        help="Translation bound β, metres (sim 0.003, real 0.0004), or auto (as --alpha auto).")] = "0.003",
    noise_multiple: Annotated[float, typer.Option(help="c of --alpha/--beta auto (c × p90 per step).")] = 1.0,
    steps: Annotated[str, typer.Option(help="Inclusive window A-B, or 'static' (before the gripper closes).")] = "5-13",
    demos: Annotated[str | None, typer.Option(help="Demo indices, e.g. 0-9 (default all).")] = None,
    nerfs: Annotated[Path | None, typer.Option(
        help="Field folder, read and written: these demos' fields are reused, missing ones fitted and saved.")] = None,
    refit: Annotated[bool, typer.Option("--refit", help="Refit and save over fields in --nerfs that were fitted "
                                        "on other inputs (default: refuse them).")] = False,
    poses: Annotated[str, typer.Option(help="Camera poses for the NeRF: calibration | colmap.")] = "calibration",
    fallback: Annotated[str | None, typer.Option(help="With --poses colmap: 'calibration' on COLMAP failure.")] = None,
    renderer: Annotated[str, typer.Option(
        help="NeRF renderer: splat (baked points, holes ray-marched; fast) or volume (every pixel).")] = "splat",
    fill: Annotated[str, typer.Option(
        help="Homography: out-of-view pixels black (default) or edge (nearest edge pixel repeated).")] = "black",
    seed: Annotated[int, typer.Option(help="Seed of NoiseDist.")] = 0,
    pivot: Annotated[str, typer.Option(
        help="Frame ε acts in: ee (the recorded end-effector), cam (camera centre), hand (the benchmark's panda "
             "hand, 10.5 cm behind the fingertips, the paper's), or x,y,z metres in the ee frame.")] = "ee",
    label: Annotated[str, typer.Option(
        help="Corrective label rule: paper (Eq. 6, one step back), future (the demo pose --label-k steps ahead) "
             "or deadline (the correction spread over the demo's steps left).")] = "paper",
    label_k: Annotated[int, typer.Option(help="K of --label future.")] = 3,
    workers: Annotated[int, typer.Option(help="Local worker processes.")] = 1,
    ray: Annotated[str | None, typer.Option(help="'local' or a Ray address: one task per demo.")] = None,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
):
    """Algorithm 1: perturb, label, render, splice and write N_aug samples per step of each demo's window."""
    from spartn.augment import AugmentParams
    from spartn.augment import augment as run_augment

    if synth not in ("nerf", "homography", "oracle"):
        raise SpartnInputError(f"--synth {synth!r}: choose nerf, homography or oracle")
    if poses not in ("calibration", "colmap"):
        raise SpartnInputError(f"--poses {poses!r}: choose calibration or colmap")
    if renderer not in ("splat", "volume"):
        raise SpartnInputError(f"--renderer {renderer!r}: choose splat or volume")
    if fill not in ("black", "edge"):
        raise SpartnInputError(f"--fill {fill!r}: choose black or edge")
    import json as _json

    from spartn.augment.noise import resolve_noise

    def bound(name: str, text: str):
        if text == "auto":
            return text
        try:
            value = float(text)
        except ValueError:
            raise SpartnInputError(f"--{name} {text!r}: a number or auto") from None
        if value < 0:
            raise SpartnInputError(f"--{name} must be ≥ 0, got {text}")
        return value

    if n_aug < 1:
        raise SpartnInputError("--n-aug must be ≥ 1")
    alpha_v, beta_v = bound("alpha", alpha), bound("beta", beta)
    try:
        alpha_v, beta_v, noise_record = resolve_noise(data, alpha_v, beta_v, noise_multiple)
    except ValueError as err:
        raise SpartnInputError(str(err)) from None
    if noise_record:
        typer.echo(f"noise from the demos' p90 step × {noise_multiple:g}: α = {alpha_v:.4f} rad, β = {beta_v:.4f} m")
    window = None
    if steps != "static":
        rng_steps = parse_range(steps)
        window = (min(rng_steps), max(rng_steps))
    try:
        params = AugmentParams(synthesizer=synth, n_aug=n_aug, alpha=alpha_v, beta=beta_v, steps=window, seed=seed,
                               pivot=pivot, label=label, label_k=label_k,
                               noise_auto=_json.dumps(noise_record) if noise_record else "")
    except ValueError as e:
        raise SpartnInputError(f"--pivot/--label: {e}") from None
    from spartn.data import StaleArtefactError

    kwargs = {"nerf_dir": nerfs, "poses": poses, "fallback": fallback, "renderer": renderer, "fill": fill,
              "refit": refit}
    try:
        s = run_augment(data, out, params, demos=parse_range(demos), synth_kwargs=kwargs, workers=workers,
                        ray_address=ray, quiet=quiet)
    except StaleArtefactError as err:
        raise SpartnInputError(f"{err}; use --refit or point --nerfs elsewhere") from None
    fps = f"{s['frames_per_second']:.0f}" if s["frames_per_second"] else "n/a"
    typer.echo(f"wrote {s['out']}: {s['samples']} samples from {s['demos']} demos ({s['skipped']} resumed), "
               f"{100 * s['clipped_fraction']:.2f}% of actions clipped, {fps} frames/s")
    if synth == "nerf" and s["skipped"] < s["demos"]:  # what this run did with the fields it needed
        n = s["fields"]
        typer.echo(f"fields in {nerfs}: {n.get('fitted', 0)} fitted and saved, "
                   + (f"{n['refitted']} refitted and saved, " if n.get("refitted") else "")
                   + f"{n.get('reused', 0)} reused" if nerfs is not None else
                   f"fields: {n.get('unsaved', 0)} fitted, not kept (give --nerfs DIR to save and reuse them)")


@app.command("show-aug")
def show_aug(
    aug: Annotated[Path, typer.Argument(help="An augmented set written by `spartn augment`.")],
    source: Annotated[Path, typer.Option(help="Its source demonstrations.")] = ...,
    demo: Annotated[int, typer.Option(help="Demo index.")] = 0,
    out: Annotated[Path, typer.Option(help="PNG to write.")] = Path("aug_grid.png"),
    samples: Annotated[int, typer.Option(help="Augmented samples per row.")] = 4,
    oracle: Annotated[bool | None, typer.Option(
        "--oracle/--no-oracle",
        help="Add the simulator's render at the same poses (default: when the demo records a sim scene).")] = None,
):
    """Grid of original view, perturbed renders (with the corrective translation arrow) and oracle renders."""
    from spartn.augment.figures import show_augmented

    typer.echo(f"wrote {show_augmented(aug, source, demo, out, samples=samples, oracle=oracle)}")


@bench_app.command("augment")
def bench_augment(
    data: Annotated[Path | None, typer.Option(help="Benchmark demos (default: collect 2 with the simulator).")] = None,
    demos: Annotated[int, typer.Option(help="Demos to augment.")] = 2,
    n_aug: Annotated[int, typer.Option(help="N_aug.")] = 20,
    synths: Annotated[str, typer.Option(help="Comma-separated synthesizers.")] = "homography,oracle,nerf",
    renderer: Annotated[str, typer.Option(help="NeRF renderer: splat (baked points) | volume.")] = "splat",
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """Frames per second of each synthesizer (render + splice + label; NeRF fitting timed separately)."""
    from spartn.augment.bench import bench_augment as run_bench

    if renderer not in ("splat", "volume"):
        raise SpartnInputError(f"--renderer {renderer!r}: expected splat or volume")
    result = run_bench(data=data, demos=demos, n_aug=n_aug, synths=synths.split(","), renderer=renderer)
    typer.echo(json.dumps(result) if as_json else "\n".join(f"{k}: {v}" for k, v in result.items()))


# --- end augment ---

# ---------------------------------------------------------------------------------- policy (issue 6)
# --- policy commands ---
@app.command("train")
def train_cmd(
    data: Annotated[Path, typer.Option(help="Original demonstrations D (DESIGN §3).")],
    out: Annotated[Path, typer.Option(help="Run folder: checkpoint.pt, train_log.jsonl, loss_curve.png.")],
    aug: Annotated[Path | None, typer.Option(help="Augmented set D~, mixed 50/50 with D (§3.4).")] = None,
    encoder: Annotated[str, typer.Option(help="conv (App. D.1, CPU default) | resnet18 (App. C.1).")] = "conv",
    loss: Annotated[str, typer.Option(help="Pose loss: mse | point-matching.")] = "mse",
    steps: Annotated[int, typer.Option(help="Gradient steps.")] = 2000,
    batch: Annotated[int, typer.Option(help="Mini-batch size.")] = 64,
    lr: Annotated[float, typer.Option(help="Adam learning rate.")] = 5e-4,
    seed: Annotated[int, typer.Option(help="Seed (same seed, same weights).")] = 0,
    image_aug: Annotated[bool, typer.Option("--image-aug", help="Random crop + colour jitter.")] = False,
    weights: Annotated[Path | None, typer.Option(help="Local ResNet-18 ImageNet state dict (resnet18).")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue from OUT/checkpoint.pt.")] = False,
    device: Annotated[str | None, typer.Option(help="torch device (default cpu).")] = None,
    ckpt_every: Annotated[int, typer.Option(help="Checkpoint every K steps.")] = 1000,
    proprio: Annotated[bool, typer.Option("--proprio", help="Also feed T_world_ee to the head.")] = False,
    time_input: Annotated[bool, typer.Option("--time-input/--no-time-input",
                                             help="Feed the remaining time max(H - t, 1)/H to the head.")] = False,
    horizon: Annotated[int, typer.Option(help="H of the time input (GA-DDPG: 20 steps).")] = 20,
    threads: Annotated[int, typer.Option(help="torch threads while training (0: torch's default).")] = 1,
    ema: Annotated[float, typer.Option(help="EMA decay of the weights per step (0 = off; e.g. 0.999).")] = 0.0,
    lr_schedule: Annotated[str, typer.Option(help="constant | cosine (decays to 0 at --steps).")] = "constant",
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
):
    """Behaviour cloning on D (∪ D~): Algorithm 1 line 19. Prints the checkpoint path and final losses."""
    from spartn.policy import TrainConfig, train

    for path in (data, aug, weights):
        if path is not None and not path.exists():
            raise SpartnInputError(f"{path}: no such file")
    try:
        cfg = TrainConfig(data=data, aug=aug, encoder=encoder, loss=loss, steps=steps, batch=batch, lr=lr, seed=seed,
                          out=out, image_aug=image_aug, weights=weights, resume=resume, device=device,
                          quiet=quiet, ckpt_every=ckpt_every, proprio=proprio, time_input=time_input,
                          horizon=horizon, threads=threads or None, ema=ema, lr_schedule=lr_schedule)
        ckpt = train(cfg)
    except ValueError as err:
        if type(err).__name__ == "DatasetError":
            raise
        raise SpartnInputError(str(err)) from None
    log = json.loads((out / "train_log.jsonl").read_text().splitlines()[-1])
    valid = log.get("valid_loss")
    typer.echo(f"wrote {ckpt}: step {log['step']}, train loss {log['loss']:.4f}"
               + (f", valid loss {valid:.4f}" if valid is not None else ""))


@app.command("policy-error")
def policy_error(
    checkpoint: Annotated[Path, typer.Argument(help="A policy checkpoint (or its run folder).")],
    data: Annotated[Path, typer.Option(help="Demonstrations to compare with (DESIGN §3), ideally unseen ones.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """Offline action error on a demo file: translation / rotation / gripper, normalised and decoded."""
    from spartn.policy import Policy
    from spartn.policy.offline import action_errors

    if not data.exists():
        raise SpartnInputError(f"{data}: no such file")
    r = action_errors(Policy.load(checkpoint), data)  # a bad checkpoint or dataset is one line (main)
    if as_json:
        typer.echo(json.dumps(r))
        return
    typer.echo(f"{r['frames']} frames: |Δ| translation {r['translation_abs_error']:.4f} "
               f"({1000 * r['translation_error_m']:.1f} mm), rotation {r['rotation_abs_error']:.4f} "
               f"({math.degrees(r['rotation_error_rad']):.2f}°), gripper disagreement "
               f"{100 * r['gripper_disagreement']:.1f} %")


@app.command("dagger")
def dagger_cmd(
    data: Annotated[Path, typer.Option(help="Expert demonstrations to start from (DESIGN §3).")],
    out: Annotated[Path, typer.Option(help="Run folder (round_<r>/ checkpoints, aggregated data).")] = Path(
        "runs/dagger"),
    objects: Annotated[str, typer.Option(help="Objects to roll out on: train | heldout-id | paths.")] = "train",
    rounds: Annotated[int, typer.Option(help="DAgger rounds after the initial BC policy.")] = 2,
    episodes_per_round: Annotated[int, typer.Option(help="Policy rollouts relabelled per round.")] = 10,
    steps: Annotated[int, typer.Option(help="BC steps per (re)training.")] = 2000,
    encoder: Annotated[str, typer.Option(help="conv | resnet18.")] = "conv",
    loss: Annotated[str, typer.Option(help="mse | point-matching.")] = "mse",
    batch: Annotated[int, typer.Option(help="Mini-batch size.")] = 64,
    lr: Annotated[float, typer.Option(help="Adam learning rate.")] = 5e-4,
    seed: Annotated[int, typer.Option(help="Seed of training and of the rollout scenes.")] = 0,
    init_policy: Annotated[Path | None, typer.Option(help="Start from this BC checkpoint instead of training.")] = None,
    time_input: Annotated[bool, typer.Option("--time-input/--no-time-input",
                                             help="Policies get the remaining time max(H - t, 1)/H.")] = False,
    horizon: Annotated[int, typer.Option(min=1, help="H of the time input.")] = 20,
    quiet: Annotated[bool, typer.Option(help="No progress bars.")] = False,
):
    """DAgger (the paper's online baseline): roll out, relabel with the expert, aggregate, retrain."""
    from spartn.sim.dagger import DaggerConfig, dagger

    if not data.exists():
        raise SpartnInputError(f"{data}: no such file")
    if rounds < 0 or episodes_per_round < 1:
        raise SpartnInputError("--rounds must be ≥ 0 and --episodes-per-round ≥ 1")
    if encoder not in ("conv", "resnet18") or loss not in ("mse", "point-matching"):
        raise SpartnInputError(f"--encoder {encoder!r} / --loss {loss!r}: choose conv|resnet18, mse|point-matching")
    if init_policy is not None and not init_policy.exists():
        raise SpartnInputError(f"{init_policy}: no such file")
    cfg = DaggerConfig(data=data, out=out, objects=objects, rounds=rounds, episodes_per_round=episodes_per_round,
                       steps=steps, encoder=encoder, loss=loss, batch=batch, lr=lr, seed=seed,
                       init_policy=init_policy, time_input=time_input, horizon=horizon, quiet=quiet)
    summary = dagger(cfg)
    for r in summary["rounds"]:
        rate = r.get("rollout_success")
        typer.echo(f"round {r['round']}: {r['dagger_samples']} relabelled samples"
                   + (f", rollout success {100 * rate:.0f}%" if rate is not None else ""))
    typer.echo(f"wrote {summary['checkpoint']}")


@bench_app.command("policy")
def bench_policy_cmd(
    encoder: Annotated[str, typer.Option(help="conv | resnet18.")] = "conv",
    image_size: Annotated[int, typer.Option(help="Square image size.")] = 96,
    checkpoint: Annotated[Path | None, typer.Option(help="Time this checkpoint instead of a fresh network.")] = None,
    act_calls: Annotated[int, typer.Option(help="Timed act() calls.")] = 200,
    train_steps: Annotated[int, typer.Option(help="Timed training steps (0: skip).")] = 20,
    batch: Annotated[int, typer.Option(help="Training batch.")] = 64,
    train_threads: Annotated[int, typer.Option(help="torch threads while training.")] = 1,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
):
    """Policy latency (act on 1 CPU thread; target ≤ 10 ms for conv at 96×96) and training steps/s."""
    from spartn.policy.bench import bench_policy

    if encoder not in ("conv", "resnet18"):
        raise SpartnInputError(f"--encoder {encoder!r}: choose conv or resnet18")
    r = bench_policy(encoder=encoder, image_size=image_size, act_calls=act_calls, train_steps=train_steps,
                     batch=batch, checkpoint=checkpoint, train_threads=train_threads)
    if as_json:
        typer.echo(json.dumps(r))
        return
    typer.echo(f"act: {r['act_ms_median']:.2f} ms median, {r['act_ms_p90']:.2f} ms p90 ({r['encoder']}, "
               f"{r['image_size'][0]}x{r['image_size'][1]}, 1 thread)")
    if "train_steps_per_s" in r:
        typer.echo(f"train: {r['train_steps_per_s']:.2f} steps/s at batch {r['train_batch']} "
                   f"({r['train_threads']} threads); loader {r['loader_samples_per_s']:.0f} samples/s")


# --- end policy ---

# ----------------------------------------------------------------------------------- poses (issue 7)
# --- poses commands ---
@app.command("poses")
def poses_cmd(
    file: Annotated[Path, typer.Argument(help="A DESIGN §3 dataset.")],
    demo: Annotated[int, typer.Option(help="Demo index.")] = 0,
    noise_mm: Annotated[float, typer.Option(help="Corrupt calibration centres by this many mm (verification).")] = 0.0,
    noise_deg: Annotated[float, typer.Option(help="Corrupt calibration rotations by this many degrees.")] = 0.0,
    matcher: Annotated[str, typer.Option(help="COLMAP matcher: sequential or exhaustive.")] = "sequential",
    upsample: Annotated[int, typer.Option(help="Upsample frames by this factor before SIFT.")] = 2,
    seed: Annotated[int, typer.Option(help="Seed of COLMAP and of the pose noise.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
):
    """COLMAP poses of one demo aligned to calibration (App. C.2): registered frames, beta, pose errors."""
    from spartn.data import load_demos
    from spartn.data.schema import demo_key
    from spartn.poses.colmap import MATCHERS
    from spartn.poses.report import pose_report

    if matcher not in MATCHERS:
        raise SpartnInputError(f"--matcher must be one of {', '.join(MATCHERS)}, got {matcher!r}")
    if noise_mm < 0 or noise_deg < 0:
        raise SpartnInputError("--noise-mm and --noise-deg must be >= 0")
    demos, meta = load_demos(file, [demo_key(demo)])
    r = pose_report(demos[0], meta.camera, meta.gripper_mask, noise_mm=noise_mm, noise_deg=noise_deg, seed=seed,
                    matcher=matcher, upsample=upsample, path=file)
    if as_json:
        typer.echo(json.dumps(r))
        return
    typer.echo(f"{file}: {r['demo']}: registered {r['registered']}/{r['frames']} frames, beta {r['beta']:.4g}, "
               f"centres {r['center_error_mm_mean']:.2f} mm, rotations {r['rotation_error_deg_mean']:.2f} deg "
               f"(calibration noise {noise_mm:g} mm / {noise_deg:g} deg)")


@app.command("estimate-mask")
def estimate_mask_cmd(
    file: Annotated[Path, typer.Argument(help="A DESIGN §3 dataset.")],
    out: Annotated[Path | None, typer.Option(help="Write the estimated mask as a PNG (255 = gripper).")] = None,
    demos: Annotated[str | None, typer.Option(help="Demo range, e.g. 0-9 (default all).")] = None,
    dilate: Annotated[int, typer.Option(help="Grow the estimated mask by this many pixels.")] = 1,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
):
    """Estimate the gripper mask from the frames (steady pixels while the scene moves); IoU vs the file's mask."""
    import os

    import numpy as np

    from spartn.poses.mask import estimate_mask_file

    if dilate < 0:
        raise SpartnInputError("--dilate must be >= 0")
    r = estimate_mask_file(file, parse_range(demos), dilate=dilate)
    if out is not None:
        import imageio.v3 as iio

        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f"{out.name}.tmp-{os.getpid()}.png")
        iio.imwrite(tmp, (np.asarray(r["mask"], bool) * 255).astype(np.uint8))
        os.replace(tmp, out)
    summary = {k: v for k, v in r.items() if k != "mask"} | {"out": None if out is None else str(out)}
    if as_json:
        typer.echo(json.dumps(summary))
        return
    typer.echo(f"{file}: estimated gripper mask from {r['frames']} frames of {r['demos']} demos: "
               f"{r['pixels']} px, IoU {r['iou']:.3f} with /spartn/gripper_mask ({r['reference_pixels']} px)"
               + (f"; wrote {out}" if out else ""))


@bench_app.command("poses")
def bench_poses_cmd(
    data: Annotated[Path | None, typer.Option(help="Benchmark demos (default: synthetic textured scenes).")] = None,
    demos: Annotated[str | None, typer.Option(help="Demo range of --data, e.g. 0-3.")] = None,
    synthetic: Annotated[int, typer.Option(help="Synthetic scenes when no --data.")] = 2,
    frames: Annotated[int, typer.Option(help="Frames per synthetic demo.")] = 14,
    scan: Annotated[int, typer.Option(help="Pre-demo scan views per synthetic demo (§5.1).")] = 0,
    noise_mm: Annotated[float, typer.Option(help="Calibration centre noise (mm).")] = 5.0,
    noise_deg: Annotated[float, typer.Option(help="Calibration rotation noise (degrees).")] = 1.0,
    nerf_steps: Annotated[int, typer.Option(help="Field training steps (0 = poses only).")] = 500,
    perturb: Annotated[int, typer.Option(help="SPARTN perturbations rendered per demo.")] = 16,
    matcher: Annotated[str, typer.Option(help="COLMAP matcher: sequential or exhaustive.")] = "sequential",
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
    device: Annotated[str | None, typer.Option(help="Torch device for the fields (default: auto).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
):
    """COLMAP vs exact vs noisy calibration poses: registration, centre error, NeRF PSNR on SPARTN perturbations."""
    from spartn.poses.report import bench_poses

    r = bench_poses(path=data, demos=parse_range(demos), n_synthetic=synthetic, n_frames=frames, n_scan=scan,
                    noise_mm=noise_mm, noise_deg=noise_deg, nerf_steps=nerf_steps, n_perturb=perturb, seed=seed,
                    matcher=matcher, device=device, quiet=not sys.stderr.isatty())
    if as_json:
        typer.echo(json.dumps(r))
        return
    m = r["mean"]
    line = (f"{r['source']}: {len(r['demos'])} demos, registered {100 * m['registered_fraction']:.0f}%, "
            f"centres {m['center_error_mm_mean']:.2f} mm, rotations {m['rotation_error_deg_mean']:.2f} deg")
    if "psnr_colmap" in m:
        line += (f"; PSNR exact {m['psnr_exact']:.2f} / colmap {m['psnr_colmap']:.2f} / "
                 f"noisy {m['psnr_noisy']:.2f} dB")
    typer.echo(line)
# --- end poses ---

# ----------------------------------------------------------------------------- experiments (issue 8)
# --- experiment commands ---
@app.command()
def experiment(
    profile: Annotated[str, typer.Argument(help="quick | paper-lite | paper, or a .toml path.")] = "quick",
    out: Annotated[Path | None, typer.Option(help="Run folder (default runs/<profile>).")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="Override: section.key=value.")] = None,
    force: Annotated[list[str] | None, typer.Option(help="Redo a stage: collect, nerf, augment, …")] = None,
    workers: Annotated[int | None, typer.Option(help="Local worker processes (default: the profile's).")] = None,
    ray: Annotated[str | None, typer.Option(help="'local' or a Ray address for NeRF/augment/train/eval jobs.")] = None,
    quiet: Annotated[bool, typer.Option(help="No progress output.")] = False,
):
    """Run (or resume) the whole pipeline of a profile and print the results table (Table 1 layout)."""
    from spartn.experiments import run_experiment

    try:
        run_out = out or Path("runs") / Path(profile).stem
        run_experiment(profile, run_out, overrides=set_ or [], force=force or (), workers=workers,
                       ray_address=ray, quiet=quiet)
    except ValueError as err:
        if type(err) is not ValueError:
            raise
        raise SpartnInputError(str(err)) from None
    typer.echo((run_out / "results.md").read_text())
    typer.echo(f"report: {run_out / 'results.md'}, {run_out / 'results.json'}, {run_out / 'report'}/")


# --- end experiment ---


def main() -> None:
    """Entry point: run the app, turning input errors into one line and exit code 2 (no traceback).

    The parser's own usage errors (a bad flag value, an unknown option) are one ``error:`` line too, instead of
    typer's boxed message; ``--help`` and a bare ``spartn`` still print the full help.
    """
    try:  # typer >= 0.2x ships its own copy of click
        from typer._click.exceptions import ClickException, NoArgsIsHelpError
    except ImportError:  # pragma: no cover - older typer on the real click
        from click.exceptions import ClickException, NoArgsIsHelpError

    from spartn.data.schema import DatasetError, StaleArtefactError
    from spartn.policy.inference import CheckpointError

    try:
        code = app(standalone_mode=False)
    except NoArgsIsHelpError as err:  # `spartn`, `spartn bench`: the help, as before
        err.show()
        sys.exit(err.exit_code)
    except ClickException as err:
        ctx = getattr(err, "ctx", None)
        hint = f" (see {ctx.command_path} --help)" if ctx is not None else ""
        typer.echo(f"error: {err.format_message()}{hint}", err=True)
        sys.exit(2)
    except typer.Abort:
        typer.echo("error: aborted", err=True)
        sys.exit(1)
    except (DatasetError, SpartnInputError, CheckpointError, StaleArtefactError) as err:
        typer.echo(f"error: {err}", err=True)
        sys.exit(2)
    except FileNotFoundError as err:
        typer.echo(f"error: {err.filename or err}: no such file", err=True)
        sys.exit(2)
    if isinstance(code, int) and code:
        sys.exit(code)


if __name__ == "__main__":
    main()
