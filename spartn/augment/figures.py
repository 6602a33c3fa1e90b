"""``show-aug``: look at what Algorithm 1 produced — original view, perturbed renders, oracle renders, labels.

Each row is one source step k: the recorded view I_k, then a few augmented samples Ĩ_k with the corrective
translation drawn as an arrow from the end-effector's current position to the desired one (both projected into
the perturbed camera), then (simulation only) the oracle's render at the same perturbed poses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spartn.data import CameraInfo, load_demos
from spartn.geometry import decode_action, invert


def project(K: np.ndarray, T_world_cam: np.ndarray, p_world: np.ndarray) -> np.ndarray:
    """Pixel (u, v) of world point(s) (..., 3) in a camera; pixel centres at integer + ½ (as everywhere)."""
    p_cam = (invert(T_world_cam) @ np.append(p_world, 1.0))[:3]
    uvw = K @ p_cam
    return uvw[:2] / max(uvw[2], 1e-9) - 0.5


def show_augmented(
    aug_path, source_path, demo: int, out, samples: int = 4, rows: int = 3, oracle: bool | None = None
) -> Path:
    """Write a PNG grid for one demo of an augmented set (see module docstring). Returns the PNG path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (aug,), meta = load_demos(aug_path, [f"demo_{demo}"], kind="augmented")
    (src,), _ = load_demos(source_path, [f"demo_{demo}"], kind="demonstrations")
    camera: CameraInfo = meta.camera
    steps = np.unique(aug.extras["source_step"])
    steps = steps[np.linspace(0, len(steps) - 1, min(rows, len(steps))).round().astype(int)]
    use_oracle = ("scene" in src.attrs) if oracle is None else oracle
    scene = None
    if use_oracle:
        from spartn.augment.synthesizers import OracleSynthesizer

        scene = OracleSynthesizer().fit(src, camera, meta.gripper_mask)
    cols = 1 + samples * (2 if scene is not None else 1)
    fig, axes = plt.subplots(len(steps), cols, figsize=(1.6 * cols, 1.7 * len(steps)), squeeze=False)
    synth = str(meta.attrs.get("synthesizer", "?"))
    for r, k in enumerate(steps):
        idx = np.flatnonzero(aug.extras["source_step"] == k)[:samples]
        axes[r, 0].imshow(src.images[k])
        axes[r, 0].set_title(f"step {k}: original", fontsize=7)
        T_label, _ = decode_action(aug.actions[idx], meta.action_scale)
        for j, i in enumerate(idx):
            ax = axes[r, 1 + j]
            ax.imshow(aug.images[i])
            T_cam = aug.T_world_ee[i] @ camera.T_ee_cam
            start = project(camera.K, T_cam, aug.T_world_ee[i][:3, 3])
            end = project(camera.K, T_cam, (aug.T_world_ee[i] @ T_label[j])[:3, 3])
            ax.annotate("", xy=end, xytext=start, arrowprops={"arrowstyle": "->", "color": "magenta", "lw": 1.2})
            t, rot = aug.extras["perturbation"][i, :3] * 1000, np.degrees(aug.extras["perturbation"][i, 3:])
            ax.set_title(f"{synth} |t|={np.linalg.norm(t):.1f}mm |r|={np.abs(rot).max():.0f}°", fontsize=6)
            if scene is not None:
                rgb = OracleSynthesizer().render(scene, T_cam[None])[0]
                rgb = np.where(meta.gripper_mask[..., None], src.images[k], rgb)
                axes[r, 1 + samples + j].imshow(rgb)
                axes[r, 1 + samples + j].set_title("oracle, same pose", fontsize=6)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"{Path(aug_path).name} demo_{demo}: arrows = corrective translation (label)", fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    if scene is not None:
        scene.close()
    return out
