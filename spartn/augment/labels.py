"""Corrective label rules: Algorithm 1 line 14 (``ã_k``) and the alternatives measured against it (issue 17).

Given the demo's relative action ``a_k = T_ee_eedes`` at step k and a perturbation ε (the perturbed pose is
``T_world_ee_k @ ε``), each rule returns the relative action ``T_eetilde_eedes`` a policy should take from the
perturbed pose. All are pure functions over (n, 4, 4) arrays; the gripper dimension is copied by the caller.

- ``paper`` (Eq. 6): ``ε⁻¹ @ a_k``: back onto the demo's next pose in one step, whatever ε.
- ``future`` (DMD, Zhang et al. 2024): ``ε⁻¹ @ T_ee_k⁻¹ @ T_ee_{k+K}``: towards the demo's pose K steps ahead, as one
  action (the caller clips it to the action bounds). K = 1 is ``paper`` on a demo whose poses follow its actions.
- ``deadline`` (GA-DDPG's re-planned labels): ``ε⁻¹ @ a_k @ ε^{1 − 1/r}`` with r the demo's steps left to its
  grasp: the step lands on the demo's next pose still perturbed by ``ε^{1 − 1/r}``, so the perturbation decays
  linearly and is gone when the demo grasps. ``ε^s`` scales ε's rotation vector and translation by s (the same
  straight SE(3) path as the expert's). r = 1 is ``paper``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from spartn.geometry import corrective_action, invert

LABEL_RULES = ("paper", "future", "deadline")


def scale_pose(T: np.ndarray, s) -> np.ndarray:
    """``T^s`` on the straight path: (n, 4, 4) poses, (n,) or scalar s → rotation vector and translation × s.

    ``scale_pose(T, 0) = I``, ``scale_pose(T, 1) = T``; for a pure rotation or a pure translation it is the
    matrix power (``T^½ @ T^½ = T``).
    """
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    s = np.broadcast_to(np.asarray(s, dtype=np.float64), (len(T),))
    out = np.tile(np.eye(4), (len(T), 1, 1))
    rotvec = Rotation.from_matrix(T[:, :3, :3]).as_rotvec()
    out[:, :3, :3] = Rotation.from_rotvec(rotvec * s[:, None]).as_matrix()
    out[:, :3, 3] = T[:, :3, 3] * s[:, None]
    return out


def paper_label(eps: np.ndarray, T_ee_eedes: np.ndarray) -> np.ndarray:
    """Eq. 6: ``ε⁻¹ @ a_k`` (:func:`spartn.geometry.corrective_action`). eps (n, 4, 4), T_ee_eedes (4, 4) or
    (n, 4, 4) → (n, 4, 4)."""
    return corrective_action(eps, T_ee_eedes)


def future_label(eps: np.ndarray, T_world_ee_k: np.ndarray, T_world_ee_future: np.ndarray) -> np.ndarray:
    """DMD's rule: ``ε⁻¹ @ T_ee_k⁻¹ @ T_ee_future`` (n, 4, 4): from the perturbed pose to the demo's future pose."""
    return invert(np.asarray(eps, dtype=np.float64)) @ (invert(T_world_ee_k) @ np.asarray(T_world_ee_future))


def deadline_label(eps: np.ndarray, T_ee_eedes: np.ndarray, remaining) -> np.ndarray:
    """``ε⁻¹ @ a_k @ ε^{1 − 1/r}`` (n, 4, 4), r = ``remaining`` ≥ 1 steps to the demo's grasp (scalar or (n,))."""
    eps = np.asarray(eps, dtype=np.float64).reshape(-1, 4, 4)
    r = np.maximum(np.asarray(remaining, dtype=np.float64), 1.0)
    return corrective_action(eps, T_ee_eedes) @ scale_pose(eps, 1.0 - 1.0 / r)


def label_at_step(rule: str, eps: np.ndarray, T_world_ee: np.ndarray, T_ee_eedes: np.ndarray, k: int,
                  grasp_step: int, k_ahead: int = 1) -> np.ndarray:
    """The corrective relative actions (n, 4, 4) of ``rule`` at step ``k`` of a demo.

    Args:
        rule: one of :data:`LABEL_RULES`.
        eps: (n, 4, 4) perturbations at step k.
        T_world_ee: (N, 4, 4) the demo's poses.
        T_ee_eedes: (4, 4) the demo's decoded action at step k.
        grasp_step: the demo's first closing step (its static window is ``[0, grasp_step)``); ``deadline``'s
            r = grasp_step − k, and ``future`` looks at most to the pose there.
        k_ahead: ``future``'s K ≥ 1.
    """
    if rule == "paper":
        return paper_label(eps, T_ee_eedes)
    if rule == "future":
        if k_ahead < 1:
            raise ValueError(f"future label: k_ahead must be >= 1, got {k_ahead}")
        j = min(k + int(k_ahead), int(grasp_step), len(T_world_ee) - 1)
        return future_label(eps, T_world_ee[k], T_world_ee[j])
    if rule == "deadline":
        return deadline_label(eps, T_ee_eedes, max(int(grasp_step) - k, 1))
    raise ValueError(f"unknown label rule {rule!r}: choose one of {', '.join(LABEL_RULES)}")


__all__ = ["LABEL_RULES", "deadline_label", "future_label", "label_at_step", "paper_label", "scale_pose"]
