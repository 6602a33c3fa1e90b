"""Algorithm 1, lines 10–20: perturb each step's pose, label the corrective action, render, splice the gripper.

For every step k of the augmentation window and i = 1..N_aug (all i at once, vectorised):

    ε        ~ NoiseDist(SE(3))                          (Eq. 7; for HA see below)
    T_world_eetilde = T_world_ee_k @ ε                   (line 13)
    ã_k      = ε⁻¹ @ a_k, gripper copied                 (line 14, Eq. 6; other rules: spartn.augment.labels)
    T_world_camtilde = T_world_eetilde @ T_ee_cam        (line 15)
    Ĩ_k      = render(state, T_world_camtilde)           (lines 16–17, the synthesizer)
    Ĩ_k      = ¬M ⊙ Ĩ_k + M ⊙ I_k                        (line 19, §3.3 splice)

then the label is encoded to the normalised 7-D action and clipped to [−1, 1] (clips are counted).

HA (rotation-only synthesizers) needs "3D rotations, but not translations, of the camera" (paper §4.2): a
rotation of the *end-effector* would swing the offset camera through space (|t_ee_cam|·α ≈ 2 cm) and the
homography would be wrong, so HA's ε is a rotation about the camera centre, ``ε = T_ee_cam R T_cam_ee``, with R's
Euler angles ~ U(−α, α). Labels are computed from that ε exactly as for SPARTN.

Pivot. Eq. 7's ε acts in the frame whose pose the demonstrations record. DESIGN §1 makes that the tool-centre
point between the fingertips, but the paper's simulated benchmark (GA-DDPG) records the *panda hand* frame,
10.5 cm behind the fingertips, so its rotations swing the fingertips by up to ~|0.105 m|·α and the corrective
labels teach centimetre-scale position corrections. ``pivot`` picks the frame ε acts in, rigidly attached to
the end-effector: ``"ee"`` (the recorded frame), ``"cam"`` (the camera centre) or ``[x, y, z]`` (a point in the
ee frame, ee axes). The benchmark supplies its own point: its ``"hand"`` is :func:`spartn.sim.scene.named_pivot`
(:data:`spartn.sim.scene.PANDA_HAND_IN_EE` = ``[0, 0, -0.105]``), resolved by the CLI and the runner. Then
``ε_ee = T_ee_pivot @ ε @ T_pivot_ee`` and everything downstream (pose, label, camera) uses ``ε_ee``. The
default stays "ee": on paper-lite the hand pivot scored lower (README, "What the ablations show").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from spartn.augment.labels import LABEL_RULES, label_at_step
from spartn.data import CameraInfo, Demo
from spartn.geometry import (
    clip_action,
    decode_action,
    encode_action,
    invert,
    perturb,
    pose_to_vector,
    sample_noise,
)

#: The simulator-only rule: a labeler re-plans with the scripted expert at each perturbed pose (spartn.sim.labels).
EXPERT_RULE = "expert"

#: The paper's simulation window ("timesteps 5–13", following GA-DDPG's DART setting), inclusive.
BENCHMARK_WINDOW = (5, 13)


@dataclass
class AugmentParams:
    """Everything that decides an augmented set (stored in its ``/data`` attrs)."""

    synthesizer: str = "nerf"
    n_aug: int = 100
    alpha: float = 0.2
    beta: float = 0.003
    #: Inclusive step window ``(first, last)``; None = every step before the gripper first closes.
    steps: tuple[int, int] | None = BENCHMARK_WINDOW
    seed: int = 0
    #: Frame ε acts in (module docstring): "ee", "cam" or [x, y, z] metres in the ee frame.
    pivot: str | tuple[float, float, float] = "ee"
    #: Corrective label rule (:mod:`spartn.augment.labels`): "paper" (Eq. 6), "future", "deadline", or "expert"
    #: (simulator demos only: :mod:`spartn.sim.labels`).
    label: str = "paper"
    #: ``future``'s K: the demo pose K steps ahead.
    label_k: int = 3
    #: JSON record of ``--alpha/--beta auto`` (:mod:`spartn.augment.noise`): which bound was derived from the demos'
    #: p90 step and from what; empty when both were given as numbers.
    noise_auto: str = ""

    def __post_init__(self):
        self.pivot = resolve_pivot(self.pivot)
        if self.label not in (*LABEL_RULES, EXPERT_RULE):
            raise ValueError(f"label {self.label!r}: choose one of {', '.join((*LABEL_RULES, EXPERT_RULE))}")
        if self.label_k < 1:
            raise ValueError(f"label_k must be >= 1, got {self.label_k}")

    def to_attrs(self) -> dict:
        d = asdict(self)
        d["steps"] = list(self.steps) if self.steps is not None else "static"
        d["pivot"] = self.pivot if isinstance(self.pivot, str) else list(self.pivot)
        return d


def resolve_pivot(pivot) -> str | tuple[float, float, float]:
    """``"ee"`` / ``"cam"`` as they are; ``"x,y,z"`` or a 3-sequence → a point in the ee frame (metres).
    Anything else raises ValueError naming the value (a benchmark's named pivot, such as the simulator's
    ``"hand"``, is resolved to its point by :func:`spartn.sim.scene.named_pivot` before it gets here)."""
    if isinstance(pivot, str):
        if pivot in ("ee", "cam"):
            return pivot
        pivot = pivot.split(",")
    try:
        xyz = tuple(float(v) for v in pivot)
    except (TypeError, ValueError):
        xyz = ()
    if len(xyz) != 3 or not np.all(np.isfinite(xyz)):
        raise ValueError(f"pivot {pivot!r}: use ee, cam or x,y,z (metres in the ee frame)")
    return xyz


def pivot_transform(pivot, T_ee_cam: np.ndarray) -> np.ndarray:
    """``T_ee_pivot`` of an :class:`AugmentParams` pivot ("ee", "cam" or [x, y, z] in the ee frame)."""
    if isinstance(pivot, str):
        return np.eye(4) if pivot == "ee" else np.asarray(T_ee_cam, dtype=np.float64)
    T = np.eye(4)
    T[:3, 3] = pivot
    return T


def augmentation_steps(demo: Demo, steps: tuple[int, int] | None) -> np.ndarray:
    """Steps to augment: the static window (before the gripper first closes, §3.3) ∩ the requested range."""
    static = demo.static_window()
    if steps is None:
        return static
    first, last = steps
    return static[(static >= first) & (static <= last)]


def demo_rng(seed: int, demo_name: str) -> np.random.Generator:
    """Per-demo generator: the same (seed, demo) gives the same ε whatever order workers run in."""
    return np.random.default_rng([seed, int(demo_name.rsplit("_", 1)[1])])


def augment_demo(
    demo: Demo,
    camera: CameraInfo,
    gripper_mask: np.ndarray,
    synth,
    state,
    params: AugmentParams,
    action_scale: np.ndarray,
    labeler=None,
    label_state=None,
) -> tuple[Demo, dict]:
    """Make the augmented samples of one demo (Alg. 1 lines 10–20).

    ``labeler`` / ``label_state`` (``label = "expert"`` only): ``labeler.label(label_state, T_world_eetilde, k)``
    returns the normalised labels of the perturbed poses of step k.

    Returns:
        (augmented Demo with ``extras = {source_step (M,), perturbation (M, 6)}``, stats with ``samples``,
        ``clipped`` (count of labels that needed clipping)).
    """
    rng = demo_rng(params.seed, demo.name)
    steps = augmentation_steps(demo, params.steps)
    mask = np.asarray(gripper_mask, dtype=bool)[None, :, :, None]
    images, poses, actions, src, pert, qpos = [], [], [], [], [], []
    clipped = 0
    # HA's homography is exact only for a pure rotation about the camera centre, whatever the pivot asked.
    pivot, beta = ("cam", 0.0) if synth.rotation_only else (params.pivot, params.beta)
    T_ee_pivot = pivot_transform(pivot, camera.T_ee_cam)
    T_pivot_ee = invert(T_ee_pivot)
    static = demo.static_window()
    grasp_step = int(static[-1]) + 1 if len(static) else len(demo)
    for k in steps:
        eps = T_ee_pivot @ sample_noise(rng, params.n_aug, params.alpha, beta) @ T_pivot_ee
        T_world_eetilde = perturb(demo.T_world_ee[k], eps)
        T_ee_eedes, gripper = decode_action(demo.actions[k], action_scale)
        if params.label == EXPERT_RULE:
            if labeler is None:
                raise ValueError("label 'expert' needs a labeler (spartn.sim.labels.ExpertLabeler)")
            label, was_clipped = clip_action(labeler.label(label_state, T_world_eetilde, int(k)))
        else:
            T_label = label_at_step(params.label, eps, demo.T_world_ee, T_ee_eedes, int(k), grasp_step,
                                    params.label_k)
            label = encode_action(T_label, np.full(params.n_aug, gripper), action_scale)
            label, was_clipped = clip_action(label)
        clipped += int(was_clipped.sum())
        rendered = synth.render(state, T_world_eetilde @ camera.T_ee_cam)
        images.append(np.where(mask, demo.images[k][None], rendered).astype(np.uint8))
        poses.append(T_world_eetilde)
        actions.append(label)
        src.append(np.full(params.n_aug, k, dtype=np.int64))
        pert.append(pose_to_vector(eps))
        if demo.gripper_qpos is not None:
            qpos.append(np.repeat(demo.gripper_qpos[k][None], params.n_aug, axis=0))
    h, w = camera.height, camera.width
    m = len(steps) * params.n_aug
    out = Demo(
        name=demo.name,
        images=np.concatenate(images) if images else np.zeros((0, h, w, 3), np.uint8),
        T_world_ee=np.concatenate(poses) if poses else np.zeros((0, 4, 4)),
        actions=np.concatenate(actions) if actions else np.zeros((0, 7)),
        gripper_qpos=np.concatenate(qpos) if qpos else None,
        rewards=np.zeros(m),
        dones=np.zeros(m, dtype=bool),
        object=demo.object,
        success=demo.success,
        extras={
            "source_step": np.concatenate(src) if src else np.zeros(0, np.int64),
            "perturbation": np.concatenate(pert) if pert else np.zeros((0, 6)),
        },
        attrs={k: v for k, v in demo.attrs.items() if k == "scene"},
    )
    return out, {"samples": m, "clipped": clipped}
