"""Simulator and closed-loop commands (issue 3): collect, eval."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from spartn.cli.common import SpartnInputError, app, parse_range


def _scene_or_fail(spec: str, close: str = "policy"):
    """(objects, default scene config) of ``--objects``, refused in one line when they name nothing, mix a
    robosuite task with others, or ask robosuite for another ``--close``
    (:func:`spartn.sim.benchmarks.scene_config`)."""
    from spartn.sim.benchmarks import scene_config
    from spartn.sim.objects import ObjectSetError, resolve_objects

    try:
        objs = resolve_objects(spec)
        return objs, scene_config(objs, close=close)
    except ObjectSetError as err:
        raise SpartnInputError(str(err)) from None
    except ValueError as err:
        raise SpartnInputError(f"--{err} (--objects {spec})") from None


OBJECTS_HELP = ("train | heldout-id | heldout-ood | object names | URDF/OBJ paths or globs (comma-separated) | "
                "robosuite:Lift | robosuite:PickPlaceCan (the [robosuite] extra).")


CLOSE_HELP = ("Who closes the gripper: policy (the action's g > 0) | env (GA-DDPG's protocol: the policy only moves, "
              "the scene closes where a close lifts the object) | depth (the policy only moves, the scene closes "
              "once, when the object is between the fingers by GA-DDPG's depth heuristic, or at the last step).")


def _close_or_fail(close: str) -> None:
    from spartn.sim.scene import CLOSE_MODES

    if close not in CLOSE_MODES:
        raise SpartnInputError(f"--close {close!r}: choose one of {', '.join(CLOSE_MODES)}")


@app.command()
def collect(
    objects: Annotated[str, typer.Option(help=OBJECTS_HELP)] = "train",
    episodes: Annotated[int, typer.Option(min=1, help="Number of demos (failed ones are kept, flagged).")] = 10,
    seed: Annotated[int, typer.Option(help="Collection seed: demo i depends only on (seed, i).")] = 0,
    out: Annotated[Path, typer.Option(help="Output DESIGN §3 HDF5 file.")] = Path("demos.hdf5"),
    dart: Annotated[bool, typer.Option(
        "--dart/--no-dart", help="DART noise at --dart-steps (labels stay the expert's).")] = False,
    dart_steps: Annotated[str, typer.Option(
        help="DART's step window FIRST-LAST, inclusive (GA-DDPG's 5-13; a robosuite Lift demo closes near step 7).")
    ] = "5-13",
    workers: Annotated[int, typer.Option(min=1, help="Worker processes (output does not depend on it).")] = 1,
    ray: Annotated[str | None, typer.Option(
        help="'local' or a Ray address: one task per episode (the same file; OUT on a filesystem every node "
             "shares).")] = None,
    depth: Annotated[bool, typer.Option("--depth/--no-depth", help="Also store depth images.")] = False,
    image_size: Annotated[int, typer.Option(min=16, max=512, help="Square image side in pixels.")] = 96,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
    expert: Annotated[str, typer.Option(
        help="deadline (GA-DDPG's 20-step planner) | deadline-sticky (the same, its grasp kept while on the plan)"
             " | capped (the earlier per-step-capped expert); a robosuite task has its own scripted expert.")
    ] = "deadline",
    keep_shards: Annotated[bool, typer.Option(
        "--keep-shards", help="Keep OUT.parts/ (one shard per episode) after the merge; by default it is removed. "
                              "A killed run resumes from them either way.")] = False,
    close: Annotated[str, typer.Option(help=CLOSE_HELP)] = "policy",
    scan: Annotated[int, typer.Option(
        min=0, help="Pre-demo scan (paper §5.1): K wrist views from a fixed pose set around the object before each "
                    "demo (at most 25; unreachable poses are left out), stored in the demo's scan/ group. "
                    "fit-nerf trains on them too (--no-scan leaves them out).")] = 0,
):
    """Collect scripted-expert grasping demonstrations in the bundled PyBullet benchmark (resumes per episode)."""
    from spartn.data import validate as validate_file
    from spartn.sim.collect import check_settings
    from spartn.sim.collect import collect as run_collect

    _close_or_fail(close)
    objs, cfg = _scene_or_fail(objects, close)
    try:
        check_settings(cfg, expert, depth, scan)
    except ValueError as err:
        raise SpartnInputError(f"--{err}") from None
    window = parse_range(dart_steps)
    if window is None or len(window) < 1 or window != list(range(window[0], window[-1] + 1)):
        raise SpartnInputError(f"--dart-steps {dart_steps!r}: expected one window FIRST-LAST, e.g. 5-13")
    path = run_collect(objs, episodes, seed, out, dart=dart, workers=workers, ray_address=ray,
                       image_size=image_size, depth=depth, quiet=quiet, expert=expert,
                       keep_shards=keep_shards, close=close, dart_steps=(window[0], window[-1]), scan=scan)
    s = validate_file(path)
    rate = "unknown" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f}%"
    typer.echo(f"wrote {path}: {s['demos']} demos, {s['steps']} steps, expert success {rate}")


@app.command("eval")
def eval_cmd(
    policy: Annotated[str, typer.Option(help="expert | random | a policy checkpoint path.")] = "expert",
    objects: Annotated[str, typer.Option(help=OBJECTS_HELP)] = "heldout-ood",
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
    objs, _ = _scene_or_fail(objects, close)
    results = evaluate(policy, objs, trials, seed, out, videos=videos, workers=workers, quiet=quiet, close=close)
    results["objects"] = objects
    Console().print(results_table(results, title=f"{policy} on {objects} ({trials} trials/object, seed {seed})"))
    typer.echo(f"success rate: {100 * results['success_rate']:.1f}% ({out / 'results.json'})")
