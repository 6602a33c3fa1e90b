"""How a policy's episodes fail: ``python scripts/failure_probe.py CKPT SET [--trials 8] [--seed 1000] [--workers 2]``.

``python scripts/failure_probe.py table BASELINE NAME=a.json,b.json ...`` prints the methods' table (one file per
policy seed, seed order matching BASELINE's) with paired bootstrap CIs against BASELINE.

Replays the scenes ``spartn eval CKPT --objects SET --trials T --seed S`` runs (the same scene seeds) with the
relabelling expert (``Expert(relabel=True)``, DAgger's) asked at every visited state, and sorts each episode into
``success``, ``capped`` (every step used, no close), ``closed_off`` (the policy closed outside the expert's close
tolerance, 8 mm / 10°, of every grasp of the object: too early or in the wrong place) or ``closed_at`` (it closed
within it of one and the lift still failed). Per episode it also records the hand's distance to that nearest grasp
at the close and the policy's
per-step action error against the expert's label, and the first step at which a close would have lifted the
object (``closable_step``; ``reach_success`` is the share of episodes that reached one: the success rate had the
environment closed there, as GA-DDPG's does by its own rule). Prints one JSON object: the counts and medians, then
the episodes. Issue 16 uses it on DART seeds that differ by 17 points on the same data.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

_W: dict = {}


def _init(ckpt: str, close: str) -> None:
    from spartn.eval.rollout import make_policy
    from spartn.sim.scene import GraspScene, SceneConfig

    policy = make_policy(ckpt, threads=1)
    h, w = policy.image_size
    _W.update(scene=GraspScene(SceneConfig(height=int(h), width=int(w), close=close)), policy=policy, close=close)


def _nearest_grasp(scene, expert, T_world_ee) -> list[float] | None:
    """(m, rad) from the hand to the object's grasp nearest it in units of the close tolerance (any candidate, not
    only the one the expert chose: a policy may close at another good grasp)."""
    from scipy.spatial.transform import Rotation

    from spartn.sim.expert import CLOSE_POS, CLOSE_ROT

    G, _ = expert.candidates(scene)
    if len(G) == 0:
        return None
    Tw = scene.object_pose() @ G
    pos = np.linalg.norm(Tw[:, :3, 3] - T_world_ee[:3, 3], axis=1)
    rot = Rotation.from_matrix(np.einsum("ji,gjk->gik", T_world_ee[:3, :3], Tw[:, :3, :3])).magnitude()
    i = int(np.argmin(np.maximum(pos / CLOSE_POS, rot / CLOSE_ROT)))
    return [float(pos[i]), float(rot[i])]


def _episode(job: tuple) -> dict:
    from spartn.geometry import decode_action
    from spartn.sim.expert import CLOSE_POS, CLOSE_ROT, Expert
    from spartn.sim.objects import ObjectSpec
    from spartn.sim.scene import pose_error

    obj_dict, trial, seed, max_steps = job
    scene, policy, close = _W["scene"], _W["policy"], _W["close"]
    env_close = close in ("env", "depth")  # the policy only moves; the scene closes by its own rule
    scene.reset(ObjectSpec.from_dict(obj_dict), seed)
    if hasattr(policy, "reset"):
        policy.reset()
    expert = Expert(relabel=True)
    trans_err, rot_err, close_err, switches, closable_step = [], [], None, 0, None
    last_grasp = None
    table_steps, moves = 0, []  # depth close: steps the table held the hand up; each step's hand motion (mm)
    while not scene.done and scene.num_steps < max_steps:
        image, T_world_ee = scene.observe()
        if close != "env" and closable_step is None and scene.closable():  # (an env-close scene tests it itself)
            closable_step = scene.num_steps
        label = expert.act(scene)
        if last_grasp is not None and expert._T_obj_grasp is not None and \
                not np.allclose(last_grasp, expert._T_obj_grasp):
            switches += 1
        last_grasp = expert._T_obj_grasp
        action = np.asarray(policy.act(image, T_world_ee, step=scene.num_steps), dtype=np.float64)
        if env_close:
            action[6] = -1.0  # the scene ignores g; so does the bookkeeping below (no close of the policy's)
        (T_p, g_p), (T_e, _) = decode_action(action, scene.action_scale), decode_action(label, scene.action_scale)
        if g_p > 0:
            close_err = _nearest_grasp(scene, expert, T_world_ee)
        else:
            e_pos, e_rot = pose_error(T_p, T_e)
            trans_err.append(1000.0 * e_pos)
            rot_err.append(math.degrees(e_rot))
        target_z = (T_world_ee @ T_p)[2, 3]
        scene.step(action)
        if close == "depth" and not scene.done:
            T_after = scene.ee_pose()
            table_steps += int(T_after[2, 3] > target_z + 1e-3)  # raised by the solid table
            moves.append(1000.0 * float(np.linalg.norm(T_after[:3, 3] - T_world_ee[:3, 3])))
    end = T_world_ee if close == "depth" else None  # the hand before the last step (its close lifts it after)
    if end is not None and not scene.success and scene.num_steps < max_steps:
        close_err = _nearest_grasp(scene, expert, end)  # the heuristic fired and the lift failed
    if close == "env" and scene.done and (scene.success or scene.num_steps < max_steps):
        closable_step = scene.num_steps  # the scene closed after this step (a failed close on the last step reads
        # as capped)
    if scene.success:
        outcome = "success"
    elif close_err is None:
        outcome = "capped"
    elif close_err[0] < CLOSE_POS and close_err[1] < CLOSE_ROT:
        outcome = "closed_at"
    else:
        outcome = "closed_off"
    return {"object": obj_dict["name"], "trial": trial, "seed": seed, "steps": scene.num_steps, "outcome": outcome,
            "close_mm": None if close_err is None else round(1000.0 * close_err[0], 1),
            "close_deg": None if close_err is None else round(math.degrees(close_err[1]), 1),
            "trans_err_mm": round(float(np.mean(trans_err)), 2) if trans_err else None,
            "rot_err_deg": round(float(np.mean(rot_err)), 2) if rot_err else None, "grasp_switches": switches,
            "closable_step": closable_step,
            **({} if end is None else _depth_fields(scene, expert, end, table_steps, moves))}


def _depth_fields(scene, expert, T_end, table_steps: int, moves: list[float]) -> dict:
    """Depth close: where the hand ended (its nearest grasp, its distance to the object's origin), on how many steps
    the table held it up, and how much it still moved over its last 5 steps; a capped episode is one the heuristic
    never fired in."""
    near = _nearest_grasp(scene, expert, T_end)
    return {"end_grasp_mm": None if near is None else round(1000.0 * near[0], 1),
            "end_grasp_deg": None if near is None else round(math.degrees(near[1]), 1),
            "end_object_mm": round(1000.0 * float(np.linalg.norm(T_end[:3, 3] - scene.object_pose()[:3, 3])), 1),
            "table_steps": table_steps, "last5_move_mm": round(float(np.mean(moves[-5:])), 2) if moves else None}


def probe(ckpt: str, object_set: str, trials: int, seed: int, workers: int, max_steps: int = 40,
          close: str = "policy") -> dict:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from spartn.eval.rollout import trial_seed
    from spartn.sim.objects import resolve_objects

    jobs = [(o.to_dict(), t, trial_seed(seed, o.name, t), max_steps)
            for o in resolve_objects(object_set) for t in range(trials)]
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init,
                             initargs=(ckpt, close)) as pool:
        episodes = list(pool.map(_episode, jobs, chunksize=1))
    outcomes = [e["outcome"] for e in episodes]
    closes = [e for e in episodes if e["close_mm"] is not None]

    def med(key, rows):
        vals = [r[key] for r in rows if r[key] is not None]
        return round(float(np.median(vals)), 2) if vals else None

    failed_closes = [e for e in closes if e["outcome"] != "success"]
    return {"checkpoint": ckpt, "set": object_set, "episodes": len(episodes), "seed": seed,
            "env_close": close == "env", "close": close,
            "counts": {k: outcomes.count(k) for k in ("success", "capped", "closed_off", "closed_at")},
            "close_mm_median": {"success": med("close_mm", [e for e in closes if e["outcome"] == "success"]),
                                "failed": med("close_mm", failed_closes)},
            "close_deg_median": {"success": med("close_deg", [e for e in closes if e["outcome"] == "success"]),
                                 "failed": med("close_deg", failed_closes)},
            "close_step_median": {"success": med("steps", [e for e in closes if e["outcome"] == "success"]),
                                  "failed": med("steps", failed_closes)},
            "trans_err_mm_median": med("trans_err_mm", episodes), "rot_err_deg_median": med("rot_err_deg", episodes),
            "grasp_switches_mean": round(float(np.mean([e["grasp_switches"] for e in episodes])), 2),
            # success had the environment closed at the first state where a close lifts the object (GA-DDPG's
            # environment closes by a rule, env/panda_scene.py _termination, and its policies never do)
            "reach_success": round(float(np.mean([e["closable_step"] is not None for e in episodes])), 3),
            "episode_rows": episodes}


def table(runs: dict[str, list[dict]], baseline: str) -> str:
    """Markdown: per method (its seeds' probe outputs, same scenes) eval success, reach success, failure counts, and
    both successes' paired difference to ``baseline`` with the hierarchical bootstrap CI the reports use."""
    from spartn.experiments.stats import mean_se, paired_bootstrap

    def outcomes(probes, key):
        rows = [sorted(p["episode_rows"], key=lambda r: (r["object"], r["trial"])) for p in probes]
        if key == "success":
            return np.array([[r["outcome"] == "success" for r in rs] for rs in rows], float)
        return np.array([[r["closable_step"] is not None for r in rs] for rs in rows], float)

    lines = ["| method | seeds × episodes | success | reach success | capped / closed off / closed at | "
             f"Δ success vs {baseline} [95 % CI] | Δ reach vs {baseline} [95 % CI] |", "| --- " * 7 + "|"]
    for name, probes in runs.items():
        cells = [name, f"{len(probes)} × {probes[0]['episodes']}"]
        for key in ("success", "reach"):
            m, se = mean_se(100.0 * outcomes(probes, key).mean(axis=1))
            cells.append(f"{m:.1f} ± {se:.1f}")
        fails = [sum(p["counts"][k] for p in probes) for k in ("capped", "closed_off", "closed_at")]
        cells.append(" / ".join(map(str, fails)))
        for key in ("success", "reach"):
            if name == baseline or len(runs[baseline]) != len(probes):
                cells.append("")
                continue
            r = paired_bootstrap(outcomes(probes, key), outcomes(runs[baseline], key))
            cells.append(f"{100 * r['mean']:+.1f} [{100 * r['ci_low']:+.1f}, {100 * r['ci_high']:+.1f}]")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    if sys.argv[1:2] == ["table"]:  # table BASELINE NAME=probe.json[,probe.json...] ...
        runs = {a.split("=")[0]: [json.load(open(f)) for f in a.split("=")[1].split(",")] for a in sys.argv[3:]}
        print(table(runs, sys.argv[2]))
        sys.exit(0)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("set")
    p.add_argument("--trials", type=int, default=8)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--env-close", action="store_true", help="the same as --close env")
    p.add_argument("--close", choices=("policy", "env", "depth"), default="policy",
                   help="who closes (SceneConfig.close): the policy's g; env: the environment, at the first state "
                        "where a close lifts the object; depth: the environment, once, by GA-DDPG's depth heuristic "
                        "(episodes then also record where the hand ended and the table's hold on it)")
    a = p.parse_args()
    print(json.dumps(probe(a.checkpoint, a.set, a.trials, a.seed, a.workers,
                           close="env" if a.env_close else a.close)))
