"""View synthesizers for Algorithm 1 line 17 (``NeRF-Render``): one protocol, three implementations.

A synthesizer turns a demonstration into a renderable *state* once (``fit``, Alg. 1 line 9), then renders the
view from any camera pose in the world frame (``render``). The pipeline in :mod:`spartn.augment.pipeline` does
not know which one it drives, so SPARTN, the homography baseline (HA) and the simulator oracle share every line
of perturbation, labelling, splicing and writing.

* ``nerf``       — the per-demo radiance field of :mod:`spartn.nerf` (the paper's method).
* ``homography`` — HA (paper §4.2): pure-rotation perturbations, the original view warped by ``K·R·K⁻¹``.
* ``oracle``     — simulation only: the simulator re-renders the static scene at the perturbed pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from spartn.data import CameraInfo, Demo
from spartn.geometry import invert, world_to_nerf_camera


class Synthesizer(Protocol):
    """``fit(demo, camera, gripper_mask) -> state``; ``render(state, T_world_cam (B,4,4)) -> (B,H,W,3) uint8``."""

    name: str
    #: True when only rotations can be synthesized (HA): the pipeline then samples β = 0.
    rotation_only: bool

    def fit(self, demo: Demo, camera: CameraInfo, gripper_mask: np.ndarray) -> Any: ...

    def render(self, state: Any, T_world_cam: np.ndarray) -> np.ndarray: ...


# ----------------------------------------------------------------------------------------------- homography
@dataclass
class HomographyState:
    images: np.ndarray  # (N, H, W, 3) uint8, the demo's frames
    T_world_cam: np.ndarray  # (N, 4, 4)
    K: np.ndarray  # (3, 3)


def homography_warp(image: np.ndarray, K: np.ndarray, R_src_dst: np.ndarray, fill: str = "black") -> np.ndarray:
    """Render a camera rotated in place by ``R_src_dst`` from the source view (pure-rotation homography).

    A pixel x̃ of the rotated (destination) camera sees the ray ``K⁻¹ x̃`` in its frame, i.e. ``R_src_dst K⁻¹ x̃``
    in the source camera's frame, which projects to ``x = K R_src_dst K⁻¹ x̃`` (up to scale). Bilinear
    sampling; pixels that fall outside the source view, or behind it, are black (``fill="black"``) or repeat the
    nearest edge pixel (``fill="edge"``: no black border telling the policy which rotation was applied).

    Args:
        image: (H, W, 3) uint8 source view.
        K: (3, 3) intrinsics (shared by both cameras).
        R_src_dst: (B, 3, 3) or (3, 3) rotation of the destination camera in the source camera's frame.
    Returns:
        (B, H, W, 3) uint8 (or (H, W, 3) for a single rotation).
    """
    import torch
    import torch.nn.functional as F

    if fill not in ("black", "edge"):
        raise ValueError(f"fill {fill!r}: expected 'black' or 'edge'")
    single = np.ndim(R_src_dst) == 2
    R = np.asarray(R_src_dst, dtype=np.float64).reshape(-1, 3, 3)
    h, w = image.shape[:2]
    v, u = np.mgrid[0:h, 0:w]
    pix = np.stack([u + 0.5, v + 0.5, np.ones_like(u, dtype=np.float64)], axis=-1).reshape(-1, 3)  # pixel centres
    Hmat = K @ R @ np.linalg.inv(K)  # (B, 3, 3)
    src = pix @ np.swapaxes(Hmat, -1, -2)  # (B, HW, 3); matmul is ~5x faster than the einsum here
    in_front = src[..., 2] > 1e-9
    z = np.where(in_front, src[..., 2], 1.0)
    x, y = src[..., 0] / z, src[..., 1] / z
    # grid_sample's normalised coordinates with align_corners=False: −1 and +1 are the outer pixel edges.
    grid = np.stack([2 * x / w - 1, 2 * y / h - 1], axis=-1)
    grid[~in_front] = 2.0  # outside → zeros padding
    img = torch.from_numpy(image).permute(2, 0, 1)[None].float().expand(len(R), -1, -1, -1)
    out = F.grid_sample(
        img,
        torch.from_numpy(grid.reshape(len(R), h, w, 2)).float(),
        mode="bilinear",
        padding_mode="zeros" if fill == "black" else "border",
        align_corners=False,
    )
    out = out.permute(0, 2, 3, 1).round().clamp(0, 255).to(torch.uint8).numpy()
    return out[0] if single else out


@dataclass
class HomographySynthesizer:
    """HA: render pure rotations of a recorded camera by warping its image (no 3D model).

    ``render`` finds, for each requested pose, the demo frame whose camera centre is nearest (for HA's
    rotation-only ε it is exactly the perturbed step's own centre) and warps that frame by the relative rotation.
    """

    name: str = "homography"
    rotation_only: bool = True
    #: Requests whose camera centre is further than this from every frame are an error, not a silent bad warp.
    max_center_offset: float = 1e-6
    #: Out-of-view pixels: "black" (the warp's natural result) or "edge" (nearest edge pixel repeated).
    fill: str = "black"

    def fit(self, demo: Demo, camera: CameraInfo, gripper_mask: np.ndarray) -> HomographyState:
        return HomographyState(images=demo.images, T_world_cam=demo.T_world_cam(camera), K=camera.K)

    def render(self, state: HomographyState, T_world_cam: np.ndarray) -> np.ndarray:
        T_world_cam = np.asarray(T_world_cam, dtype=np.float64).reshape(-1, 4, 4)
        dist = np.linalg.norm(T_world_cam[:, None, :3, 3] - state.T_world_cam[None, :, :3, 3], axis=-1)
        src = np.argmin(dist, axis=1)
        if np.any(dist[np.arange(len(src)), src] > self.max_center_offset):
            raise ValueError("homography synthesis needs pure rotations of a recorded camera (translation given)")
        out = np.empty((len(T_world_cam), *state.images.shape[1:]), dtype=np.uint8)
        for k in np.unique(src):
            sel = np.flatnonzero(src == k)
            R_src_dst = (invert(state.T_world_cam[k]) @ T_world_cam[sel])[:, :3, :3]
            out[sel] = homography_warp(state.images[k], state.K, R_src_dst, fill=self.fill)
        return out


# ------------------------------------------------------------------------------------------------------ nerf
@dataclass
class NerfState:
    field: Any
    K: np.ndarray
    height: int
    width: int
    #: World → field frame (Eq. 3) and COLMAP scale β (Eq. 4); identity and 1 with calibration poses.
    T_nerf_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    beta: float = 1.0
    #: The field baked into points (``renderer="splat"``), or None for volume rendering.
    baked: Any = None
    #: What ``fit`` did with the field: "reused", "fitted" / "refitted" (saved to ``nerf_dir``) or "unsaved".
    field_action: str = ""


@dataclass
class NerfSynthesizer:
    """SPARTN: one radiance field per demo, read from and written to ``nerf_dir`` when given.

    A field in ``nerf_dir`` is used only if it is this demo's (:func:`spartn.nerf.demo.field_match`: the hash of
    the views it was fitted on, recomputed from the demo at hand); a field of other inputs raises
    :class:`spartn.data.StaleArtefactError`, or with ``refit=True`` is refitted and saved over. A missing field
    is fitted and saved there. Without ``nerf_dir`` every field is fitted and dropped after use.

    ``renderer="splat"`` (default) bakes the field into RGB-D points from its training views once per demo
    and splats them, volume-rendering only the pixels no point covers (:mod:`spartn.nerf.splat`; ~10× faster
    at SPARTN's perturbations, within a few tenths of a dB of volume rendering); ``"volume"`` ray-marches
    every pixel.
    """

    name: str = "nerf"
    rotation_only: bool = False
    nerf_dir: Path | None = None
    config: Any = None
    #: where fields are fitted and rendered (None: CUDA if this process sees one, and any cached field is used;
    #: a device: a cached field fitted on another kind of device is refitted, see field_match).
    device: str | None = None
    poses: str = "calibration"
    fallback: str | None = None
    renderer: str = "splat"
    #: Refit (and save over) cached fields that were fitted on other inputs instead of refusing them.
    refit: bool = False

    def __post_init__(self):
        if isinstance(self.config, dict):  # as the augmented set's attrs record it
            from spartn.nerf import FieldConfig

            self.config = FieldConfig.from_dict(self.config)

    def fit(self, demo: Demo, camera: CameraInfo, gripper_mask: np.ndarray) -> NerfState:
        from spartn import nerf

        if self.renderer not in ("splat", "volume"):
            raise ValueError(f"renderer {self.renderer!r}: expected 'splat' or 'volume'")
        T_nerf_world, beta, train_poses = np.eye(4), 1.0, None
        if self.poses == "colmap":
            from spartn.poses import camera_poses

            sol = camera_poses(demo, camera, gripper_mask, method="colmap", fallback=self.fallback)
            # The field is metric in COLMAP's frame (sol.beta == 1); one world→field transform for the demo.
            T_nerf_world, beta = sol.T_nerf_world_mean, float(sol.beta)
            train_poses = sol.demo_poses(demo, camera)  # a pose for every step, as fit_demo expects
        from spartn.nerf.demo import field_match, stale_field_error
        from spartn.nerf.field import read_field_header

        cached = Path(self.nerf_dir) / f"{demo.name}.field" if self.nerf_dir else None
        header = read_field_header(cached) if cached is not None and cached.exists() else None
        fld, action = None, "unsaved" if cached is None else "fitted"
        if header is not None:
            status, detail = field_match(header, demo, camera, gripper_mask, self.config, poses=train_poses,
                                         device=self.device)
            if status == "same":
                fld, action = nerf.Field.load(cached, device=self.device), "reused"
            elif not self.refit:
                raise stale_field_error(cached, detail)
            else:
                action = "refitted"
        if fld is None:
            fld = nerf.fit_demo(demo, camera, gripper_mask, config=self.config, poses=train_poses, device=self.device)
            if cached is not None:
                fld.save(cached)
        baked = None
        if self.renderer == "splat":
            from spartn.nerf.splat import bake

            steps = fld.info.get("train_steps") or demo.static_window().tolist()
            src = (train_poses if train_poses is not None else demo.T_world_cam(camera))[steps]
            baked = bake(fld, src, camera.K, camera.height, camera.width, gripper_mask)
        return NerfState(fld, camera.K, camera.height, camera.width, T_nerf_world, beta, baked, action)

    def render(self, state: NerfState, T_world_cam: np.ndarray) -> np.ndarray:
        from spartn import nerf

        T_nerf_cam = world_to_nerf_camera(np.asarray(T_world_cam).reshape(-1, 4, 4), state.T_nerf_world, state.beta)
        if state.baked is not None:
            from spartn.nerf.splat import render_splat

            return render_splat(state.field, state.baked, T_nerf_cam, state.K, state.height, state.width)[0]
        rgb, _ = nerf.render(state.field, T_nerf_cam, state.K, state.height, state.width)
        return rgb


# ---------------------------------------------------------------------------------------------------- oracle
@dataclass
class OracleSynthesizer:
    """Simulation only: re-render the demo's static scene at the requested pose (the upper bound of NeRF)."""

    name: str = "oracle"
    rotation_only: bool = False

    def fit(self, demo: Demo, camera: CameraInfo, gripper_mask: np.ndarray):
        from spartn.sim.benchmarks import scene_from_attrs

        if "scene" not in demo.attrs:
            from spartn.data import DatasetError

            raise DatasetError("<dataset>", demo.name, "attrs/scene", "missing: the oracle needs simulator demos")
        return scene_from_attrs(demo.attrs["scene"])  # the demo's own simulator, scene config and image size

    def render(self, state, T_world_cam: np.ndarray) -> np.ndarray:
        rgb, _ = state.render_wrist(np.asarray(T_world_cam).reshape(-1, 4, 4))
        return np.asarray(rgb).reshape(-1, *rgb.shape[-3:])


def expert_labeler():
    """The ``expert`` label rule's labeler (simulation only, like the oracle): the scripted expert re-plans at each
    perturbed pose (:class:`spartn.sim.labels.ExpertLabeler`)."""
    from spartn.sim.labels import ExpertLabeler

    return ExpertLabeler()


SYNTHESIZERS = {"nerf": NerfSynthesizer, "homography": HomographySynthesizer, "oracle": OracleSynthesizer}


def make_synthesizer(name: str, **kwargs) -> Synthesizer:
    """Build a synthesizer by name (``nerf``, ``homography``, ``oracle``); kwargs go to its dataclass."""
    if name not in SYNTHESIZERS:
        raise ValueError(f"unknown synthesizer {name!r}; choose one of {', '.join(SYNTHESIZERS)}")
    cls = SYNTHESIZERS[name]
    allowed = {f for f in cls.__dataclass_fields__}
    return cls(**{k: v for k, v in kwargs.items() if k in allowed})
