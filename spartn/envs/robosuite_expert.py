"""A scripted expert for robosuite's Lift and PickPlaceCan (issue 25), and the demonstrations τ it records
(Algorithm 1, line 1) in our dataset layout.

The expert is a function of the simulator state alone (object pose, hand pose, finger width, robosuite's own grasp
test), with no memory, so DART and DAgger can ask it for a label at any visited state:

* not holding the object: approach the top-down grasp whose yaw needs the least rotation from the current hand
  (the cube's four faces, the can's any yaw) down a funnel (:func:`approach_goal`): the goal is the point of the
  vertical line through the grasp at a height that grows with the hand's misalignment beyond the close's own
  tolerance, from the grasp itself to the pre-grasp 10 cm above it (``FUNNEL_XY`` / ``FUNNEL_ROT`` beyond it),
  fingers open; at the grasp, close. Closed on nothing: open and back up.
* holding it: Lift raises it (success: cube 4 cm above the table); PickPlaceCan raises it clear of the bins,
  carries it above its quadrant of the target bin, lowers it and opens (success: the can in that quadrant and the
  hand away from it).

Each step's label is the SE(3) step towards the current goal, at most ``max_pos`` / ``max_rot`` (inside the action
bounds of DESIGN §2), rotation about one axis. The start pose of every episode is tilted and off to a side
(:class:`~spartn.envs.robosuite.RobosuiteConfig`), so the demos turn the hand by tens of degrees on the way.

The label is continuous in the hand pose away from the close and the grasp-yaw switch, because DAgger and DART
train on it at states the expert itself never visits. Before 2026-12-21 a hand more than 1 cm or 0.1 rad off the
line was sent back to the pre-grasp from any height: the demos (always on the line) only descend, while 64–76 % of
the open-gripper labels of robosuite-lite4's DAgger aggregates said "up" (demos 0 %, DART's 14 %), and DAgger's
policies hovered 4–9 cm above the cube and never closed (docs/runs/robosuite-funnel). A first funnel without the dead
zone still sent a hand 1.4 cm above the grasp, aligned but 7° off, up 2.8 cm.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from spartn.data import DatasetMeta, Demo
from spartn.envs.robosuite import CLOSE_MODES, STANDOFF, top_down
from spartn.geometry import (
    GRIPPER_CLOSE,
    GRIPPER_OPEN,
    clip_action,
    decode_action,
    encode_action,
    invert,
    make_pose,
)

#: The approach funnel (:func:`approach_goal`): a hand within the close's own tolerance of the grasp's vertical line
#: (``AT_GRASP_XY`` m) and rotation (``AT_GRASP_ROT`` rad) aims at the grasp; each FUNNEL_XY / FUNNEL_ROT beyond
#: them raises the aim by STANDOFF, up to the pre-grasp.
FUNNEL_XY = 0.03
FUNNEL_ROT = 0.30
#: At the grasp: where closing the fingers is the label.
AT_GRASP_XY = 0.01
AT_GRASP_Z = 0.012
AT_GRASP_ROT = 0.15
#: Finger width (m) below which the fingers closed on nothing.
CLOSED_EMPTY = 0.01
#: Grasp yaws (nearest first) checked for an IK solution inside the joint limits.
CHECK_IK = 4
MAX_STEP_POS = 0.05
MAX_STEP_ROT = 0.40
#: Lift: raise the cube this high above its start (robosuite's success: 4 cm above the table).
LIFT_HEIGHT = 0.10
#: PickPlaceCan: carry height above the bins, release height of the grip site above the bin floor, and how close
#: (horizontally) to the quadrant's centre the can must be before it is lowered.
CARRY_Z = 0.20
RELEASE_Z = 0.12
OVER_TARGET_XY = 0.015
#: Where in its quadrant the can is released: this far in from the quadrant's corner nearest the robot on each
#: axis. The quadrant's centre (robosuite's ``target_bin_placements``) is at the edge of the Panda's reach with
#: the hand pointing down; any point of the quadrant counts.
RELEASE_INSET = 0.06


def step_towards(T_ee_target: np.ndarray, max_pos: float = MAX_STEP_POS, max_rot: float = MAX_STEP_ROT):
    """The relative action ``T_ee_eedes`` covering 1/n of the straight SE(3) path to ``T_ee_target`` (4, 4):
    n = ⌈max(|t| / max_pos, |θ| / max_rot)⌉ ≥ 1, translation and rotation vector both scaled by 1/n."""
    t = T_ee_target[:3, 3]
    rotvec = Rotation.from_matrix(T_ee_target[:3, :3]).as_rotvec()
    n = max(1, int(np.ceil(max(np.linalg.norm(t) / max_pos, np.linalg.norm(rotvec) / max_rot) - 1e-9)))
    return make_pose(Rotation.from_rotvec(rotvec / n).as_matrix(), t / n)


def approach_goal(T_world_ee: np.ndarray, T_world_grasp: np.ndarray, standoff: float = STANDOFF,
                  funnel_xy: float = FUNNEL_XY, funnel_rot: float = FUNNEL_ROT, free_xy: float = AT_GRASP_XY,
                  free_rot: float = AT_GRASP_ROT) -> np.ndarray:
    """The approach's goal ``T_world_goal`` (4, 4) from the hand ``T_world_ee`` towards a top-down grasp: the grasp's
    rotation, on the vertical line through it, at ``h = standoff · clip(max((xy − free_xy) / funnel_xy,
    (θ − free_rot) / funnel_rot), 0, 1)`` above it (xy: the hand's horizontal distance from the line; θ: its
    rotation from the grasp's). Inside ``free_xy`` / ``free_rot``, the close's own tolerance, the goal is the grasp.

    Continuous in the hand pose: a hand slightly off the line keeps descending while it aligns, one far off (or below
    the funnel, beside the object) rises towards the pre-grasp first."""
    xy = float(np.linalg.norm(T_world_ee[:2, 3] - T_world_grasp[:2, 3]))
    rot = float(Rotation.from_matrix(T_world_ee[:3, :3].T @ T_world_grasp[:3, :3]).magnitude())
    goal = np.array(T_world_grasp, dtype=np.float64, copy=True)
    goal[2, 3] += standoff * float(np.clip(max((xy - free_xy) / funnel_xy, (rot - free_rot) / funnel_rot), 0.0, 1.0))
    return goal


class RobosuiteExpert:
    """``act(scene) -> (7,)`` normalised action for a :class:`~spartn.envs.robosuite.RobosuiteScene`."""

    def reset(self) -> None:  # stateless; the collectors call it
        pass

    # ------------------------------------------------------------------ the grasp
    def grasp_pose(self, scene) -> np.ndarray:
        """``T_world_grasp`` (4, 4): top-down at the object's centre, with the yaw needing the least hand rotation
        among those whose pre-grasp the IK reaches from the current joints inside the joint limits' margin
        (``CHECK_IK`` nearest yaws tried; none reachable: the least rotation). Without the IK check the OSC,
        which knows no joint limits, drove the wrist into one on the way to an unreachable yaw (Lift: 3 of 100
        episodes stuck)."""
        T_obj = scene.object_pose()
        if scene.config.task == "Lift":  # the fingers on two opposite faces: four yaws
            x_obj = T_obj[:3, 0]
            yaws = np.arctan2(x_obj[1], x_obj[0]) + np.pi / 2 * np.arange(4)
        else:  # the can is round: any yaw
            yaws = np.linspace(-np.pi, np.pi, 72, endpoint=False)
        R = top_down(yaws)
        R_ee = scene.ee_pose()[:3, :3]
        angle = Rotation.from_matrix(np.einsum("ji,gjk->gik", R_ee, R)).magnitude()
        order = np.argsort(angle, kind="stable")
        for i in order[:CHECK_IK]:
            T_pre = make_pose(R[i], T_obj[:3, 3] + np.array([0.0, 0.0, STANDOFF]))
            if scene.ik_reachable(T_pre):
                return make_pose(R[i], T_obj[:3, 3])
        return make_pose(R[order[0]], T_obj[:3, 3])

    # ------------------------------------------------------------------ acting
    def target(self, scene) -> tuple[np.ndarray, float]:
        """(``T_world_goal`` (4, 4), gripper command) at the current state: the phase logic of the module."""
        T_ee = scene.ee_pose()
        if scene.is_grasping():
            return self._carry(scene, T_ee)
        T_grasp = self.grasp_pose(scene)
        T_pre = T_grasp.copy()
        T_pre[2, 3] += STANDOFF
        off = T_ee[:3, 3] - T_grasp[:3, 3]
        rot = float(Rotation.from_matrix(T_ee[:3, :3].T @ T_grasp[:3, :3]).magnitude())
        xy = float(np.linalg.norm(off[:2]))
        if xy < AT_GRASP_XY and abs(off[2]) < AT_GRASP_Z and rot < AT_GRASP_ROT:
            if scene.gripper_width() < CLOSED_EMPTY:  # closed on nothing: open, back up
                return T_pre, GRIPPER_OPEN
            return T_ee, GRIPPER_CLOSE
        return approach_goal(T_ee, T_grasp), GRIPPER_OPEN

    def _carry(self, scene, T_ee: np.ndarray) -> tuple[np.ndarray, float]:
        goal = T_ee.copy()
        if scene.config.task == "Lift":
            goal[2, 3] = scene.start_object_pose()[2, 3] + LIFT_HEIGHT
            return goal, GRIPPER_CLOSE
        env = scene.env
        bin_z = float(env.bin2_pos[2])
        target_xy = self.release_xy(scene)
        goal[:3, :3] = top_down(np.arctan2(T_ee[1, 0], T_ee[0, 0]))  # level the hand, keep its yaw
        far = np.linalg.norm(T_ee[:2, 3] - target_xy) > OVER_TARGET_XY
        if far and T_ee[2, 3] < bin_z + CARRY_Z - 0.03:  # first up, clear of the bin walls
            goal[2, 3] = bin_z + CARRY_Z
        elif far:
            goal[:2, 3], goal[2, 3] = target_xy, bin_z + CARRY_Z
        elif T_ee[2, 3] > bin_z + RELEASE_Z + 0.01:
            goal[:2, 3], goal[2, 3] = target_xy, bin_z + RELEASE_Z
        else:  # over the quadrant, low enough: let go
            return goal, GRIPPER_OPEN
        return goal, GRIPPER_CLOSE

    @staticmethod
    def release_xy(scene) -> np.ndarray:
        """(2,) where the can is let go: ``RELEASE_INSET`` inside the corner of its target quadrant nearest the
        robot (the quadrant is ``target_bin_placements`` ± a quarter bin on each axis)."""
        env = scene.env
        centre = env.target_bin_placements[env.object_id][:2]
        half = np.asarray(env.bin_size[:2]) / 4.0
        base = scene.robot_base()[:2]
        corner = centre - half * np.sign(centre - base)
        return corner + RELEASE_INSET * np.sign(centre - corner)

    def act(self, scene) -> np.ndarray:
        """The normalised, clipped 7-D action (DESIGN §2) at the scene's current state."""
        T_goal, g = self.target(scene)
        rel = step_towards(invert(scene.ee_pose()) @ T_goal)
        return clip_action(encode_action(rel, g, scene.action_scale))[0]


def run_expert_episode(scene, expert, seed: int, images: bool = True, name: str = "demo_0") -> Demo:
    """One expert demonstration from ``scene.reset(seed)`` as a :class:`spartn.data.Demo` (images (N, H, W, 3),
    ``T_world_ee`` (N, 4, 4), normalised actions (N, 7), gripper_qpos (N, 2)). ``images=False`` skips rendering
    (for measuring the expert's success rate); the images are then zeros."""
    scene.reset(seed)
    expert.reset()
    frames, poses, actions, qpos = [], [], [], []
    done = False
    while not done:
        if images:
            image, T_world_ee = scene.observe()
        else:
            image, T_world_ee = None, scene.ee_pose()
        action = expert.act(scene)
        frames.append(image)
        poses.append(T_world_ee)
        actions.append(action)
        qpos.append(scene.gripper_qpos())
        done = scene.step(action)
    n, H, W = len(actions), scene.config.height, scene.config.width
    frames = np.stack(frames) if images else np.zeros((n, H, W, 3), np.uint8)
    rewards = np.zeros(n)
    rewards[-1] = float(scene.success)
    return Demo(name=name, images=frames, T_world_ee=np.stack(poses), actions=np.stack(actions),
                gripper_qpos=np.stack(qpos), rewards=rewards, dones=np.arange(n) == n - 1,
                object=scene.config.task, success=bool(scene.success), attrs={"scene": scene.scene_attrs()})


def dataset_meta(scene) -> DatasetMeta:
    """The file-level record (DESIGN §3) of demos from ``scene``: camera, gripper mask, action scale, env_args."""
    return DatasetMeta(camera=scene.camera_info(), gripper_mask=scene.gripper_mask(),
                       action_scale=np.asarray(scene.action_scale), env_args=scene.env_args())


def random_action(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random normalised action (the random baseline of issue 25's targets)."""
    return rng.uniform(-1.0, 1.0, 7)


__all__ = ["RobosuiteExpert", "approach_goal", "dataset_meta", "random_action", "run_expert_episode", "step_towards",
           "success_rate"]


def episode_seed(seed: int, i: int) -> int:
    """The scene seed of episode ``i`` of a run seeded ``seed`` (from (seed, i) only)."""
    return int(np.random.SeedSequence([int(seed), int(i)]).generate_state(1)[0])


def success_rate(task: str, episodes: int, seed: int = 0, policy: str = "expert", log=None,
                 close: str = "policy") -> dict:
    """Closed-loop success of the scripted expert (or of uniformly random actions, ``policy="random"``) over
    ``episodes`` episodes, no images rendered. ``close="depth"`` (Lift): the scene closes by its depth heuristic
    and ignores g, as it does for a policy (the expert's own close is then never executed; only its motion
    counts). Returns ``{"task", "policy", "close", "episodes", "successes", "rate", "mean_steps", "seconds"}``, and
    for the expert how much its demos turn the hand (6-DoF motion, issue 25):
    ``rotation_to_grasp_deg_median`` (from the start to the step the fingers first close) and
    ``step_rotation_deg_median`` / ``_p90`` (the labels' rotations before that step)."""
    import time

    from spartn.envs.robosuite import RobosuiteConfig, RobosuiteScene  # builds robosuite only when called

    if policy not in ("expert", "random"):
        raise ValueError(f"policy must be expert | random, got {policy!r}")
    start = time.time()
    expert, rng = RobosuiteExpert(), np.random.default_rng([seed, 2])
    successes, steps, to_grasp, per_step = 0, [], [], []
    with RobosuiteScene(RobosuiteConfig(task=task, close=close)) as scene:
        for i in range(episodes):
            if policy == "expert":
                demo = run_expert_episode(scene, expert, episode_seed(seed, i), images=False)
                ok, n = bool(demo.success), len(demo)
                closing = np.flatnonzero(demo.actions[:, 6] > 0)
                k = int(closing[0]) if len(closing) else n - 1
                R = demo.T_world_ee[:, :3, :3]
                to_grasp.append(np.degrees(Rotation.from_matrix(R[0].T @ R[k]).magnitude()))
                if k:
                    T_rel, _ = decode_action(demo.actions[:k], scene.action_scale)
                    per_step.extend(np.degrees(Rotation.from_matrix(T_rel[:, :3, :3]).magnitude()))
            else:
                scene.reset(episode_seed(seed, i))
                while not scene.step(random_action(rng)):
                    pass
                ok, n = scene.success, scene.num_steps
            successes += ok
            steps.append(n)
            if log is not None:
                log(f"{task} {policy} episode {i}: success={ok} steps={n}")
    out = {"task": task, "policy": policy, "close": close, "episodes": episodes, "successes": successes,
           "rate": successes / max(episodes, 1), "mean_steps": float(np.mean(steps)) if steps else 0.0,
           "seconds": round(time.time() - start, 1)}
    if to_grasp:
        out["rotation_to_grasp_deg_median"] = round(float(np.median(to_grasp)), 1)
    if per_step:
        out["step_rotation_deg_median"] = round(float(np.median(per_step)), 1)
        out["step_rotation_deg_p90"] = round(float(np.percentile(per_step, 90)), 1)
    return out


if __name__ == "__main__":  # python -m spartn.envs.robosuite_expert --task Lift --episodes 20
    import argparse
    import json

    parser = argparse.ArgumentParser(description="Success rate of the robosuite scripted expert (issue 25).")
    parser.add_argument("--task", default="Lift", choices=["Lift", "PickPlaceCan"])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--policy", default="expert", choices=["expert", "random"])
    parser.add_argument("--close", default="policy", choices=list(CLOSE_MODES),
                        help="who closes: the actions' g, or (Lift) the scene's depth heuristic")
    args = parser.parse_args()
    result = success_rate(args.task, args.episodes, args.seed, args.policy, log=lambda m: print(m, flush=True),
                          close=args.close)
    print(json.dumps(result))
