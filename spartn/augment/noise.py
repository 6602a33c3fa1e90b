"""NoiseDist's bounds from the demonstrations themselves (Eq. 7's α and β, "auto"; issue 17).

The paper tuned α and β by hand, separately for simulation (0.2 rad, 3 mm) and the real robot (0.05 rad, 0.4 mm).
``auto`` sets each to a multiple of the demos' own 90th-percentile motion in one step (open-gripper actions,
decoded with the file's ``action_scale``), so a perturbation is never larger than what a demonstration itself
does in one step, whoever collected it: α = c · p90(|rotation| per step), β = c · p90(|translation| per step).
"""

from __future__ import annotations

import numpy as np

#: The statistic ``auto`` scales: the demos' 90th percentile of per-step motion.
AUTO_PERCENTILE = 90


def auto_noise_bounds(dataset, multiple: float = 1.0) -> dict:
    """``{"alpha": rad, "beta": m, "rotation_p90_rad", "translation_p90_m", "multiple"}`` of a DESIGN §3 file.

    Raises ValueError when the file has no open-gripper step to measure.
    """
    from spartn.data.stats import action_stats

    if multiple <= 0:
        raise ValueError(f"noise multiple must be positive, got {multiple}")
    stats = action_stats(dataset)
    rot, trans = stats["actions"]["rotation_deg"]["p90"], stats["actions"]["translation_mm"]["p90"]
    if rot is None or trans is None:
        raise ValueError(f"{dataset}: no open-gripper step to set --alpha/--beta auto from")
    rot_rad, trans_m = float(np.deg2rad(rot)), float(trans) / 1000.0
    return {"alpha": multiple * rot_rad, "beta": multiple * trans_m, "rotation_p90_rad": rot_rad,
            "translation_p90_m": trans_m, "multiple": float(multiple)}


def resolve_noise(dataset, alpha, beta, multiple: float = 1.0) -> tuple[float, float, dict | None]:
    """(α, β, record) with either bound given as ``"auto"`` replaced by :func:`auto_noise_bounds`; ``record`` is
    what an augmented file's attrs keep about the rule (None when neither is auto)."""
    auto = [name for name, v in (("alpha", alpha), ("beta", beta)) if isinstance(v, str) and v == "auto"]
    if not auto:
        return float(alpha), float(beta), None
    bounds = auto_noise_bounds(dataset, multiple)
    a = bounds["alpha"] if "alpha" in auto else float(alpha)
    b = bounds["beta"] if "beta" in auto else float(beta)
    return a, b, {"auto": auto, **bounds}


__all__ = ["AUTO_PERCENTILE", "auto_noise_bounds", "resolve_noise"]
