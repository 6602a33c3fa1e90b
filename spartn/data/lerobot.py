"""LeRobot datasets in and out: Algorithm 1's inputs from a LeRobot dataset, its outputs for LeRobot's trainers.

Through LeRobot's own dataset library (``lerobot.datasets.lerobot_dataset.LeRobotDataset``, the optional extra
``[lerobot]``), in the library's current format (codebase v3.0). One frame per sample:

- ``observation.images.wrist``  (H, W, 3) uint8 wrist view, stored as PNG images (lossless) or, with
  ``video=True``, as an AV1 video (lossy; read back with PyAV, see :class:`VideoFrames`);
- ``observation.state``  (9,) float32: ``T_world_ee`` as position (3) + quaternion xyzw (4), then
  ``robot0_gripper_qpos`` (2);
- ``action``  (7,) float32: our normalised action (DESIGN §2); ``next.reward`` (1,), ``next.done`` (1,) bool;
- ``is_augmented`` (1,) bool, ``source_episode`` (1,) int64 (i of the source ``demo_<i>``), ``source_step`` (1,)
  int64, ``perturbation`` (6,) float32 (ε as ``[tx, ty, tz, rx, ry, rz]``, zero for recorded steps).

Each demo is one episode; the augmented samples made from demo i (an augmented set, DESIGN §3) follow as one
episode each, with ``is_augmented`` true. They are single-frame samples, not trajectories, so they are for
per-frame training (no ``delta_timestamps`` across them). ``meta/info.json`` gets a ``spartn`` entry: the
camera in the calibration-file layout below, ``action_scale``, the demos' names, objects, success flags and
attributes, the validation split, ``env_args``; the gripper mask lies beside it as ``meta/spartn_gripper_mask.png``.

The calibration file that :func:`import_lerobot` takes for a dataset made elsewhere (JSON)::

    {"T_ee_cam": 4x4 (OpenCV camera axes, the wrist camera in the end-effector frame),
     "K": 3x3, "height": H, "width": W,
     "gripper_mask": "mask.png"}      # optional; relative to the JSON's folder; non-zero = gripper pixel

(``spartn estimate-mask FILE --out mask.png`` writes such a mask.)
"""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from spartn.atomic import atomic_dir, atomic_path
from spartn.data.schema import CameraInfo, DatasetError, DatasetMeta, Demo, demo_index
from spartn.errors import SpartnInputError
from spartn.geometry import (
    DEFAULT_ACTION_SCALE,
    clip_action,
    encode_action,
    invert,
    pos_quat_from_pose,
    pose_from_pos_quat,
)

IMAGE_FEATURE = "observation.images.wrist"
STATE_FEATURE = "observation.state"
ACTION_FEATURE = "action"
STATE_NAMES = ["x", "y", "z", "qx", "qy", "qz", "qw", "gripper_qpos_0", "gripper_qpos_1"]
ACTION_NAMES = ["dx", "dy", "dz", "rx", "ry", "rz", "gripper"]
PERTURBATION_NAMES = ["tx", "ty", "tz", "rx", "ry", "rz"]
MASK_FILE = "spartn_gripper_mask.png"
DEFAULT_TASK = "grasp the object"
#: The exact pip lines that install the library beside our torch (README "Bring your own data").
INSTALL_HINT = ('install the lerobot extra: pip install -e ".[lerobot]" && pip install --no-deps lerobot==0.4.4 '
                "(scripts/bootstrap.sh does both)")


def lerobot_dataset_class():
    """``LeRobotDataset``, or a one-line :class:`SpartnInputError` that says how to install it."""
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError as err:
        raise SpartnInputError(f"LeRobot's dataset library is not importable ({err}); {INSTALL_HINT}") from None
    return LeRobotDataset


def features(camera: CameraInfo, video: bool = False) -> dict:
    """The LeRobot feature spec of an exported set (module docstring)."""
    return {
        IMAGE_FEATURE: {"dtype": "video" if video else "image", "shape": (camera.height, camera.width, 3),
                        "names": ["height", "width", "channels"]},
        STATE_FEATURE: {"dtype": "float32", "shape": (9,), "names": STATE_NAMES},
        ACTION_FEATURE: {"dtype": "float32", "shape": (7,), "names": ACTION_NAMES},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
        "is_augmented": {"dtype": "bool", "shape": (1,), "names": None},
        "source_episode": {"dtype": "int64", "shape": (1,), "names": None},
        "source_step": {"dtype": "int64", "shape": (1,), "names": None},
        "perturbation": {"dtype": "float32", "shape": (6,), "names": PERTURBATION_NAMES},
    }


def camera_json(camera: CameraInfo, mask_file: str | None = None) -> dict:
    """The calibration-file layout (module docstring) of ``camera``."""
    out = {"T_ee_cam": np.asarray(camera.T_ee_cam, float).tolist(), "K": np.asarray(camera.K, float).tolist(),
           "height": int(camera.height), "width": int(camera.width)}
    if mask_file is not None:
        out["gripper_mask"] = mask_file
    return out


def read_camera_json(info: dict, base_dir: Path, source) -> tuple[CameraInfo, np.ndarray]:
    """(CameraInfo, gripper mask (H, W) bool) from a calibration dict; the mask path is relative to ``base_dir``.
    No mask: all False (nothing masked). Errors name ``source`` and the field."""
    if not isinstance(info, dict):
        raise DatasetError(source, None, None, "not a JSON object")
    try:
        T = np.asarray(info["T_ee_cam"], dtype=np.float64)
        K = np.asarray(info["K"], dtype=np.float64)
        H, W = int(info["height"]), int(info["width"])
    except KeyError as err:
        raise DatasetError(source, None, str(err.args[0]), "missing (need T_ee_cam, K, height, width)") from None
    except (TypeError, ValueError) as err:
        raise DatasetError(source, None, "T_ee_cam/K/height/width", f"bad value ({err})") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise DatasetError(source, None, "T_ee_cam", f"must be a finite homogeneous 4x4, got shape {T.shape}")
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise DatasetError(source, None, "K", f"must be a finite 3x3, got shape {K.shape}")
    if H <= 0 or W <= 0:
        raise DatasetError(source, None, "height/width", f"must be positive, got {H}x{W}")
    mask = np.zeros((H, W), bool)
    if info.get("gripper_mask") is not None:
        mask_path = base_dir / info["gripper_mask"]
        try:
            m = np.asarray(iio.imread(mask_path))
        except (FileNotFoundError, OSError) as err:
            raise DatasetError(source, None, "gripper_mask", f"cannot read {mask_path} ({err})") from None
        m = m[..., 0] if m.ndim == 3 else m
        if m.shape != (H, W):
            raise DatasetError(source, None, "gripper_mask", f"{mask_path.name} is {m.shape}, camera is {(H, W)}")
        mask = m != 0
    return CameraInfo(K=K, T_ee_cam=T, height=H, width=W), mask


def _frames(demo: Demo, source_episode: int, augmented: bool):
    """The LeRobot frames of one demo (or of the augmented samples of one source demo)."""
    n = len(demo)
    pos, quat = pos_quat_from_pose(demo.T_world_ee)
    qpos = demo.gripper_qpos if demo.gripper_qpos is not None else np.zeros((n, 2))
    state = np.column_stack([pos, quat, qpos]).astype(np.float32)
    rewards = demo.rewards if demo.rewards is not None else np.zeros(n)
    dones = demo.dones if demo.dones is not None else np.arange(n) == n - 1
    steps = demo.extras["source_step"] if augmented else np.arange(n)
    eps = demo.extras["perturbation"] if augmented else np.zeros((n, 6))
    for k in range(n):
        yield {
            IMAGE_FEATURE: demo.images[k],
            STATE_FEATURE: state[k],
            ACTION_FEATURE: np.asarray(demo.actions[k], dtype=np.float32),
            "next.reward": np.array([rewards[k]], dtype=np.float32),
            "next.done": np.array([bool(dones[k])]),
            "is_augmented": np.array([augmented]),
            "source_episode": np.array([source_episode], dtype=np.int64),
            "source_step": np.array([int(steps[k])], dtype=np.int64),
            "perturbation": np.asarray(eps[k], dtype=np.float32),
        }


def _scalar_columns(buffer: dict, spec: dict) -> None:
    """Turn each shape-(1,) feature of the episode buffer into scalars, in place. ``add_frame`` requires (1,)
    arrays, but LeRobot 0.4.4 stores such a feature as a scalar column and hands each (1,) row to ``float()``,
    which NumPy >= 2.4 refuses (TypeError); scalars are what it can store."""
    for key, ft in spec.items():
        if tuple(ft["shape"]) == (1,) and isinstance(buffer.get(key), list):
            buffer[key] = [np.asarray(v).reshape(-1)[0] if isinstance(v, np.ndarray) else v for v in buffer[key]]


def export_lerobot(dataset_path, out_dir, repo_id: str, aug_path=None, fps: int = 10, task: str = DEFAULT_TASK,
                   video: bool = False) -> dict:
    """Write a DESIGN §3 file (and optionally its augmented set) as a LeRobot dataset at ``out_dir``.

    Args:
        dataset_path: the demonstrations; aug_path: an augmented set made from them (optional).
        out_dir: the dataset root (written beside, renamed over it when complete); repo_id: its name
            (``user/name``, as ``LeRobotDataset(repo_id, root=out_dir)`` and ``push_to_hub`` use it).
        fps: the control rate recorded as the dataset's ``fps`` (timestamps are ``frame_index / fps``).
        task: the task string of every frame. video: store the wrist view as video instead of PNG images.
    Returns:
        ``{"episodes", "frames", "augmented_episodes", "augmented_frames", "root"}``.
    """
    from spartn.data.hdf5 import load_demos

    LeRobotDataset = lerobot_dataset_class()
    demos, meta = load_demos(dataset_path, kind="demonstrations")
    aug_demos = []
    if aug_path is not None:
        aug_demos, aug_meta = load_demos(aug_path, kind="augmented")
        if (aug_meta.camera.height, aug_meta.camera.width) != (meta.camera.height, meta.camera.width):
            raise DatasetError(aug_path, None, "camera_info", "image size differs from the demonstrations'")
        known = {d.name for d in demos}
        for d in aug_demos:
            if d.name not in known:
                raise DatasetError(aug_path, d.name, None, f"no source demo {d.name} in {dataset_path}")
    out = Path(out_dir)
    with atomic_dir(out) as tmp:
        ds = LeRobotDataset.create(repo_id, fps=fps, features=features(meta.camera, video), root=tmp,
                                   use_videos=video, image_writer_threads=0)
        iio.imwrite(tmp / "meta" / MASK_FILE, (np.asarray(meta.gripper_mask, bool) * 255).astype(np.uint8))
        ds.meta.info["spartn"] = {
            "camera": camera_json(meta.camera, MASK_FILE),
            "action_scale": np.asarray(meta.action_scale, float).tolist(),
            "env_args": meta.env_args,
            "valid": list(meta.valid),
            "demos": [{"name": d.name, "object": d.object, "success": d.success, "attrs": d.attrs} for d in demos],
            "augmented": aug_path is not None,
        }
        for d, augmented in [(d, False) for d in demos] + [(d, True) for d in aug_demos]:
            for frame in _frames(d, demo_index(d.name), augmented=augmented):
                ds.add_frame({**frame, "task": task})
            _scalar_columns(ds.episode_buffer, ds.features)
            ds.save_episode()
        ds.finalize()
    return {"episodes": len(demos) + len(aug_demos), "frames": sum(map(len, demos)) + sum(map(len, aug_demos)),
            "augmented_episodes": len(aug_demos), "augmented_frames": sum(map(len, aug_demos)), "root": str(out)}


class VideoFrames:
    """The frames of a video-stored image feature, decoded with PyAV (FFmpeg's libraries, bundled in its wheel).

    LeRobot 0.4.4 decodes videos with torchcodec, which needs FFmpeg's shared libraries installed on the system, or
    falls back on ``torchvision.io.VideoReader``, which torchvision 0.29 no longer has. PyAV is what LeRobot's own
    encoder writes the videos with. Each video file (a chunk of episodes) is decoded once, on first use; frames
    are matched to a row by ``from_timestamp + timestamp`` within the dataset's ``tolerance_s``, as LeRobot
    matches them.
    """

    def __init__(self, ds, key: str):
        self.ds, self.key, self._files = ds, key, {}

    def _decode(self, path: Path) -> tuple[np.ndarray, list[np.ndarray]]:
        import av

        if path not in self._files:
            try:
                with av.open(str(path)) as container:
                    decoded = [(float(f.pts * f.time_base), f.to_ndarray(format="rgb24"))
                               for f in container.decode(video=0)]
            except (OSError, av.FFmpegError) as err:
                raise DatasetError(path, None, self.key, f"cannot decode the video ({err})") from None
            decoded.sort(key=lambda tf: tf[0])
            self._files[path] = (np.array([t for t, _ in decoded]), [f for _, f in decoded])
        return self._files[path]

    def at(self, episode: int, timestamp: float) -> np.ndarray:
        """The (H, W, 3) uint8 frame of ``episode`` at ``timestamp`` (s from the episode's start)."""
        ep = self.ds.meta.episodes[episode]
        path = self.ds.root / self.ds.meta.get_video_file_path(episode, self.key)
        times, images = self._decode(path)
        t = float(ep[f"videos/{self.key}/from_timestamp"]) + timestamp
        k = int(np.argmin(np.abs(times - t))) if len(times) else -1
        if k < 0 or abs(times[k] - t) > self.ds.tolerance_s:
            raise DatasetError(path, f"episode {episode}", self.key, f"no frame at {t:.4f} s (within "
                               f"{self.ds.tolerance_s} s)")
        return images[k]


def _uint8_image(x) -> np.ndarray:
    """LeRobot's (3, H, W) float image in [0, 1] → (H, W, 3) uint8 (exact for images stored as PNG)."""
    return np.clip(np.round(np.asarray(x, dtype=np.float64).transpose(1, 2, 0) * 255.0), 0, 255).astype(np.uint8)


def _load(root: Path):
    if not (root / "meta" / "info.json").is_file():
        raise DatasetError(root, None, "meta/info.json", "missing: not a LeRobot dataset folder")
    LeRobotDataset = lerobot_dataset_class()
    try:
        return LeRobotDataset(f"local/{root.name}", root=root)
    except (KeyError, ValueError, FileNotFoundError, OSError) as err:
        raise DatasetError(root, None, None, f"LeRobot cannot load it ({type(err).__name__}: {err})") from None


def import_lerobot(lerobot_dir, out_path, camera_info=None, image_key: str = IMAGE_FEATURE,
                   state_key: str = STATE_FEATURE, actions: str = "auto", gripper_threshold: float = 0.0,
                   action_scale=None) -> dict:
    """Read a LeRobot dataset with end-effector poses and a wrist camera into a DESIGN §3 file at ``out_path``.

    Args:
        lerobot_dir: the dataset root (``meta/info.json`` …), local.
        camera_info: the calibration JSON (module docstring); optional for a set :func:`export_lerobot` wrote,
            which carries its own.
        image_key: the wrist-camera feature. state_key: a feature whose first 7 entries are ``T_world_ee`` as
            position (m) + quaternion xyzw, then 0, 1 or 2 gripper entries (1: an opening width, split over
            the two fingers; none: zeros).
        actions: ``"dataset"`` takes ``action`` as our normalised 7-D action; ``"poses"`` relabels each step
            with the move to the next recorded pose, ``T_ee_eedes = T_world_ee_k⁻¹ · T_world_ee_{k+1}``
            (identity at the last step), the gripper closing (+1) where the dataset's last action entry exceeds
            ``gripper_threshold``; ``"auto"``: dataset for a spartn export, else poses.
        action_scale: (7,) for ``"poses"`` (default DESIGN §2's); a spartn export's own otherwise.
    Episodes flagged ``is_augmented`` are skipped: the output holds demonstrations. The file is validated
    (:func:`spartn.data.validate`) before it is renamed into place. Returns a summary dict.
    """
    from spartn.data.hdf5 import write_demos
    from spartn.data.validate import validate

    root = Path(lerobot_dir)
    ds = _load(root)
    info = ds.meta.info
    ours = info.get("spartn") if isinstance(info.get("spartn"), dict) else None
    if camera_info is not None:
        camera_info = Path(camera_info)
        try:
            calib = json.loads(camera_info.read_text())
        except FileNotFoundError:
            raise DatasetError(camera_info, None, None, "no such file") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise DatasetError(camera_info, None, None, f"not JSON ({err})") from None
        camera, mask = read_camera_json(calib, camera_info.parent, camera_info)
    elif ours is not None and "camera" in ours:
        camera, mask = read_camera_json(ours["camera"], root / "meta", root / "meta" / "info.json")
    else:
        raise SpartnInputError(f"{root}: give --camera-info calib.json (T_ee_cam, K, height, width): the dataset "
                               "carries no spartn camera")
    feats = info["features"]
    for key in (image_key, state_key):
        if key not in feats:
            raise DatasetError(root, None, key, f"no such feature (features: {', '.join(sorted(feats))})")
    if tuple(feats[image_key]["shape"])[-1] == 3 and tuple(feats[image_key]["shape"])[:2] != (camera.height,
                                                                                               camera.width):
        raise DatasetError(root, None, image_key, f"shape {tuple(feats[image_key]['shape'])} differs from the "
                           f"camera's {camera.height}x{camera.width}")
    video = feats[image_key].get("dtype") == "video"
    n_state = int(np.prod(feats[state_key]["shape"]))
    if n_state not in (7, 8, 9):
        raise DatasetError(root, None, state_key, f"{n_state} entries; need position (3) + quaternion xyzw (4) "
                           "+ 0-2 gripper entries")
    if actions == "auto":
        actions = "dataset" if ours is not None else "poses"
    if actions not in ("dataset", "poses"):
        raise ValueError(f"actions must be 'auto', 'dataset' or 'poses', got {actions!r}")
    if actions == "dataset" and tuple(feats.get(ACTION_FEATURE, {}).get("shape", ())) != (7,):
        raise DatasetError(root, None, ACTION_FEATURE, "not a 7-D action: use actions='poses'")
    if action_scale is None:
        action_scale = ours.get("action_scale", DEFAULT_ACTION_SCALE) if ours else DEFAULT_ACTION_SCALE
    action_scale = np.asarray(action_scale, dtype=np.float64)

    episodes: dict[int, dict[str, list]] = {}
    frames = VideoFrames(ds, image_key) if video else None
    rows = ds.hf_dataset if video else ds  # a video set's table holds every column but the video
    for i in range(len(ds)):
        x = rows[i]
        if frames is not None:
            x = {**x, image_key: frames.at(int(x["episode_index"]), float(x["timestamp"]))}
        if "is_augmented" in x and bool(np.asarray(x["is_augmented"]).reshape(-1)[0]):
            continue
        ep = episodes.setdefault(int(x["episode_index"]), {k: [] for k in ("img", "state", "act", "rew", "done",
                                                                              "src")})
        ep["img"].append(x[image_key] if video else _uint8_image(x[image_key]))
        ep["state"].append(np.asarray(x[state_key], dtype=np.float64).reshape(-1))
        ep["act"].append(np.asarray(x[ACTION_FEATURE], dtype=np.float64).reshape(-1) if ACTION_FEATURE in x
                         else np.zeros(1))
        ep["rew"].append(float(np.asarray(x["next.reward"]).reshape(-1)[0]) if "next.reward" in x else 0.0)
        ep["done"].append(bool(np.asarray(x["next.done"]).reshape(-1)[0]) if "next.done" in x else False)
        ep["src"].append(int(np.asarray(x["source_episode"]).reshape(-1)[0]) if "source_episode" in x else None)
    if not episodes:
        raise DatasetError(root, None, None, "no recorded (non-augmented) episodes")
    by_name = {d["name"]: d for d in ours.get("demos", [])} if ours else {}
    demos, clipped_total = [], 0
    for e, ep in sorted(episodes.items()):
        state = np.stack(ep["state"])
        n = len(state)
        name = f"demo_{ep['src'][0] if ep['src'][0] is not None else e}"
        quat = state[:, 3:7]
        norms = np.linalg.norm(quat, axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-3):
            k = int(np.argmax(np.abs(norms - 1.0)))
            raise DatasetError(root, f"episode {e}", state_key, f"entries 3-6 are not a unit quaternion xyzw at "
                               f"frame {k} (norm {norms[k]:.4g})")
        T_world_ee = pose_from_pos_quat(state[:, :3], quat / norms[:, None])
        grip = state[:, 7:]
        qpos = grip if grip.shape[1] == 2 else np.repeat(grip / 2, 2, axis=1) if grip.shape[1] == 1 else np.zeros(
            (n, 2))
        if actions == "dataset":
            act = np.stack(ep["act"])
        else:
            rel = np.repeat(np.eye(4)[None], n, axis=0)
            rel[:-1] = invert(T_world_ee[:-1]) @ T_world_ee[1:]
            g = np.where(np.stack(ep["act"])[:, -1] > gripper_threshold, 1.0, -1.0)
            act, clipped = clip_action(encode_action(rel, g, action_scale))
            clipped_total += int(clipped.sum())
        dones = np.asarray(ep["done"], dtype=bool)
        if not dones.any():
            dones[-1] = True
        extra = by_name.get(name, {})
        demos.append(Demo(name=name, images=np.stack(ep["img"]), T_world_ee=T_world_ee, actions=act,
                          gripper_qpos=qpos, rewards=np.asarray(ep["rew"]), dones=dones,
                          object=extra.get("object"), success=extra.get("success"),
                          attrs=extra.get("attrs") or {}))
    meta = DatasetMeta(camera=camera, gripper_mask=mask, action_scale=action_scale,
                       env_args=(ours or {}).get("env_args", {"source": "lerobot", "root": str(root)}),
                       valid=[v for v in (ours or {}).get("valid", []) if v in {d.name for d in demos}])
    out_path = Path(out_path)
    with atomic_path(out_path) as tmp:
        write_demos(tmp, demos, meta)
        try:
            validate(tmp)
        except DatasetError as err:  # name the LeRobot dataset the bad value came from, not the temporary file
            raise DatasetError(root, err.demo, err.field, err.reason) from None
    return {"demos": len(demos), "steps": sum(map(len, demos)), "actions": actions,
            "clipped_fraction": clipped_total / max(1, sum(map(len, demos))), "path": str(out_path)}


__all__ = ["export_lerobot", "features", "import_lerobot", "lerobot_dataset_class",
           "read_camera_json"]
