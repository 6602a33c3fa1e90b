"""Radiance-field commands (issue 4): fit-nerf, render-nerf, audit-nerf."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from spartn.atomic import atomic_path
from spartn.cli.common import SpartnInputError, app, parse_range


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
    scan: Annotated[bool, typer.Option("--scan/--no-scan", help="Also train on each demo's pre-demo scan views "
                                       "(collect --scan K), where it has them.")] = True,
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
                         device=device, steps=step_list, threads=threads, refit=refit, scan=scan)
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
        with atomic_path(target, suffix=target.suffix) as tmp:
            iio.imwrite(tmp, img)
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
    from spartn.bench.nerf import audit_fields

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
