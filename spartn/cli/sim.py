"""Simulator and closed-loop commands (issue 3): collect, eval."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from spartn.cli.common import SpartnInputError, app


def _objects_or_fail(spec: str):
    from spartn.sim.objects import ObjectSetError, resolve_objects

    try:
        return resolve_objects(spec)
    except ObjectSetError as err:
        raise SpartnInputError(str(err)) from None


CLOSE_HELP = ("Who closes the gripper: policy (the action's g > 0) | env (GA-DDPG's protocol: the policy only moves, "
              "the scene closes where a close lifts the object).")


def _close_or_fail(close: str) -> None:
    from spartn.sim.scene import CLOSE_MODES

    if close not in CLOSE_MODES:
        raise SpartnInputError(f"--close {close!r}: choose one of {', '.join(CLOSE_MODES)}")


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
        help="deadline (GA-DDPG's 20-step planner) | deadline-sticky (the same, its grasp kept while on the plan)"
             " | capped (the earlier per-step-capped expert).")] = "deadline",
    keep_shards: Annotated[bool, typer.Option(
        "--keep-shards", help="Keep OUT.parts/ (one shard per episode) after the merge; by default it is removed. "
                              "A killed run resumes from them either way.")] = False,
    close: Annotated[str, typer.Option(help=CLOSE_HELP)] = "policy",
):
    """Collect scripted-expert grasping demonstrations in the bundled PyBullet benchmark (resumes per episode)."""
    from spartn.data import validate as validate_file
    from spartn.sim.collect import collect as run_collect
    from spartn.sim.expert import EXPERTS

    if expert not in EXPERTS:
        raise SpartnInputError(f"--expert {expert!r}: choose one of {', '.join(EXPERTS)}")
    _close_or_fail(close)
    objs = _objects_or_fail(objects)
    path = run_collect(objs, episodes, seed, out, dart=dart, workers=workers,
                       image_size=image_size, depth=depth, quiet=quiet, expert=expert,
                       keep_shards=keep_shards, close=close)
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
    close: Annotated[str, typer.Option(help=CLOSE_HELP)] = "policy",
):
    """Closed-loop evaluation: success rate per object, written to OUT/results.json and printed as a table."""
    from rich.console import Console

    from spartn.eval.rollout import evaluate, results_table

    if policy not in ("expert", "random") and not Path(policy).exists():
        raise SpartnInputError(f"--policy {policy!r}: not expert, random, nor an existing checkpoint")
    _close_or_fail(close)
    objs = _objects_or_fail(objects)
    results = evaluate(policy, objs, trials, seed, out, videos=videos, workers=workers, quiet=quiet, close=close)
    results["objects"] = objects
    Console().print(results_table(results, title=f"{policy} on {objects} ({trials} trials/object, seed {seed})"))
    typer.echo(f"success rate: {100 * results['success_rate']:.1f}% ({out / 'results.json'})")
