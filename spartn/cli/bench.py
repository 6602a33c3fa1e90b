"""``spartn bench …``: benchmarks that print measured numbers (collect, nerf, augment, policy, poses), and ``cost``:
what a profile costs at those numbers."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from spartn.cli.common import SpartnInputError, bench_app, parse_range
from spartn.cli.nerf import _nerf_config
from spartn.cli.sim import _scene_or_fail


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
    from spartn.bench.collect import bench_collect as run_bench

    result = run_bench(_scene_or_fail(objects)[0], episodes, seed, dart=dart, workers=workers)
    if as_json:
        typer.echo(json.dumps(result))
    else:
        for k, v in result.items():
            typer.echo(f"{k}: {v}")


@bench_app.command("nerf")
def bench_nerf_cmd(
    demos: Annotated[int, typer.Option(help="Benchmark demos to fit.")] = 10,
    data: Annotated[Path | None, typer.Option(help="Use this dataset instead of collecting demos.")] = None,
    iters: Annotated[int | None, typer.Option(help="Optimisation steps per field.")] = None,
    threads: Annotated[int | None, typer.Option(help="torch threads (default: torch's choice).")] = None,
    device: Annotated[str | None, typer.Option(help="cpu, cuda … (default: CUDA if available).")] = None,
    seed: Annotated[int, typer.Option(help="Collection and training seed.")] = 0,
    scan: Annotated[int, typer.Option(min=0, max=25, help="Collect the demos with K pre-demo scan views (paper §5.1) "
                                      "and report each field with and without them (without --data).")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """Fit time, held-out/perturbed PSNR+SSIM and batched render speed of demo fields."""
    from spartn.bench.nerf import bench_nerf

    if scan and data is not None:
        raise SpartnInputError("--scan collects the demos: drop --data (a dataset with scan views is benched with "
                               "and without them as it is)")
    result = bench_nerf(demos, data=data, config=_nerf_config(iters, 4, seed), device=device, threads=threads,
                        seed=seed, quiet=False, scan=scan)
    if as_json:
        typer.echo(json.dumps(result))
        return
    for k, v in result.items():
        if k not in ("config", "fit_seconds"):
            typer.echo(f"{k}: {v}")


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
    from spartn.bench.augment import bench_augment as run_bench

    if renderer not in ("splat", "volume"):
        raise SpartnInputError(f"--renderer {renderer!r}: expected splat or volume")
    result = run_bench(data=data, demos=demos, n_aug=n_aug, synths=synths.split(","), renderer=renderer)
    typer.echo(json.dumps(result) if as_json else "\n".join(f"{k}: {v}" for k, v in result.items()))


@bench_app.command("labels")
def bench_labels_cmd(
    data: Annotated[Path | None, typer.Option(help="Simulator demos (default: collect --demos of them).")] = None,
    demos: Annotated[int, typer.Option(min=1, help="Demos to label.")] = 8,
    n_aug: Annotated[int, typer.Option(min=1, help="Perturbations per step (N_aug).")] = 8,
    alpha: Annotated[float, typer.Option(min=0.0, help="Rotation bound α (rad).")] = 0.2,
    beta: Annotated[float, typer.Option(min=0.0, help="Translation bound β (m).")] = 0.003,
    rules: Annotated[str, typer.Option(help="Comma-separated label rules; 'expert' adds the agreement columns.")]
    = "paper,future,deadline,expert",
    label_k: Annotated[int, typer.Option(min=1, help="future's K.")] = 3,
    steps: Annotated[str, typer.Option(help="Inclusive window A-B, or 'static' (before the gripper closes).")] = "5-13",
    seed: Annotated[int, typer.Option(help="Noise (and collection) seed.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """What each corrective label rule asks for, and its distance to the expert's re-plan at the perturbed pose."""
    from spartn.bench.labels import bench_labels

    names = tuple(r.strip() for r in rules.split(",") if r.strip())
    window = None
    if steps != "static":
        rng_steps = parse_range(steps)
        window = (min(rng_steps), max(rng_steps))
    try:
        result = bench_labels(data=data, demos=demos, n_aug=n_aug, alpha=alpha, beta=beta, rules=names,
                              label_k=label_k, steps=window, seed=seed)
    except ValueError as e:
        raise SpartnInputError(str(e)) from None
    if as_json:
        typer.echo(json.dumps(result))
        return
    typer.echo(f"{result['samples_per_rule']} labels per rule ({result['demos']} demos × steps {result['steps']} × "
               f"N_aug {n_aug}), α {alpha} rad, β {beta} m; demos' own actions: rotation "
               f"{result['demo_actions']['rotation_deg']['median']}° median, translation "
               f"{result['demo_actions']['translation_mm']['median']} mm median")
    typer.echo("rule | rotation ° (median, p90) | translation mm (median, p90) | clipped | vs expert: rotation ° "
               "(mean, median) | translation mm (mean, median)")
    for rule, r in result["rules"].items():
        vs = r.get("vs_expert")
        tail = (f"{vs['rotation_deg']['mean']}, {vs['rotation_deg']['median']} | {vs['translation_mm']['mean']}, "
                f"{vs['translation_mm']['median']}") if vs else "-"
        typer.echo(f"{rule} | {r['rotation_deg']['median']}, {r['rotation_deg']['p90']} | "
                   f"{r['translation_mm']['median']}, {r['translation_mm']['p90']} | {r['clipped']:.1%} | {tail}")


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
    from spartn.bench.policy import bench_policy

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


@bench_app.command("memory")
def bench_memory_cmd(
    multiples: Annotated[str, typer.Option(help="Augmented-set sizes, as multiples of --base-samples.")] = "1,10",
    base_samples: Annotated[int, typer.Option(min=100, help="Augmented samples at multiple 1.")] = 2000,
    image_size: Annotated[int, typer.Option(min=8, help="Square image size.")] = 96,
    steps: Annotated[int, typer.Option(min=1, help="BC steps trained per size.")] = 30,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """Training memory (heap, mapped file pages, peak) against the augmented set's size: D̃ streams from disk."""
    from spartn.bench.memory import bench_memory

    try:
        ms = [int(m) for m in multiples.split(",")]
        if not ms or min(ms) < 1:
            raise ValueError
    except ValueError:
        raise SpartnInputError(f"--multiples {multiples!r}: positive integers, e.g. 1,10") from None
    r = bench_memory(ms, base_samples, image_size, steps)
    if as_json:
        typer.echo(json.dumps(r))
        return
    for row in r["rows"]:
        a, t = row["after_load"], row["after_train"]
        typer.echo(f"x{row['multiple']}: {row['augmented_samples']} augmented samples ({row['images_mb']:.0f} MiB "
                   f"of images); after {r['train_steps']} steps heap (RssAnon) {t['RssAnon']:.0f} MiB "
                   f"({row['after_train_unreleased']['RssAnon']:.0f} before freed memory went back), cache pages "
                   f"{t['CacheRss']:.0f} MiB, peak RSS {t['VmHWM']:.0f} MiB; load {a['seconds']:.1f} s")


@bench_app.command("scan")
def bench_scan_cmd(
    ks: Annotated[str, typer.Option("--k", help="Scan sizes K to compare, e.g. 0,5,10,15,25.")] = "0,5,10,15,25",
    demos: Annotated[int, typer.Option(min=1, help="Benchmark demos.")] = 6,
    data: Annotated[Path | None, typer.Option(help="Simulator demos (default: collect --demos of them).")] = None,
    seed: Annotated[int, typer.Option(help="Collection and perturbation seed.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """Pre-demo scan coverage: the share of perturbed-view pixels no training view saw, per scan size K."""
    from spartn.bench.scan import bench_scan
    from spartn.sim.scan import check_scan_size

    k_list = parse_range(ks) or []
    try:
        for k in k_list:
            check_scan_size(k)
    except ValueError as err:
        raise SpartnInputError(f"--k {ks!r}: {err}") from None
    r = bench_scan(k_list, demos, data=data, seed=seed)
    if as_json:
        typer.echo(json.dumps(r))
        return
    for k in r["ks"]:
        typer.echo(f"K={k}: {r['scan_views_mean'][k]:.1f} views, unobserved "
                   f"{100 * r['unobserved_fraction_mean'][k]:.2f}% of perturbed-view pixels, "
                   f"{r['scan_seconds_mean'][k]:.2f} s per demo")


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
    from spartn.bench.poses import bench_poses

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


@bench_app.command("cost")
def bench_cost_cmd(
    profile: Annotated[str, typer.Option(help="Profile name (quick, paper-lite, paper, …) or a .toml file.")] = "paper",
    units: Annotated[Path | None, typer.Option(help="Measured per-unit costs (default: "
                                               "docs/runs/paper-cost/units.json).")] = None,
    overrides: Annotated[list[str] | None, typer.Option("--set", help="section.key=value, as `spartn experiment`.")]
    = None,
    gpu_check: Annotated[Path | None, typer.Option(help="A file holding scripts/gpu_check.sh's JSON line: its GPU "
                                                   "rates join the units.")] = None,
    cores: Annotated[int | None, typer.Option(min=1, help="Also print the wall hours on this many busy cores.")]
    = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """A profile's cost per stage (units, CPU core-hours, GPU-hours, disk, peak RAM) from measured unit costs."""
    from rich.console import Console
    from rich.table import Table

    from spartn.bench.cost import DEFAULT_UNITS, estimate, load_units, table_rows, units_from_gpu_check
    from spartn.experiments.config import load_profile

    path = units or DEFAULT_UNITS
    rates = load_units(path)
    if gpu_check is not None:
        try:
            lines = [ln for ln in gpu_check.read_text().splitlines() if ln.strip().startswith("{")]
            rates.update(units_from_gpu_check(json.loads(lines[-1])))
        except (OSError, IndexError, ValueError) as err:
            raise SpartnInputError(f"--gpu-check {gpu_check}: {err or 'no JSON line'}") from None
    try:
        config = load_profile(profile, overrides or [])
        result = estimate(config, rates)
    except (KeyError, ValueError) as err:
        if isinstance(err, SpartnInputError):
            raise
        raise SpartnInputError(f"--profile {profile}: {err}") from None
    result["units_file"] = str(path)
    if as_json:
        typer.echo(json.dumps(result))
        return
    table = Table(title=f"spartn bench cost: {result['profile']} ({path})")
    for col in ["stage", "units", "CPU core-hours", *([f"wall h on {cores} cores"] if cores else []), "GPU-hours",
                "disk", "peak RAM (1 process)"]:
        table.add_column(col, justify="left" if col in ("stage", "units") else "right")
    for row in table_rows(result, cores):
        table.add_row(*row)
    console = Console()
    console.print(table)
    for name, s in result["stages"].items():
        for note in s["notes"]:
            console.print(f"{name}: {note}")
    if result["missing"]:
        console.print("not measured: " + ", ".join(result["missing"]))
