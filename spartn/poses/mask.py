"""Estimate the gripper mask M from the demonstrations themselves (input M of Alg. 1, paper §3.3, Fig. 3).

For users without a segmentation: the camera is rigid on the hand and the fingers are open before the
grasp, so gripper pixels keep their colour in every static-window frame of every demo while the scene
behind them moves — up to shading, which changes as the hand turns under a fixed light. The per-pixel
temporal spread of *chromaticity* (shading-invariant) is therefore low on the gripper and high elsewhere;
Otsu's threshold on its logarithm separates the two. Plain background regions can also be steady, so only
steady regions that touch the image border (the fingers enter the view from its edge) are kept, and holes
are filled.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def chromaticity_spread(stacks: Sequence[np.ndarray]) -> np.ndarray:
    """Per-pixel spread of chromaticity over every frame of every stack: (H, W) float.

    Chromaticity ``c = (rgb + 8) / Σ(rgb + 8)`` is invariant to the shading changes a rigid gripper sees as
    the hand turns under a fixed light (measured on the benchmark: the gripper's raw RGB spread is 18–23
    levels, as much as the smooth table's; its chromaticity spread is ~0.001 against ≥ 0.02 for 95% of the
    scene). Returns the RMS deviation from the per-pixel median chromaticity.

    Args:
        stacks: sequence of (N_i, H, W, 3) uint8 frame stacks (one per demo, gripper open).
    """
    frames = np.concatenate([np.asarray(s, dtype=np.float32) for s in stacks], axis=0)
    if len(frames) < 2:
        raise ValueError(f"need at least 2 frames to estimate a gripper mask, got {len(frames)}")
    frames += 8.0  # keeps near-black pixels' chromaticity from being pure noise
    chroma = frames / frames.sum(axis=-1, keepdims=True)
    median = np.median(chroma, axis=0)
    return np.sqrt(np.mean(np.sum((chroma - median) ** 2, axis=-1), axis=0))


def otsu_threshold(values: np.ndarray, bins: int = 256) -> float:
    """Otsu's threshold of a 1-D sample: the cut maximising the between-class variance."""
    values = np.asarray(values, dtype=np.float64).ravel()
    hist, edges = np.histogram(values, bins=bins)
    centres = 0.5 * (edges[:-1] + edges[1:])
    w0 = np.cumsum(hist)
    w1 = w0[-1] - w0
    m0 = np.cumsum(hist * centres)
    mu0 = m0 / np.maximum(w0, 1)
    mu1 = (m0[-1] - m0) / np.maximum(w1, 1)
    between = w0 * w1 * (mu0 - mu1) ** 2
    return float(centres[int(np.argmax(between[:-1]))])


def estimate_gripper_mask(stacks: Sequence[np.ndarray], dilate: int = 1) -> np.ndarray:
    """The gripper mask M (H, W) bool, 1 = gripper, from frames where the scene moves but the gripper does not.

    Args:
        stacks: sequence of (N_i, H, W, 3) uint8 stacks, one per demo (use each demo's static window).
        dilate: grow the mask by this many pixels (the segmentation mask of the benchmark is dilated by 1).
    Returns:
        (H, W) bool.
    """
    from scipy import ndimage

    # log with a floor of 1e-3 (sub-percent chromaticity jitter): gripper and scene become two clear modes.
    score = np.log(chromaticity_spread(stacks) + 1e-3)
    steady = score <= otsu_threshold(score)
    steady = ndimage.binary_opening(steady, iterations=1)
    labels, n = ndimage.label(steady)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    keep = np.isin(labels, border[border > 0])
    mask = ndimage.binary_fill_holes(keep)
    if dilate > 0:
        mask = ndimage.binary_dilation(mask, iterations=dilate)
    return mask


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two (H, W) bool masks (1.0 when both are empty)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = np.sum(a | b)
    return 1.0 if union == 0 else float(np.sum(a & b) / union)


def estimate_mask_file(path, demos: list[int] | None = None, dilate: int = 1, max_frames: int = 400) -> dict:
    """Estimate the gripper mask of a dataset file and compare it with ``/spartn/gripper_mask``.

    Args:
        path: a DESIGN §3 file. demos: demo indices (default all). dilate: see :func:`estimate_gripper_mask`.
        max_frames: cap on the frames loaded (evenly over demos), to bound memory.
    Returns:
        ``{"mask": (H, W) bool, "iou": float, "demos": int, "frames": int, "pixels": int,
        "reference_pixels": int}``.
    """
    from spartn.data import load_demos
    from spartn.data.hdf5 import demo_names
    from spartn.data.schema import DatasetError, demo_key

    names = demo_names(path) if demos is None else [demo_key(i) for i in demos]
    loaded, meta = load_demos(path, names)
    stacks = []
    per_demo = max(2, max_frames // max(1, len(loaded)))
    for demo in loaded:
        window = demo.static_window()
        if len(window) < 2:
            window = np.arange(len(demo))
        pick = window[np.linspace(0, len(window) - 1, min(per_demo, len(window))).astype(int)]
        stacks.append(demo.images[pick])
    frames = sum(len(s) for s in stacks)
    if frames < 2:
        raise DatasetError(path, None, "obs/robot0_eye_in_hand_image", "need at least 2 frames to estimate a mask")
    mask = estimate_gripper_mask(stacks, dilate=dilate)
    return {
        "mask": mask,
        "iou": iou(mask, meta.gripper_mask),
        "demos": len(loaded),
        "frames": int(frames),
        "pixels": int(mask.sum()),
        "reference_pixels": int(np.asarray(meta.gripper_mask).sum()),
    }
