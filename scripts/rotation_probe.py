"""How much of a policy's success needs rotation: ``python scripts/rotation_probe.py POLICY SET --out DIR
[--trials 8] [--seed 1000] [--close depth] [--keep-rotation]``.

Runs ``spartn eval POLICY --objects SET --trials T --seed S --close C`` (the same scene seeds, so the trials pair
with that evaluation's) with the rotation part of every action set to zero: the hand only translates (and closes,
where the policy closes). ``POLICY`` is a checkpoint, ``expert`` or ``random``. If a policy that never rotates
succeeds about as often as the full one, the benchmark asks for a 3-DoF reach, and corrections of the hand's
rotation (SPARTN's rotated views and their labels, DART's rotation noise) have nothing to fix. Issue 16 asks
why our BC is near the ceiling where GA-DDPG's scored 29 %. ``--keep-rotation`` runs the unchanged policy through
the same wrapper (a check that the wrapper itself changes nothing). Writes DIR/results.json as ``spartn eval``
does (workers = 1: the wrapper is not sent to worker processes).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


class RotationFree:
    """Wraps a policy (``act(image, T_world_ee[, step])``); its actions' rotation components are zeroed."""

    def __init__(self, policy, keep_rotation: bool = False):
        from spartn.eval.rollout import _takes_step

        self.policy = policy
        self.keep_rotation = keep_rotation
        self._step = _takes_step(policy)
        if hasattr(policy, "image_size"):
            self.image_size = policy.image_size

    def bind_scene(self, scene) -> None:
        if hasattr(self.policy, "bind_scene"):
            self.policy.bind_scene(scene)

    def reset(self, seed: int | None = None) -> None:
        from spartn.eval.rollout import _reset_policy

        _reset_policy(self.policy, seed)

    def act(self, image, T_world_ee, step: int | None = None) -> np.ndarray:
        a = self.policy.act(image, T_world_ee, step=step) if self._step else self.policy.act(image, T_world_ee)
        a = np.array(a, dtype=np.float64, copy=True)
        if not self.keep_rotation:
            a[3:6] = 0.0  # normalised [translation(3), rotation vector(3), gripper]: zero is no rotation
        return a


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy")
    ap.add_argument("objects")
    ap.add_argument("--out", required=True)
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--close", default="depth")
    ap.add_argument("--keep-rotation", action="store_true")
    args = ap.parse_args()

    from spartn.eval.rollout import evaluate, make_policy
    from spartn.geometry import pose_from_vector
    from spartn.sim.benchmarks import scene_config
    from spartn.sim.objects import resolve_objects

    assert np.allclose(pose_from_vector(np.zeros(6))[:3, :3], np.eye(3))  # zero rotation part = identity
    try:
        inner = make_policy(args.policy, threads=1)
        objs = resolve_objects(args.objects)
    except (OSError, ValueError) as err:  # no such checkpoint, an --objects spec that names nothing
        print(f"rotation_probe: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    policy = RotationFree(inner, keep_rotation=args.keep_rotation)
    h, w = getattr(inner, "image_size", (96, 96))
    config = scene_config(objs, int(h), int(w), args.close)
    res = evaluate(policy, objs, args.trials, args.seed, args.out, workers=1, config=config)
    print(f"{args.policy}: {100 * res['success_rate']:.1f} % ({'kept' if args.keep_rotation else 'no'} rotation)")


if __name__ == "__main__":
    main()
