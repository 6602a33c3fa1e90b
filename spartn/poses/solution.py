"""The camera poses the NeRF is trained on and the map that brings perturbed poses into it (Alg. 1 lines 4–5).

``camera_poses(demo, camera, gripper_mask, method=...)`` is what the NeRF and augmentation stages call
(``--poses {calibration,colmap}``):

* ``calibration`` (simulation, exact): ``T_nerf_cam_k = T_world_cam_k``, ``T_nerf_world = I``.
* ``colmap`` (real robot, App. C.2): COLMAP registers the static-window frames (plus the pre-demo scan,
  §5.1); Eq. 8–10 give β and ``T_nerf_world_k``; the field is trained on the *metric* COLMAP poses
  ``T_nerf_cam_k = (R[H_k], Trans[H_k] / β)`` so a perturbed world pose enters the field as
  ``T_nerf_world_k @ T_world_camtilde`` — ``world_to_nerf_camera(T_world_camtilde, T_nerf_world_k, beta=1.0)``.
  Hence ``PoseSolution.beta`` (the scale *into the trained field*) is 1.0 and COLMAP's own scale is
  ``PoseSolution.beta_colmap``.

A COLMAP model that registers fewer than 3 frames, or whose Eq. 8 fit disagrees with calibration, is never
used silently: it raises :class:`PoseError` (one line naming file, demo and field) or, with
``fallback="calibration"``, returns the calibration solution with ``fallback_reason`` set.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from spartn.data.schema import IMAGE_KEY, DatasetError
from spartn.geometry import world_to_nerf_camera
from spartn.poses.align import Alignment, align, calibration_poses
from spartn.poses.colmap import ColmapError, ColmapResult, colmap_poses

METHODS = ("calibration", "colmap")
FALLBACKS = (None, "calibration")
#: Below this many registered frames neither β (Eq. 8) nor a field can be trusted.
MIN_REGISTERED = 3
#: Eq. 8 residual / RMS relative translation above which COLMAP's geometry disagrees with calibration.
MAX_RELATIVE_RESIDUAL = 0.25
#: A trusted model registering at least this fraction of the frames ends the search at once; otherwise the
#: trusted attempt that registered most frames is kept.
GOOD_REGISTRATION = 0.9
#: Mean disagreement (degrees) of the per-frame ``T_nerf_world_k`` rotations (Eq. 10) that is tolerated.
MAX_FRAME_SPREAD_DEG = 5.0


class PoseError(DatasetError):
    """Camera poses for a demo could not be estimated or trusted. One line: ``FILE: demo_3: field: reason``."""


@dataclass
class PoseSolution:
    """Training poses of one demo's static window, in the field's frame.

    frames: (N,) demo step indices (``demo.static_window()`` unless chosen).
    T_nerf_cam: (N, 4, 4) OpenCV camera-to-field poses the NeRF is trained on (metric). Frames COLMAP did
        not register get ``T_nerf_world_mean @ T_world_cam_k`` (their calibration pose brought in).
    T_nerf_world: (N, 4, 4) per-frame world → field transforms (Eq. 10; identity for calibration).
    registered: (N,) bool, frames with a COLMAP pose (all True for calibration).
    beta: scale to pass to ``world_to_nerf_camera`` for *this* field: 1.0 (the field is metric).
    beta_colmap: COLMAP units per metre (Eq. 8); 1.0 for calibration.
    method: ``"calibration"`` or ``"colmap"``; fallback_reason: why COLMAP was replaced by calibration.
    alignment / colmap: the diagnostics behind a COLMAP solution (None for calibration).
    scan_T_nerf_cam: (S, 4, 4) poses of registered pre-demo scan views (NaN rows if unregistered), or None.
    """

    frames: np.ndarray
    T_nerf_cam: np.ndarray
    T_nerf_world: np.ndarray
    registered: np.ndarray
    beta: float = 1.0
    beta_colmap: float = 1.0
    method: str = "calibration"
    fallback_reason: str | None = None
    T_nerf_world_mean: np.ndarray = field(default_factory=lambda: np.eye(4))
    alignment: Alignment | None = None
    colmap: ColmapResult | None = None
    scan_T_nerf_cam: np.ndarray | None = None
    attempts: int = 0
    #: ``"incremental"`` (COLMAP's own SfM, the paper's path) or ``"calibrated"`` (COLMAP triangulation + bundle
    #: adjustment started from the calibration poses, used when incremental mapping fails the checks).
    colmap_mode: str | None = None

    def demo_poses(self, demo, camera) -> np.ndarray:
        """(len(demo), 4, 4) field-frame poses for *every* step (``spartn.nerf.fit_demo(poses=...)``): the
        solution's poses on ``frames``, the calibration pose brought in by ``T_nerf_world_mean`` elsewhere."""
        T = self.T_nerf_world_mean @ calibration_poses(demo, camera)
        T[self.frames] = self.T_nerf_cam
        return T

    def T_nerf_world_at(self, step: int) -> np.ndarray:
        """(4, 4) world → field transform for demo step ``step``: its own Eq. 10 frame if registered, else the mean."""
        hit = np.flatnonzero((self.frames == step) & self.registered)
        return self.T_nerf_world[hit[0]] if len(hit) else self.T_nerf_world_mean

    def to_nerf(self, T_world_cam: np.ndarray, step: int | None = None) -> np.ndarray:
        """Perturbed world camera poses (..., 4, 4) → field poses (Eq. 3–4, Alg. 1 line 16).

        With ``step`` the per-frame ``T_nerf_world_k`` of that source step is used (the paper's choice: the
        calibration error of frame k cancels), otherwise the mean frame.
        """
        T = self.T_nerf_world_mean if step is None else self.T_nerf_world_at(step)
        return world_to_nerf_camera(T_world_cam, T, beta=self.beta)


def calibration_solution(demo, camera, frames: np.ndarray | None = None, reason: str | None = None) -> PoseSolution:
    """The exact-calibration solution: field frame = world (paper App. C.1, simulation)."""
    frames = demo.static_window() if frames is None else np.asarray(frames)
    T = calibration_poses(demo, camera)[frames]
    n = len(frames)
    return PoseSolution(
        frames=frames,
        T_nerf_cam=T,
        T_nerf_world=np.broadcast_to(np.eye(4), (n, 4, 4)).copy(),
        registered=np.ones(n, bool),
        method="calibration",
        fallback_reason=reason,
    )


def check_alignment(alignment: Alignment, registered: int, total: int) -> str | None:
    """Why a COLMAP solution must not be used, or None when it passes."""
    if alignment.relative_residual > MAX_RELATIVE_RESIDUAL:
        return (f"COLMAP disagrees with calibration: beta fit residual {alignment.residual_mm:.1f} mm "
                f"({100 * alignment.relative_residual:.0f}% of the motion, limit {100 * MAX_RELATIVE_RESIDUAL:.0f}%)")
    if alignment.frame_spread_deg > MAX_FRAME_SPREAD_DEG:
        return (f"COLMAP rotations disagree with calibration by {alignment.frame_spread_deg:.1f} deg on average "
                f"(limit {MAX_FRAME_SPREAD_DEG:.0f})")
    return None


def trusted_alignment(T_world_cam: np.ndarray, result) -> tuple[Alignment | None, str | None]:
    """Align a COLMAP result to calibration and judge it: (alignment, None) if usable, else (maybe None, reason)."""
    n_reg = int(np.sum(result.registered))
    if n_reg < MIN_REGISTERED:
        return None, f"COLMAP registered {n_reg}/{len(result.registered)} frames (need >= {MIN_REGISTERED})"
    try:
        alignment = align(T_world_cam, result)
    except ValueError as err:
        return None, f"beta fit failed: {err}"
    return alignment, check_alignment(alignment, n_reg, len(result.registered))


def _colmap_attempt(images, T_world_cam, camera, gripper_mask, scan, T_scan, mode, matcher, seed, upsample):
    """One COLMAP run (``mode`` incremental | calibrated) + alignment; returns (result, alignment, reason-or-None)."""
    init = dict(init_poses=T_world_cam, init_poses_scan=T_scan) if mode == "calibrated" else {}
    try:
        result = colmap_poses(images, K=camera.K, mask=gripper_mask, matcher=matcher, scan_images=scan,
                              seed=seed, upsample=upsample, **init)
    except ColmapError as err:
        return None, None, str(err)
    alignment, reason = trusted_alignment(T_world_cam, result)
    return result, alignment, reason


def camera_poses(
    demo,
    camera,
    gripper_mask: np.ndarray | None,
    method: str = "calibration",
    fallback: str | None = None,
    frames: np.ndarray | None = None,
    T_world_cam: np.ndarray | None = None,
    matcher: str = "sequential",
    seed: int = 0,
    upsample: int = 2,
    attempts: int = 3,
    path=None,
) -> PoseSolution:
    """Training poses for one demo's NeRF (Alg. 1 lines 4–5), by calibration or by COLMAP (App. C.2).

    Args:
        demo: a :class:`spartn.data.Demo` (images, ``T_world_ee``, optional ``scan``).
        camera: its :class:`spartn.data.CameraInfo` (K is held fixed in COLMAP).
        gripper_mask: (H, W) bool, 1 = gripper (masked out of COLMAP's features).
        method: ``"calibration"`` or ``"colmap"``. fallback: None (raise) or ``"calibration"``.
        frames: demo steps to use (default ``demo.static_window()``, §3.3).
        T_world_cam: (len(demo), 4, 4) calibration poses to align against (default from ``demo``;
            the verification passes corrupted ones here).
        matcher / seed / upsample: COLMAP settings. attempts: COLMAP runs tried before giving up, in the
            order incremental mapping → calibration-initialised triangulation + bundle adjustment →
            incremental with the other matcher and seed+1 → calibrated again. A near-planar tabletop
            sometimes sends incremental mapping into a self-consistent but wrong model (measured: ~1 in 3
            synthetic scenes); the calibration check rejects it and the calibrated mode recovers.
        path: the dataset file, for error messages.
    Returns:
        :class:`PoseSolution`. Raises :class:`PoseError` (a :class:`DatasetError`) when COLMAP fails and
        no fallback is allowed.
    """
    if method not in METHODS:
        raise PoseError(path or "", demo.name, None, f"pose method must be one of {METHODS}, got {method!r}")
    if fallback not in FALLBACKS:
        raise PoseError(path or "", demo.name, None, f"fallback must be one of {FALLBACKS}, got {fallback!r}")
    frames = demo.static_window() if frames is None else np.asarray(frames)
    if method == "calibration":
        return calibration_solution(demo, camera, frames)
    T_calib = calibration_poses(demo, camera) if T_world_cam is None else np.asarray(T_world_cam, np.float64)
    T_calib = T_calib[frames]
    images = np.asarray(demo.images)[frames]
    scan = None if not demo.scan else np.asarray(demo.scan["images"])
    T_scan = None if not demo.scan else np.asarray(demo.scan["T_world_ee"]) @ camera.T_ee_cam
    reason = f"only {len(frames)} frames in the static window (need >= {MIN_REGISTERED})"
    result = alignment = None
    tried = 0
    if len(frames) >= MIN_REGISTERED:
        other = "exhaustive" if matcher == "sequential" else "sequential"
        plan = [("incremental", matcher, seed), ("calibrated", matcher, seed), ("incremental", other, seed + 1),
                ("calibrated", other, seed + 1)][: max(1, attempts)]
        best = None
        for mode, m, s in plan:
            tried += 1
            attempt = _colmap_attempt(images, T_calib, camera, gripper_mask, scan, T_scan, mode, m, s, upsample)
            if attempt[2] is None:
                if best is None or attempt[0].num_registered > best[0][0].num_registered:
                    best = (attempt, mode)
                if attempt[0].registered.mean() >= GOOD_REGISTRATION:
                    break
            reason = attempt[2]
        if best is not None:
            (result, alignment, reason), mode = best
    if reason is not None:
        if fallback == "calibration":
            warnings.warn(f"{demo.name}: {reason}; falling back to calibration poses", stacklevel=2)
            sol = calibration_solution(demo, camera, frames, reason=reason)
            sol.attempts = tried
            return sol
        raise PoseError(path or "", demo.name, f"obs/{IMAGE_KEY}", reason)

    reg = result.registered
    T_nerf_cam = np.empty((len(frames), 4, 4))
    T_nerf_cam[reg] = result.H_nerf_cam[reg]
    T_nerf_cam[reg, :3, 3] /= alignment.beta  # Eq. 9: the field is trained in metres
    T_nerf_world = np.broadcast_to(alignment.T_nerf_world_mean, (len(frames), 4, 4)).copy()
    T_nerf_world[reg] = alignment.T_nerf_world
    # Unregistered frames: their calibration pose brought into the field with the mean frame.
    T_nerf_cam[~reg] = alignment.T_nerf_world_mean @ T_calib[~reg]
    scan_T = None
    if result.H_nerf_cam_scan is not None:
        scan_T = result.H_nerf_cam_scan.copy()
        scan_T[:, :3, 3] /= alignment.beta
    return PoseSolution(
        frames=frames,
        T_nerf_cam=T_nerf_cam,
        T_nerf_world=T_nerf_world,
        registered=reg.copy(),
        beta=1.0,
        beta_colmap=alignment.beta,
        method="colmap",
        T_nerf_world_mean=alignment.T_nerf_world_mean,
        alignment=alignment,
        colmap=result,
        scan_T_nerf_cam=scan_T,
        attempts=tried,
        colmap_mode=mode,
    )
