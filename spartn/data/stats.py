"""Per-step action statistics of a dataset: how far each stored action rotates and translates the hand.

The inputs of Algorithm 1 (the demos' actions a_k) and the outputs of its lines 12–14 (the corrective labels
T_eetilde_eedes and the perturbations ε of an augmented set) as distributions, so a user can choose SPARTN's
α and β (Eq. 7) against what their own demonstrations do in one step (``spartn info FILE --actions``).
"""

from __future__ import annotations

import numpy as np

from spartn.data.hdf5 import load_demos
from spartn.geometry import decode_action, pose_from_vector, rotation_angle


def _summary(values: np.ndarray) -> dict:
    """``{"median", "p90", "max"}`` of (n,) values (numpy's linear-interpolation percentiles); None when n = 0."""
    if len(values) == 0:
        return {"median": None, "p90": None, "max": None}
    return {"median": float(np.median(values)), "p90": float(np.percentile(values, 90)), "max": float(values.max())}


def step_motion(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 4, 4) relative transforms → (geodesic rotation angle ``|log R|`` in degrees, ``|t|`` in mm), each (n,)."""
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    return np.degrees(rotation_angle(T[:, :3, :3])), 1000.0 * np.linalg.norm(T[:, :3, 3], axis=1)


def motion_summary(T: np.ndarray) -> dict:
    """(n, 4, 4) relative transforms → distributions of their rotation angle (degrees) and translation (mm).

    Returns ``{"rotation_deg": {"median", "p90", "max"}, "translation_mm": {...}}``; the angle is the geodesic
    one, ``|log R|``, the translation the Euclidean norm of ``t``.
    """
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    if len(T) == 0:
        return {"rotation_deg": _summary(np.zeros(0)), "translation_mm": _summary(np.zeros(0))}
    rot, trans = step_motion(T)
    return {"rotation_deg": _summary(rot), "translation_mm": _summary(trans)}


def action_stats(path) -> dict:
    """Rotation / translation distributions of every open-gripper step's action in a DESIGN §3 file.

    Actions are decoded to ``T_ee_eedes`` with the file's ``action_scale`` (DESIGN §2). Steps whose gripper
    command closes (g > 0: the grasp and lift) are left out and counted, as they are not approach motion.
    On an augmented file the actions are SPARTN's corrective labels ``ε⁻¹ @ T_ee_eedes`` (Eq. 6), and the
    perturbations ε themselves (``perturbation``, ``[tx, ty, tz, rx, ry, rz]``) are summarised too, over the
    same steps.

    Returns:
        ``{"path", "augmented", "action_scale", "open_steps", "close_steps_excluded",
        "actions": motion_summary, "perturbation": motion_summary (augmented files only)}``.
    Raises:
        DatasetError: the file breaks DESIGN §3.
    """
    demos, meta = load_demos(path, images=False)
    actions = np.concatenate([d.actions for d in demos])
    augmented = all("perturbation" in d.extras for d in demos)
    T_ee_eedes, gripper = decode_action(actions, meta.action_scale)
    is_open = gripper <= 0.0
    out = {
        "path": str(path),
        "augmented": augmented,
        "action_scale": np.asarray(meta.action_scale, dtype=float).tolist(),
        "open_steps": int(is_open.sum()),
        "close_steps_excluded": int((~is_open).sum()),
        "actions": motion_summary(T_ee_eedes[is_open]),
    }
    if augmented:
        eps = pose_from_vector(np.concatenate([d.extras["perturbation"] for d in demos]).astype(np.float64))
        out["perturbation"] = motion_summary(eps[is_open])
    return out


def action_stats_heading(stats: dict) -> str:
    """One line: over how many steps the statistics run and how many were excluded."""
    kind = "augmented labels" if stats["augmented"] else "actions"
    return (f"{kind}: {stats['open_steps']} open-gripper steps ({stats['close_steps_excluded']} close steps "
            f"excluded), decoded with action_scale {[round(v, 4) for v in stats['action_scale']]}")


def action_stats_table(stats: dict):
    """A rich table of :func:`action_stats`: one row per quantity, columns median / p90 / max
    (:func:`action_stats_heading` is the line that says over which steps)."""
    from rich.table import Table

    table = Table(title="per-step motion")
    for col in ("", "median", "p90", "max"):
        table.add_column(col, justify="right" if col else "left")
    parts = [("labels" if stats["augmented"] else "actions", stats["actions"])]
    if "perturbation" in stats:
        parts.append(("perturbation ε", stats["perturbation"]))
    for name, summary in parts:
        for key, unit in (("rotation_deg", "rotation (°)"), ("translation_mm", "translation (mm)")):
            q = summary[key]
            cells = ("—" if q[k] is None else f"{q[k]:.2f}" for k in ("median", "p90", "max"))
            table.add_row(f"{name}: {unit}", *cells)
    return table
