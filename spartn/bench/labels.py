"""``spartn bench labels``: what each corrective label rule asks for, and how far it is from the expert's re-plan.

Issue 17 asks which label a reactive policy can learn. Before any policy is trained this measures, on the same
perturbations ε (the augment stage's own per-demo generator, so the same seed gives the same ε as ``spartn
augment``), for each rule:

- the motion the label asks for (rotation in degrees, translation in mm: median / p90 of the *clipped* label, as
  training sees it) beside the demos' own actions;
- the share of labels clipped to the action bounds;
- its disagreement with the ``expert`` rule (the scripted expert re-planned at the perturbed pose and step, i.e.
  the label DART and DAgger train on): the rotation angle and translation of ``T_rule⁻¹ @ T_expert``, and how often
  the gripper commands differ.

No image is rendered: the synthesizer is a stub, so the cost is the expert's re-planning alone.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from spartn.augment.labels import LABEL_RULES
from spartn.augment.pipeline import EXPERT_RULE, AugmentParams, augment_demo
from spartn.data import load_demos
from spartn.data.stats import _summary, motion_summary, step_motion
from spartn.geometry import decode_action, invert


class _NoRender:
    """A synthesizer that renders black frames: label statistics need no image."""

    rotation_only = False

    def __init__(self, height: int, width: int):
        self.shape = (height, width, 3)

    def render(self, state, T_world_cam):
        return np.zeros((len(np.asarray(T_world_cam).reshape(-1, 4, 4)), *self.shape), np.uint8)


def _rounded(d: dict, digits: int = 2) -> dict:
    return {k: (None if v is None else round(v, digits)) for k, v in d.items()}


def _rounded_motion(T: np.ndarray) -> dict:
    """``spartn info --actions``' summary (``motion_summary``) of (n, 4, 4) transforms, rounded."""
    return {k: _rounded(v) for k, v in motion_summary(T).items()}


def bench_labels(data=None, demos: int = 8, n_aug: int = 8, alpha: float = 0.2, beta: float = 0.003,
                 rules=(*LABEL_RULES, EXPERT_RULE), label_k: int = 3, steps=(5, 13), seed: int = 0,
                 pivot="ee") -> dict:
    """Per-rule label statistics on ``demos`` demos of ``data`` (default: collect them with the simulator).

    Returns ``{"rules": {rule: {"rotation_deg", "translation_mm", "clipped", "vs_expert"}}, "demos_actions": …,
    "samples", "alpha", "beta", ...}``; ``vs_expert`` is present when ``expert`` is among ``rules`` (it then needs
    simulator demos).
    """
    rules = tuple(rules)
    for r in rules:
        AugmentParams(label=r)  # one clear error for an unknown rule
    with tempfile.TemporaryDirectory() as tmp:
        if data is None:
            from spartn.sim.collect import collect

            data = collect("train", episodes=demos, seed=seed, out=Path(tmp) / "demos.hdf5", quiet=True)
        loaded, meta = load_demos(data, images=False)
        loaded = loaded[:demos]
    synth = _NoRender(meta.camera.height, meta.camera.width)
    mask = np.zeros((meta.camera.height, meta.camera.width), bool)
    labels = {r: [] for r in rules}
    clipped = dict.fromkeys(rules, 0)
    demo_T = []
    labeler = None
    if EXPERT_RULE in rules:
        from spartn.augment.synthesizers import expert_labeler

        labeler = expert_labeler()
    for demo in loaded:
        if demo.images is None or demo.images.shape[1:] != synth.shape:
            demo.images = np.zeros((len(demo), *synth.shape), np.uint8)
        open_steps = demo.actions[:, 6] < 0
        demo_T.append(decode_action(demo.actions[open_steps], meta.action_scale)[0])
        state = labeler.fit(demo) if labeler is not None else None
        try:
            for r in rules:
                params = AugmentParams(synthesizer="none", n_aug=n_aug, alpha=alpha, beta=beta, steps=steps,
                                       seed=seed, pivot=pivot, label=r, label_k=label_k)
                out, stats = augment_demo(demo, meta.camera, mask, synth, None, params, meta.action_scale,
                                          labeler=labeler if r == EXPERT_RULE else None,
                                          label_state=state if r == EXPERT_RULE else None)
                labels[r].append(out.actions)
                clipped[r] += stats["clipped"]
        finally:
            if state is not None:
                state.close()
    result = {}
    decoded = {r: decode_action(np.concatenate(labels[r]), meta.action_scale) for r in rules}
    for r in rules:
        T, _ = decoded[r]
        entry = {**_rounded_motion(T), "clipped": round(clipped[r] / max(len(T), 1), 3)}
        if EXPERT_RULE in rules:
            T_e, g_e = decoded[EXPERT_RULE]
            d_rot, d_trans = step_motion(invert(T) @ T_e)
            entry["vs_expert"] = {
                "rotation_deg": _rounded({"mean": float(d_rot.mean()), **_summary(d_rot)}),
                "translation_mm": _rounded({"mean": float(d_trans.mean()), **_summary(d_trans)}),
                "gripper_disagreement": round(float(np.mean(np.sign(decoded[r][1]) != np.sign(g_e))), 3),
            }
        result[r] = entry
    return {
        "rules": result,
        "demo_actions": _rounded_motion(np.concatenate(demo_T) if demo_T else np.zeros((0, 4, 4))),
        "samples_per_rule": int(sum(len(a) for a in labels[rules[0]])) if rules else 0,
        "demos": len(loaded),
        "n_aug": n_aug,
        "alpha": alpha,
        "beta": beta,
        "steps": list(steps) if steps is not None else "static",
        "label_k": label_k,
        "pivot": pivot if isinstance(pivot, str) else list(pivot),
        "seed": seed,
    }


__all__ = ["bench_labels"]
