"""COLMAP camera poses ``{H_nerf_cam_k}`` of one demonstration (Alg. 1 line 5, paper §3.3, App. C.2).

On a real robot the calibrated poses ``T_world_cam_k`` are too noisy for a sharp NeRF, so SPARTN trains the
field on structure-from-motion poses instead. This module runs pycolmap (≥ 4.0, CPU only): SIFT feature
extraction with the gripper masked out, sequential or exhaustive matching, incremental mapping. The demo's
frames and its optional pre-demo scan views (§5.1) are registered together in one reconstruction.

Conventions:
  * ``K`` follows the project's convention (``spartn.sim.scene.intrinsics``, ``spartn.nerf.rays``): OpenCV
    axes with pixel (u, v) spanning [u, u+1), i.e. pixel centres at u + 0.5 — COLMAP's own convention, so
    K goes to COLMAP's PINHOLE model unchanged.
  * Images may be upsampled by an integer factor before feature extraction (SIFT finds few features in
    96² frames); ``K`` is scaled with them and returned at the original resolution.
  * ``H_nerf_cam`` is OpenCV camera-to-COLMAP-world, in COLMAP's arbitrary units (hence H, not T; Eq. 4).
"""

from __future__ import annotations

import contextlib
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from spartn.geometry import invert

MATCHERS = ("sequential", "exhaustive")
#: A calibration-initialised frame needs this many triangulated points to count as registered
#: (COLMAP's own ``abs_pose_min_num_inliers`` for incremental registration is 30).
MIN_POINTS_PER_IMAGE = 30


@dataclass
class ColmapResult:
    """One COLMAP reconstruction of a demo (the largest model if COLMAP split it).

    registered: (N,) bool — demo frames that have a pose.
    H_nerf_cam: (N, 4, 4) OpenCV camera-to-COLMAP-world; NaN rows for unregistered frames.
    K: (3, 3) intrinsics used (the given K, or COLMAP's estimate), at the input resolution.
    num_points3D: triangulated points in the model.
    scan_registered / H_nerf_cam_scan: the same for the pre-demo scan views (None without a scan).
    mean_reprojection_error: pixels at the upsampled resolution.
    upsample: the feature-extraction upsampling factor that was used.
    """

    registered: np.ndarray
    H_nerf_cam: np.ndarray
    K: np.ndarray
    num_points3D: int
    scan_registered: np.ndarray | None = None
    H_nerf_cam_scan: np.ndarray | None = None
    mean_reprojection_error: float = float("nan")
    upsample: int = 1

    @property
    def num_registered(self) -> int:
        return int(np.sum(self.registered))


class ColmapError(RuntimeError):
    """COLMAP produced no usable reconstruction (not a dataset problem: the images gave too few matches)."""


def _colmap_params(K: np.ndarray, upsample: int) -> str:
    """K (3, 3) → COLMAP PINHOLE ``fx,fy,cx,cy`` at ``upsample``× resolution (same pixel-centre convention)."""
    params = (K[0, 0] * upsample, K[1, 1] * upsample, K[0, 2] * upsample, K[1, 2] * upsample)
    return ",".join(repr(float(v)) for v in params)


def _opencv_K(camera, upsample: int) -> np.ndarray:
    """A COLMAP camera (PINHOLE / SIMPLE_PINHOLE) → (3, 3) K at the input resolution."""
    fx, fy = float(camera.focal_length_x), float(camera.focal_length_y)
    cx, cy = float(camera.principal_point_x), float(camera.principal_point_y)
    return np.array([[fx / upsample, 0.0, cx / upsample], [0.0, fy / upsample, cy / upsample], [0.0, 0.0, 1.0]])


def _dilate(mask: np.ndarray, pixels: int) -> np.ndarray:
    from scipy.ndimage import binary_dilation

    return binary_dilation(mask, iterations=pixels) if pixels > 0 else mask


def _write_inputs(root: Path, names: list[str], images: np.ndarray, mask: np.ndarray | None, upsample: int):
    """PNG frames (upsampled, bicubic) and COLMAP masks ``masks/<name>.png`` (0 = ignore, 255 = use)."""
    from PIL import Image

    (root / "images").mkdir(parents=True, exist_ok=True)
    (root / "masks").mkdir(parents=True, exist_ok=True)
    h, w = images.shape[1:3]
    size = (w * upsample, h * upsample)
    # Grow the gripper by 2 px: SIFT descriptors straddling its edge would match gripper, not scene.
    keep = np.full((h, w), 255, np.uint8) if mask is None else np.where(_dilate(mask, 2), 0, 255).astype(np.uint8)
    keep_img = Image.fromarray(keep).resize(size, Image.NEAREST)
    for name, img in zip(names, images, strict=True):
        Image.fromarray(np.asarray(img, np.uint8)).resize(size, Image.BICUBIC).save(root / "images" / name)
        keep_img.save(root / "masks" / f"{name}.png")


@contextlib.contextmanager
def _workdir(workdir):
    if workdir is None:
        with tempfile.TemporaryDirectory(prefix="spartn-colmap-") as tmp:
            yield Path(tmp)
    else:
        path = Path(workdir)
        path.mkdir(parents=True, exist_ok=True)
        yield path


def _pipeline_options(pycolmap, K_fixed: bool, seed: int):
    opts = pycolmap.IncrementalPipelineOptions()
    if K_fixed:
        # Known intrinsics (calibrated robot camera): never let BA trade focal length for depth.
        opts.ba_refine_focal_length = False
        opts.ba_refine_principal_point = False
        opts.ba_refine_extra_params = False
        opts.mapper.abs_pose_refine_focal_length = False
        opts.mapper.abs_pose_refine_extra_params = False
    # A wrist approach is small, mostly-forward motion seen in few features: COLMAP's defaults
    # (100 initial inliers, 16° initial triangulation angle, 10-image models) reject it outright.
    opts.mapper.init_min_num_inliers = 40
    opts.mapper.init_min_tri_angle = 6.0
    opts.min_model_size = 3
    opts.min_num_matches = 15
    # One thread + fixed seeds: the same images give the same poses.
    opts.num_threads = 1
    opts.random_seed = int(seed)
    opts.mapper.random_seed = int(seed)
    opts.mapper.num_threads = 1
    opts.triangulation.random_seed = int(seed)
    return opts


def _triangulate_and_adjust(pycolmap, database: Path, root: Path, T_world_cam: dict, options, K_fixed: bool):
    """COLMAP point triangulation from given poses + global bundle adjustment (poses, points; K fixed if known)."""
    with pycolmap.Database.open(database) as db:
        cameras, images = db.read_all_cameras(), db.read_all_images()
    model = pycolmap.Reconstruction()
    for camera in cameras:
        model.add_camera_with_trivial_rig(camera)
    for image in images:
        T_cam_world = invert(T_world_cam[image.name])
        model.add_image_with_trivial_frame(
            pycolmap.Image(name=image.name, camera_id=image.camera_id, image_id=image.image_id),
            pycolmap.Rigid3d(T_cam_world[:3]),
        )
    out = root / "triangulated"
    out.mkdir(exist_ok=True)
    model = pycolmap.triangulate_points(model, database, root / "images", out, options=options)
    ba = pycolmap.BundleAdjustmentOptions()
    ba.refine_focal_length = not K_fixed
    ba.refine_extra_params = False
    ba.refine_principal_point = False
    ba.print_summary = False
    ba.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
    ba.ceres.solver_options.num_threads = 1
    config = pycolmap.BundleAdjustmentConfig()
    for image_id in model.reg_image_ids():
        config.add_image(image_id)
    # Fix the 7-DoF gauge on two cameras: left free, the scale drifts (measured: β fell to 0.3 on a
    # benchmark demo) and the solve is ill-conditioned.
    config.fix_gauge(pycolmap.BundleAdjustmentGauge.TWO_CAMS_FROM_WORLD)
    for _ in range(2):  # the second pass starts from the first's optimum (cheap, tightens convergence)
        pycolmap.create_default_bundle_adjuster(ba, config, model).solve()
    # Frames that see few triangulated points are barely constrained (bundle adjustment lets them drift):
    # they do not count as registered, as an incremental mapper would not have registered them either.
    for image in list(model.images.values()):
        if image.num_points3D < MIN_POINTS_PER_IMAGE and image.has_pose:
            model.deregister_frame(image.frame_id)
    if model.num_points3D() == 0:
        raise ColmapError("COLMAP triangulated no point from the calibration poses (too few verified matches)")
    return model


def colmap_poses(
    images: np.ndarray,
    K: np.ndarray | None = None,
    mask: np.ndarray | None = None,
    matcher: str = "sequential",
    scan_images: np.ndarray | None = None,
    workdir=None,
    seed: int = 0,
    upsample: int = 2,
    overlap: int = 10,
    init_poses: np.ndarray | None = None,
    init_poses_scan: np.ndarray | None = None,
    peak_threshold: float = 0.002,
    verbose: bool = False,
) -> ColmapResult:
    """Structure-from-motion poses of a demo's frames (and its scan views) with pycolmap (Alg. 1 line 5).

    Args:
        images: (N, H, W, 3) uint8 demo frames, in time order.
        K: (3, 3) intrinsics (pixel centres at u + 0.5); given → PINHOLE, held fixed; None →
            SIMPLE_PINHOLE, refined.
        mask: (H, W) bool, True = gripper pixel, excluded from feature extraction (paper §3.3).
        matcher: ``"sequential"`` (each frame against the next ``overlap`` and quadratically further ones;
            scan views are placed first in the sequence) or ``"exhaustive"`` (all pairs).
        scan_images: (S, H, W, 3) uint8 optional pre-demo scan views (§5.1), registered together.
        workdir: keep COLMAP's database, PNGs and model here (default: a temporary folder, removed).
        seed: seeds COLMAP's RANSAC and mapper; with one thread the result is reproducible.
        upsample: integer factor applied (bicubic) before SIFT; K is scaled accordingly.
        overlap: sequential matching window.
        init_poses: (N, 4, 4) optional calibration ``T_world_cam`` of the frames (``init_poses_scan`` (S, 4, 4)
            of the scan views). Given → instead of incremental mapping, COLMAP triangulates its verified
            matches from these poses and bundle-adjusts poses and points (robust Cauchy loss): the
            *calibration-initialised* model, immune to the near-planar-tabletop ambiguity that can send
            incremental mapping into a self-consistent but wrong reconstruction. Frames whose points do not
            triangulate keep no pose (unregistered).
        peak_threshold: SIFT's difference-of-Gaussians contrast threshold. COLMAP's 0.0067 suits photos; the
            benchmark's low-contrast wood table at 96² gives too few features with it (calibrated mode
            registered 36/55 benchmark frames at 0.0067, 50/55 at 0.002; synthetic scenes unchanged).
        verbose: let COLMAP log (glog INFO) to stderr.
    Returns:
        :class:`ColmapResult` of the largest model. Raises :class:`ColmapError` if none was built.
    """
    import pycolmap

    if matcher not in MATCHERS:
        raise ValueError(f"matcher must be one of {MATCHERS}, got {matcher!r}")
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ValueError(f"images must be (N, H, W, 3) uint8, got {images.shape} {images.dtype}")
    h, w = images.shape[1:3]
    if mask is not None and np.shape(mask) != (h, w):
        raise ValueError(f"mask must be ({h}, {w}), got {np.shape(mask)}")
    upsample = max(1, int(upsample))
    scan = np.zeros((0, h, w, 3), np.uint8) if scan_images is None else np.asarray(scan_images, np.uint8)
    scan_names = [f"scan_{i:04d}.png" for i in range(len(scan))]
    demo_names = [f"demo_{i:04d}.png" for i in range(len(images))]
    names = scan_names + demo_names

    pycolmap.logging.minloglevel = 0 if verbose else 3  # quiet: our own errors say what failed
    pycolmap.set_random_seed(int(seed))
    with _workdir(workdir) as root:
        _write_inputs(root, names, np.concatenate([scan, images]), mask, upsample)
        database = root / "database.db"
        database.unlink(missing_ok=True)
        reader = pycolmap.ImageReaderOptions()
        reader.mask_path = root / "masks"
        if K is not None:
            reader.camera_model = "PINHOLE"
            reader.camera_params = _colmap_params(np.asarray(K, np.float64), upsample)
        else:
            reader.camera_model = "SIMPLE_PINHOLE"
        extraction = pycolmap.FeatureExtractionOptions()
        extraction.num_threads = 1
        extraction.sift.peak_threshold = float(peak_threshold)
        pycolmap.extract_features(
            database, root / "images", image_names=names, camera_mode=pycolmap.CameraMode.SINGLE,
            reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu,
        )
        matching = pycolmap.FeatureMatchingOptions()
        matching.num_threads = 1
        verification = pycolmap.TwoViewGeometryOptions()
        verification.ransac.random_seed = int(seed)
        # The gripper is masked, so nothing static remains for COLMAP's watermark filter to look for.
        verification.detect_watermark = False
        if matcher == "sequential":
            pairing = pycolmap.SequentialPairingOptions()
            pairing.overlap = int(overlap)
            pairing.num_threads = 1
            pycolmap.match_sequential(database, matching_options=matching, pairing_options=pairing,
                                      verification_options=verification, device=pycolmap.Device.cpu)
        else:
            pairing = pycolmap.ExhaustivePairingOptions()
            pycolmap.match_exhaustive(database, matching_options=matching, pairing_options=pairing,
                                      verification_options=verification, device=pycolmap.Device.cpu)
        sparse = root / "sparse"
        sparse.mkdir(exist_ok=True)
        options = _pipeline_options(pycolmap, K is not None, seed)
        if init_poses is None:
            models = pycolmap.incremental_mapping(database, root / "images", sparse, options=options)
            if not models:
                raise ColmapError(f"COLMAP built no model from {len(names)} images (too few verified matches)")
            model = max(models.values(), key=lambda r: (r.num_reg_images(), r.num_points3D()))
        else:
            init = np.concatenate([np.asarray(init_poses_scan).reshape(-1, 4, 4) if len(scan) else
                                   np.zeros((0, 4, 4)), np.asarray(init_poses, np.float64)])
            model = _triangulate_and_adjust(pycolmap, database, root, dict(zip(names, init, strict=True)),
                                            options, K is not None)
        poses = {}
        for image in model.images.values():
            if image.has_pose:
                T_cam_nerf = np.eye(4)
                T_cam_nerf[:3] = image.cam_from_world().matrix()
                poses[image.name] = invert(T_cam_nerf)
        camera = next(iter(model.cameras.values()))
        K_used = np.asarray(K, np.float64).copy() if K is not None else _opencv_K(camera, upsample)

        def stack(group):
            H = np.full((len(group), 4, 4), np.nan)
            reg = np.zeros(len(group), bool)
            for i, name in enumerate(group):
                if name in poses:
                    H[i], reg[i] = poses[name], True
            return reg, H

        registered, H_nerf_cam = stack(demo_names)
        scan_reg, H_scan = stack(scan_names) if len(scan) else (None, None)
        return ColmapResult(
            registered=registered,
            H_nerf_cam=H_nerf_cam,
            K=K_used,
            num_points3D=int(model.num_points3D()),
            scan_registered=scan_reg,
            H_nerf_cam_scan=H_scan,
            mean_reprojection_error=float(model.compute_mean_reprojection_error()),
            upsample=upsample,
        )
