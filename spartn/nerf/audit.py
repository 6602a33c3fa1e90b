"""Fidelity audit of demo fields (Algorithm 1 line 17: how good is ``Ĩ_k``?), given an oracle renderer.

Two numbers per field, gripper region excluded (mask M):
  (a) *held-out*: frames of the static window the field was not trained on (``FieldConfig.holdout_every``),
      against the recorded images;
  (b) *perturbed*: SPARTN perturbations ε (Eq. 7: Euler angles ~ U(±α), translation ~ U(±β), α = 0.2 rad,
      β = 3 mm in sim) of the training poses, ``T_world_camtilde = T_world_ee @ ε @ T_ee_cam``, against the
      simulator's oracle render of the same static scene at the same pose (robot hidden).
Fields whose perturbed (else held-out) PSNR is below a floor are flagged so augmentation can skip or warn.
The oracle is a function handed in; the simulator's, and the audit of a whole dataset and the NeRF benchmark
that use it, live in :mod:`spartn.bench.nerf`.

A perturbed view also shows surfaces that no training view saw (rotated in past the image border, or hidden by
the gripper in every training view). No field can know them, so the audit splits the score: with the oracle's
depth, :func:`observed_pixels` finds the pixels whose surface point some training view saw, unmasked and
unoccluded, and ``psnr_perturbed_observed`` scores only those (``unobserved_fraction`` is the rest). The pre-demo
scan views a field trained on (``info["scan_views"]``) count as training views.
"""

from __future__ import annotations

import numpy as np

from spartn.geometry import invert, sample_noise
from spartn.nerf.field import Field
from spartn.nerf.metrics import psnr, ssim
from spartn.nerf.rays import pixel_directions
from spartn.nerf.render import render

PSNR_FLOOR = 25.0


def perturbed_cameras(demo, camera, steps, rng: np.random.Generator, per_step: int, alpha: float,
                      beta: float) -> np.ndarray:
    """(len(steps) · per_step, 4, 4) perturbed camera poses ``T_world_ee @ ε @ T_ee_cam`` (DESIGN §2)."""
    steps = np.repeat(np.asarray(steps, int), per_step)
    eps = sample_noise(rng, len(steps), alpha, beta)
    return demo.T_world_ee[steps] @ eps @ camera.T_ee_cam


def observed_pixels(T_world_target, depth_target, T_world_src, depth_src, K, mask=None,
                    rel_tol: float = 0.02, abs_tol: float = 0.005) -> np.ndarray:
    """(B, H, W) bool: target pixels whose surface point some source view saw.

    Each target pixel is back-projected at its true depth (``depth_target``, camera z-depth, e.g. the
    simulator's depth buffer) and projected into every source view; it counts as observed if it lands inside
    a source image, outside ``mask`` (H, W) there (the gripper, never trained on), and the source's true depth
    at that pixel agrees with the point's (within ``rel_tol`` · z + ``abs_tol``: not occluded there).

    Args:
        T_world_target: (B, 4, 4) target camera poses; depth_target: (B, H, W).
        T_world_src: (J, 4, 4) source (training) camera poses; depth_src: (J, H, W).
        K: (3, 3) intrinsics shared by all views.
    """
    T_t = np.asarray(T_world_target, dtype=np.float64).reshape(-1, 4, 4)
    T_s = np.asarray(T_world_src, dtype=np.float64).reshape(-1, 4, 4)
    depth_target = np.asarray(depth_target, dtype=np.float64).reshape(len(T_t), *np.shape(depth_target)[-2:])
    depth_src = np.asarray(depth_src, dtype=np.float64).reshape(len(T_s), *np.shape(depth_src)[-2:])
    H, W = depth_target.shape[1:]
    K = np.asarray(K, dtype=np.float64)
    blocked = np.zeros((H, W), bool) if mask is None else np.asarray(mask, bool)
    x_cam = pixel_directions(K, H, W)[None] * depth_target[..., None]  # (B, H, W, 3)
    x_world = np.einsum("bij,bhwj->bhwi", T_t[:, :3, :3], x_cam) + T_t[:, None, None, :3, 3]
    seen = np.zeros((len(T_t), H, W), bool)
    for T_src_world, d_src in zip(invert(T_s), depth_src, strict=True):  # the ~10-20 training views
        p = x_world @ T_src_world[:3, :3].T + T_src_world[:3, 3]
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = K[0, 0] * p[..., 0] / z + K[0, 2]
            v = K[1, 1] * p[..., 1] / z + K[1, 2]
        inside = (z > 1e-6) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        ui = np.clip(np.nan_to_num(u), 0, W - 1).astype(int)
        vi = np.clip(np.nan_to_num(v), 0, H - 1).astype(int)
        seen |= inside & ~blocked[vi, ui] & (np.abs(d_src[vi, ui] - z) <= rel_tol * z + abs_tol)
    return seen


def audit_field(field: Field, demo, camera, gripper_mask, alpha: float = 0.2, beta: float = 0.003,
                per_step: int = 2, seed: int = 0, oracle=None, baked=None, far: float | None = None) -> dict:
    """PSNR/SSIM of one field on its held-out frames and at SPARTN perturbations (oracle permitting).

    ``oracle`` maps T_world_cam (B, 4, 4) to the true (rgb (B, H, W, 3), z-depth (B, H, W)) of the static
    scene (e.g. :func:`spartn.bench.nerf.oracle_renderer`); ``far`` is its camera's far plane in metres, whose
    pixels ``psnr_perturbed_near`` also leaves out (None: that score and ``far_pixel_fraction`` are not given).

    With ``baked`` (:func:`spartn.nerf.splat.bake`), the perturbed views are also rendered by the point
    renderer the augmentation uses (``psnr_perturbed_splat``, ``ssim_perturbed_splat``, ``splat_hole_fraction``).
    """
    H, W = camera.height, camera.width
    out: dict = {"demo": demo.name}
    held = field.info.get("heldout_steps", [])
    if held:
        r, _ = render(field, demo.T_world_cam(camera)[held], camera.K, H, W)
        out["psnr_heldout"] = psnr(r, demo.images[held], gripper_mask)
        out["ssim_heldout"] = ssim(r, demo.images[held], gripper_mask)
    if oracle is not None:
        train = field.info.get("train_steps") or demo.static_window().tolist()
        rng = np.random.default_rng(np.random.SeedSequence([seed, int(demo.name.rsplit("_", 1)[1])]))
        T = perturbed_cameras(demo, camera, train, rng, per_step, alpha, beta)
        r, _ = render(field, T, camera.K, H, W)
        o, o_depth = oracle(T)
        out["psnr_perturbed"] = psnr(r, o, gripper_mask)
        out["ssim_perturbed"] = ssim(r, o, gripper_mask)
        M = np.asarray(gripper_mask, bool)
        T_train = demo.T_world_cam(camera)[train]
        scan = field.info.get("scan_views") or []
        if scan:  # the pre-demo scan views the field trained on see scene too
            T_train = np.concatenate([np.asarray(demo.scan["T_world_ee"])[scan] @ camera.T_ee_cam, T_train])
        out["scan_views"] = len(scan)
        seen = observed_pixels(T, o_depth, T_train, oracle(T_train)[1], camera.K, M)
        unseen = M[None] | ~seen
        out["psnr_perturbed_observed"] = psnr(r, o, unseen) if not unseen.all() else None
        out["unobserved_fraction"] = float(np.mean(~seen[:, ~M]))
        # Pixels at the far plane: past the floor, or (datasets collected with the old 2 m far plane) floor
        # clipped by camera z-depth, which changes when the camera rotates, so that floor every training view
        # clipped (white) can appear in a perturbed view. Also reported without them.
        if far is not None:
            clipped = o_depth >= 0.9 * far
            far_px = M[None] | clipped
            out["psnr_perturbed_near"] = psnr(r, o, far_px)
            out["far_pixel_fraction"] = float(np.mean(clipped))
        if baked is not None:
            from spartn.nerf.splat import render_splat

            s, holes = render_splat(field, baked, T, camera.K, H, W)
            out["psnr_perturbed_splat"] = psnr(s, o, gripper_mask)
            out["ssim_perturbed_splat"] = ssim(s, o, gripper_mask)
            out["splat_hole_fraction"] = float(holes[:, ~M].mean())
    return out
