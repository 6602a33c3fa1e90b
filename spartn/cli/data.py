"""Dataset commands (issues 2, 19): validate, info, export-transforms, export-lerobot, import-lerobot."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from spartn.cli.common import app, parse_range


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
    if s["scan_views"]:
        rows.append(("scan views", f"{s['scan_views']} (pre-demo scan, not samples)"))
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
    out: Annotated[Path, typer.Option(help="Output folder (transforms.json + images/ + masks/).")] = Path(
        "transforms"
    ),
    steps: Annotated[str, typer.Option(help=(
        "Demo steps to export: static (the static window: before the gripper first closes), all, or A-B / 1,4."
    ))] = "static",
):
    """Export one demo (and its scan views) as a nerfstudio/instant-ngp transforms.json folder (OpenGL c2w),
    the gripper mask as each frame's mask_path."""
    from spartn.data.transforms_json import export_demo

    chosen = steps if steps in ("static", "all") else parse_range(steps)
    path = export_demo(file, demo, out, steps=chosen)
    n = len(json.loads(path.read_text())["frames"])
    typer.echo(f"wrote {path} ({n} frames)")


@app.command("export-lerobot")
def export_lerobot_cmd(
    file: Annotated[Path, typer.Argument(help="A DESIGN §3 dataset (the demonstrations).")],
    out: Annotated[Path, typer.Option(help="Output folder: the LeRobot dataset root.")],
    repo_id: Annotated[str, typer.Option(help="The dataset's name, user/name (for LeRobotDataset and the Hub).")],
    aug: Annotated[Path | None, typer.Option(help="An augmented set made from FILE: its samples follow as "
                                             "episodes flagged is_augmented.")] = None,
    fps: Annotated[int, typer.Option(help="Control rate recorded as the dataset's fps.")] = 10,
    task: Annotated[str, typer.Option(help="Task string of every frame.")] = "grasp the object",
    video: Annotated[bool, typer.Option("--video", help="Store the wrist view as AV1 video (lossy) instead of "
                                        "PNG images.")] = False,
):
    """Write FILE (and --aug) as a LeRobot dataset (LeRobot's own library, the [lerobot] extra)."""
    from spartn.data.lerobot import export_lerobot

    r = export_lerobot(file, out, repo_id, aug_path=aug, fps=fps, task=task, video=video)
    typer.echo(f"wrote {out}: {r['episodes']} episodes, {r['frames']} frames "
               f"({r['augmented_episodes']} augmented episodes, {r['augmented_frames']} frames)")


@app.command("import-lerobot")
def import_lerobot_cmd(
    folder: Annotated[Path, typer.Argument(help="A local LeRobot dataset root (meta/info.json, data/ …).")],
    out: Annotated[Path, typer.Option(help="Output DESIGN §3 file.")],
    camera_info: Annotated[Path | None, typer.Option(help=(
        "Calibration JSON: T_ee_cam (4x4, OpenCV), K (3x3), height, width, optional gripper_mask PNG "
        "(non-zero = gripper). Not needed for a set export-lerobot wrote."))] = None,
    image_key: Annotated[str, typer.Option(help="The wrist-camera feature.")] = "observation.images.wrist",
    state_key: Annotated[str, typer.Option(help=(
        "Feature holding T_world_ee as x, y, z, qx, qy, qz, qw, then 0-2 gripper entries."))] = "observation.state",
    actions: Annotated[str, typer.Option(help=(
        "dataset: take `action` as spartn's normalised 7-D action; poses: relabel each step with the move to "
        "the next recorded pose; auto: dataset for a spartn export, else poses."))] = "auto",
    gripper_threshold: Annotated[float, typer.Option(help=(
        "With --actions poses: the gripper closes where the dataset's last action entry exceeds this."))] = 0.0,
):
    """Read a LeRobot dataset with end-effector poses and a wrist camera into a DESIGN §3 file (validated)."""
    from spartn.cli.common import SpartnInputError
    from spartn.data.lerobot import import_lerobot

    if actions not in ("auto", "dataset", "poses"):
        raise SpartnInputError(f"--actions must be auto, dataset or poses, got {actions!r}")
    r = import_lerobot(folder, out, camera_info=camera_info, image_key=image_key, state_key=state_key,
                       actions=actions, gripper_threshold=gripper_threshold)
    clipped = f", {100 * r['clipped_fraction']:.1f} % of actions clipped" if r["actions"] == "poses" else ""
    typer.echo(f"wrote {out}: {r['demos']} demos, {r['steps']} steps (actions: {r['actions']}{clipped})")
