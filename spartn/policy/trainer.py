"""Behaviour cloning on D ∪ D̃ — Algorithm 1 line 19 (``π ← BC(D ∪ D̃)``), paper §3.4, App. C.1 / D.1.

``train(TrainConfig(...))`` loads both sets into memory, draws mini-batches from D and D̃ with equal
probability, optionally applies random crop + colour jitter (Table 2's image augmentations), freezes a
ResNet-18 encoder for the first 20% of steps (freeze-then-train, App. C.1), optimises with Adam, and
writes to ``out/``: ``checkpoint.pt`` (model + optimizer + step + RNG states + the full configs, every
``ckpt_every`` steps and at the end), ``train_log.jsonl``, ``loss_curve.png`` and ``config.json``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from spartn.atomic import atomic_path, write_text
from spartn.data import Demo
from spartn.policy.data import MixedSampler, SampleSet, TrainingData, load_extra_demos, load_training_data
from spartn.policy.inference import CheckpointError, read_checkpoint
from spartn.policy.losses import POSE_LOSSES, bc_loss
from spartn.policy.model import ENCODERS, BCPolicy, PolicyConfig
from spartn.progress import progress_bar

CHECKPOINT_NAME = "checkpoint.pt"
CHECKPOINT_FORMAT = "spartn-policy/1"
LR_SCHEDULES = ("constant", "cosine")
KEEP = ("last", "best-valid", "last-stable")
#: keep="last-stable": a validation check's weights are stable when the mean training loss since the previous check
#: is at most this multiple of the lowest such mean so far. In pl10d's eight 6,000-step runs the ratio of a check
#: without a spike stayed at or below 1.8; the one spike (DART seed 1, step 5,300) put its next checks at 207, 6.3
#: and 3.5 (docs/results.md).
STABLE_FACTOR = 2.0


@dataclass
class TrainConfig:
    """One BC run. Defaults follow App. D.1 (conv encoder, MSE, Adam 5e-4, batch 64)."""

    data: str | Path
    aug: str | Path | None = None
    encoder: str = "conv"
    loss: str = "mse"
    steps: int = 2000
    batch: int = 64
    lr: float = 5e-4
    seed: int = 0
    out: str | Path = "runs/bc"
    image_aug: bool = False
    weights: str | Path | None = None
    resume: bool = False
    device: str | None = None
    quiet: bool = False
    #: extra demos joining D (DAgger's aggregated relabels), a DESIGN §3 file.
    extra: str | Path | None = None
    #: probability that a sample comes from D̃ (paper §3.4: equal probability).
    p_aug: float = 0.5
    #: fraction of the steps with a frozen encoder (App. C.1: 20k of 100k); resnet18 only.
    freeze_fraction: float = 0.2
    gripper_weight: float = 1.0
    proprio: bool = False
    #: remaining-time input max(horizon − t, 1) / horizon (GA-DDPG's ``use_time``); stored in the checkpoint.
    time_input: bool = False
    horizon: int = 20
    head_hidden: tuple[int, ...] = (512, 512)
    #: conv encoder widths (App. D.1 gives the layer counts, not the widths).
    conv_channels: tuple[int, ...] = (16, 32, 64, 128)
    conv_fc: tuple[int, int] = (256, 256)
    ckpt_every: int = 1000
    eval_every: int = 250
    log_every: int = 25
    #: Exponential moving average of the weights (and batch-norm statistics), decay per step; 0 = off. With it on,
    #: the checkpoint's policy is the average (torch.optim.swa_utils), which cuts seed-to-seed spread.
    ema: float = 0.0
    #: Learning-rate schedule: "constant" (App. D.1) or "cosine" (decays to 0 at ``steps``).
    lr_schedule: str = "constant"
    #: torch intra-op threads while training (None: leave torch's setting). One by default: on a shared
    #: 2-core machine two OpenMP threads measured 7× slower per step than one (spin-wait contention).
    threads: int | None = 1
    #: Largest global gradient norm of a step (``torch.nn.utils.clip_grad_norm_``); 0 = no clipping (App. D.1 and
    #: every run before 2026-12-18). At 1.0, about the 99th percentile of a BC run's norms (median 0.29): without
    #: it, single batches late in training (norm 12-17) threw two DAgger rounds onto a loss spike their last
    #: checkpoint kept (valid loss 0.019 and 0.035 against 0.003; both policies 0 % OOD; docs/results.md).
    grad_clip: float = 1.0
    #: Which weights the checkpoint's policy is: "last" (the final step's, App. D.1 and every run before 2026-12-18);
    #: "best-valid" (those of the validation check, every ``eval_every`` steps and at the end, with the lowest
    #: validation loss on D's held-out demos; without a validation split, the last weights), the default from
    #: 2026-12-18 to 2026-12-20; or "last-stable" (the default): the weights of the last check whose training loss
    #: since the previous check is within STABLE_FACTOR of the lowest such loss so far, i.e. the last weights unless
    #: a loss spike has not yet healed. It needs no validation split. Measured on pl10d's eight 6,000-step runs
    #: (10 demos, docs/results.md): the one-demo validation loss is flat noise, best-valid kept steps from 750 to
    #: 5,500 and one post-spike step, and BC scored 67.5 ± 6.5 % OOD with it against 80.0 ± 1.0 with last-stable.
    keep: str = "last-stable"
    #: Start from this policy checkpoint's weights (the kept ones) instead of a random initialisation, with a fresh
    #: optimizer and step 0: DAgger's warm start (:class:`spartn.eval.dagger.DaggerConfig`). Its architecture must
    #: be this run's. None: a random initialisation from ``seed`` (every run before 2026-12-18).
    init: str | Path | None = None

    def __post_init__(self):
        if self.encoder not in ENCODERS:
            raise ValueError(f"unknown encoder {self.encoder!r} (choose from {', '.join(ENCODERS)})")
        if self.loss not in POSE_LOSSES:
            raise ValueError(f"unknown loss {self.loss!r} (choose from {', '.join(POSE_LOSSES)})")
        if self.steps < 1 or self.batch < 2:
            raise ValueError(f"need steps >= 1 and batch >= 2 (batch norm), got steps={self.steps} batch={self.batch}")
        if not 0.0 <= self.p_aug <= 1.0 or not 0.0 <= self.freeze_fraction < 1.0:
            raise ValueError("p_aug must be in [0, 1] and freeze_fraction in [0, 1)")
        if self.lr <= 0:
            raise ValueError(f"lr must be positive, got {self.lr}")
        if not 0.0 <= self.ema < 1.0:
            raise ValueError(f"ema must be in [0, 1), got {self.ema}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"unknown lr_schedule {self.lr_schedule!r} (choose from {', '.join(LR_SCHEDULES)})")
        if self.keep not in KEEP:
            raise ValueError(f"unknown keep {self.keep!r} (choose from {', '.join(KEEP)})")
        if not self.grad_clip >= 0:
            raise ValueError(f"grad_clip must be >= 0 (0 = off), got {self.grad_clip}")
        if self.horizon < 1:
            raise ValueError(f"horizon must be at least 1 step, got {self.horizon}")
        self.head_hidden = tuple(int(h) for h in self.head_hidden)
        self.conv_channels = tuple(int(c) for c in self.conv_channels)
        self.conv_fc = tuple(int(c) for c in self.conv_fc)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        return {k: (str(v) if isinstance(v, Path) else list(v) if isinstance(v, tuple) else v) for k, v in d.items()}

    @property
    def freeze_steps(self) -> int:
        """Steps the encoder stays frozen: freeze-then-train (App. C.1) protects *pretrained* ResNet-18 features
        from the randomly initialised head's first gradients, so it applies only with ``weights``; a ResNet-18
        trained from scratch (no weights can be downloaded here) trains whole from step 0."""
        if self.encoder != "resnet18" or not self.weights:
            return 0
        return int(round(self.freeze_fraction * self.steps))


class ImageAugment:
    """Random crop (edge-pad by ``pad`` px, crop back to H×W) + colour jitter, per sample (Table 2), batched.

    The semantics of torchvision's ``v2.Compose([Pad(pad, "edge"), RandomCrop((H, W)), ColorJitter(b, c, s)])``
    applied to each image on its own: an offset per sample in ``[0, 2·pad]²``; brightness, contrast and
    saturation factors per sample, each ``U(1 − x, 1 + x)``, applied in a random order per sample. Computed on
    the whole (B, 3, H, W) batch on its own device, with no Python loop over samples and no host sync: the B × 8
    random numbers come from torch's global (CPU) RNG, which :func:`train` seeds and checkpoints, and travel to
    the device in one copy. (A per-sample loop of torchvision calls drew the same distribution in another order
    of random numbers, so the same seed gives other crops and jitters than before 2026-12: see docs/policy.md.)
    """

    def __init__(self, image_size: tuple[int, int], pad: int = 4, brightness: float = 0.2, contrast: float = 0.2,
                 saturation: float = 0.2):
        self.image_size = tuple(int(s) for s in image_size)
        self.pad = int(pad)
        self.jitter = (float(brightness), float(contrast), float(saturation))

    def draw(self, batch: int) -> torch.Tensor:
        """(B, 8) uniforms from the global CPU RNG: 2 crop offsets, 3 jitter factors, 3 keys of the op order."""
        return torch.rand(batch, 8)

    #: Samples per pass on the CPU: a 16-image slice stays in cache, the whole batch does not (64 images of
    #: 96², one thread: 14 ms in slices of 16, 43 ms at once, 30 ms for the per-sample torchvision loop).
    CPU_CHUNK = 16

    def __call__(self, x: torch.Tensor, u: torch.Tensor | None = None) -> torch.Tensor:
        """x: (B, 3, H, W) float in [0, 1] → augmented (B, 3, H, W); ``u`` (B, 8) overrides :meth:`draw`.

        Each sample's result depends only on its own image and its row of ``u``, so the CPU's slices give the
        same numbers as one pass over the batch.
        """
        u = (self.draw(len(x)) if u is None else u).to(x.device, x.dtype)
        if x.device.type != "cpu" or len(x) <= self.CPU_CHUNK:
            return self._augment(x, u)
        return torch.cat([self._augment(x[i:i + self.CPU_CHUNK], u[i:i + self.CPU_CHUNK])
                          for i in range(0, len(x), self.CPU_CHUNK)])

    def _augment(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        B, _, H, W = x.shape
        p, dev = self.pad, x.device
        off = (u[:, :2] * (2 * p + 1)).long().clamp_(max=2 * p)  # (B, 2) top, left
        padded = F.pad(x, (p, p, p, p), mode="replicate")  # torchvision's "edge"
        Wp = W + 2 * p
        # One gather of the B crops from the flattened padded images: pixel (i, j) of crop b is padded pixel
        # (top_b + i, left_b + j).
        rows = off[:, 0, None] + torch.arange(H, device=dev)  # (B, H)
        cols = off[:, 1, None] + torch.arange(W, device=dev)  # (B, W)
        index = (rows[:, :, None] * Wp + cols[:, None, :]).reshape(B, 1, H * W).expand(B, x.shape[1], H * W)
        x = padded.reshape(B, x.shape[1], -1).gather(2, index).reshape(B, -1, H, W)
        spread = torch.tensor(self.jitter, device=dev, dtype=x.dtype)
        factor = 1.0 + (2.0 * u[:, 2:5] - 1.0) * spread  # (B, 3): brightness, contrast, saturation
        order = u[:, 5:8].argsort(dim=1)  # (B, 3): the op applied at each position, a uniform permutation
        for k in range(3):
            op = order[:, k]
            f = factor.gather(1, op[:, None])[:, :, None, None]  # (B, 1, 1, 1)
            # Every op is torchvision's blend x·f + t·(1 − f) toward a target t: black (brightness), the mean
            # grey level (contrast) or the grey image (saturation), picked per sample by 0/1 weights.
            gray = (x[:, 0] * 0.2989 + x[:, 1] * 0.587 + x[:, 2] * 0.114)[:, None]  # (B, 1, H, W)
            w_gray = (op == 2).to(x.dtype)[:, None, None, None]
            w_mean = (op == 1).to(x.dtype)[:, None, None, None]
            target = gray * w_gray + gray.mean(dim=(1, 2, 3), keepdim=True) * w_mean
            x = torch.addcmul(x * f, target, 1.0 - f).clamp_(0.0, 1.0)
        return x


def _atomic_save(obj, path: Path) -> None:
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


def _batch_loss(model, batch: SampleSet, scale: torch.Tensor, cfg: TrainConfig, device, augment=None):
    x = BCPolicy.preprocess(batch.images.to(device))
    if augment is not None:
        x = augment(x)
    out = model.forward_float(x, batch.T_world_ee.to(device) if cfg.proprio else None,
                              batch.steps.to(device) if cfg.time_input else None)
    return bc_loss(out.pose, out.gripper_logit, batch.actions.to(device), scale, cfg.loss, cfg.gripper_weight)


@torch.no_grad()
def validation_losses(model: BCPolicy, valid: SampleSet, scale: torch.Tensor, cfg: TrainConfig, device,
                      chunk: int = 256) -> dict[str, float] | None:
    """Mean BC loss and its pose / gripper parts over the validation split, eval mode (None: no split)."""
    if len(valid) == 0:
        return None
    was_training = model.training
    model.eval()
    total = {"loss": 0.0, "pose": 0.0, "gripper": 0.0}
    for start in range(0, len(valid), chunk):
        idx = torch.arange(start, min(start + chunk, len(valid)))
        loss, parts = _batch_loss(model, valid.take(idx), scale, cfg, device)
        for key, value in (("loss", float(loss)), *((k, float(v)) for k, v in parts.items())):
            total[key] += value * len(idx)
    model.train(was_training)
    return {k: v / len(valid) for k, v in total.items()}


def validation_loss(model: BCPolicy, valid: SampleSet, scale: torch.Tensor, cfg: TrainConfig, device) -> float | None:
    """Mean BC loss over the validation split in eval mode (None when there is no split)."""
    losses = validation_losses(model, valid, scale, cfg, device)
    return None if losses is None else losses["loss"]


def _set_encoder_frozen(model: BCPolicy, frozen: bool) -> None:
    model.encoder.requires_grad_(not frozen)
    # A frozen encoder keeps its batch-norm statistics too (eval mode), as a truly fixed feature extractor.
    model.encoder.train(not frozen)


def plot_loss_curve(log: Sequence[dict], path: Path) -> Path:
    """Training loss (and validation loss where logged) against step, as a PNG (matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = [(r["step"], r["loss"]) for r in log if "loss" in r]
    va = [(r["step"], r["valid_loss"]) for r in log if r.get("valid_loss") is not None]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    if tr:
        ax.plot(*zip(*tr, strict=True), label="train")
    if va:
        ax.plot(*zip(*va, strict=True), "o-", label="valid")
    ax.set_xlabel("step")
    ax.set_ylabel("BC loss")
    if tr and min(v for _, v in tr) > 0:
        ax.set_yscale("log")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
    return path


#: cuBLAS needs a fixed workspace for deterministic matmuls (CUDA ≥ 10.2; PyTorch's reproducibility notes). It is
#: read when cuBLAS starts in a process, so it is set before the first CUDA matmul, unless the user set one.
CUBLAS_WORKSPACE = ":4096:8"


def cuda_determinism_env() -> None:
    """Set ``CUBLAS_WORKSPACE_CONFIG`` (if unset) so cuBLAS can be deterministic; harmless without CUDA."""
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", CUBLAS_WORKSPACE)


@contextlib.contextmanager
def _torch_settings(threads: int | None):
    """Deterministic kernels and the thread count for the duration of a run, restored afterwards.

    On CUDA, ``use_deterministic_algorithms(warn_only=True)`` picks deterministic cuDNN and cuBLAS kernels (with
    :func:`cuda_determinism_env`) but only *warns* where an op has none: ResNet-18's adaptive average pool
    backward is one, so ResNet runs on CUDA are close from run to run, not bit-identical (docs/policy.md).
    """
    prev_det = torch.are_deterministic_algorithms_enabled()
    prev_threads = torch.get_num_threads()
    cuda_determinism_env()
    torch.use_deterministic_algorithms(True, warn_only=True)
    if threads:
        from spartn.distributed import usable_threads

        torch.set_num_threads(usable_threads(threads))
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(prev_det)
        torch.set_num_threads(prev_threads)


def policy_config(cfg: TrainConfig, image_size: tuple[int, int]) -> PolicyConfig:
    """The architecture a run trains (stored in its checkpoint as ``policy_config``)."""
    return PolicyConfig(encoder=cfg.encoder, image_size=tuple(image_size), head_hidden=cfg.head_hidden,
                        conv_channels=cfg.conv_channels, conv_fc=cfg.conv_fc, proprio=cfg.proprio,
                        time_input=cfg.time_input, horizon=cfg.horizon)


def build_policy(cfg: TrainConfig, image_size: tuple[int, int]) -> BCPolicy:
    return BCPolicy(policy_config(cfg, image_size), weights=cfg.weights)


def train(config: TrainConfig, extra: str | Path | Sequence[Demo] | None = None,
          data: TrainingData | None = None) -> Path:
    """Train a BC policy (Alg. 1 line 19). Returns the path of the final checkpoint.

    Args:
        config: the run (see :class:`TrainConfig`).
        extra: demos joining D in memory (DAgger), in addition to ``config.extra``.
        data: already loaded training data (skips reading the files; benchmarks and DAgger reuse it).
    """
    cfg = config
    out = Path(cfg.out)
    ckpt_path = out / CHECKPOINT_NAME
    device = torch.device(cfg.device or "cpu")
    if data is None:
        extras: list[Demo] = []
        for source in (cfg.extra, extra):
            if isinstance(source, str | Path):
                extras += load_extra_demos(source, cfg.data)
            elif source is not None:
                extras += list(source)
        data = load_training_data(cfg.data, cfg.aug, extras or None)
    resuming = cfg.resume and ckpt_path.exists()
    # A resumed run's own checkpoint already holds what init gave it; a bad init fails here, before the folder.
    init_state = (_init_weights(Path(cfg.init), policy_config(cfg, data.image_size))
                  if cfg.init is not None and not resuming else None)
    out.mkdir(parents=True, exist_ok=True)  # only once the inputs have been read: a bad one leaves no folder

    with _torch_settings(cfg.threads):
        torch.manual_seed(cfg.seed)
        model = build_policy(cfg, data.image_size).to(device)
        optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        scheduler = (torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=cfg.steps)
                     if cfg.lr_schedule == "cosine" else None)
        ema = (torch.optim.swa_utils.AveragedModel(
            model, multi_avg_fn=torch.optim.swa_utils.get_ema_multi_avg_fn(cfg.ema), use_buffers=True)
            if cfg.ema > 0 else None)
        sampler = MixedSampler(data.original, data.augmented, cfg.batch, cfg.seed, cfg.p_aug)
        scale = torch.as_tensor(data.action_scale, dtype=torch.float32, device=device)
        augment = ImageAugment(data.image_size) if cfg.image_aug else None
        step, log = 0, []
        # keep="best-valid": the policy weights (the EMA's when on) at the lowest validation loss so far;
        # keep="last-stable": those of the last check whose training-loss window was within STABLE_FACTOR of the floor.
        best: dict | None = None
        # last-stable's state: the lowest window mean so far, and the running sum of the current window.
        stable = {"floor": math.inf, "sum": 0.0, "n": 0}
        if init_state is not None:
            model.load_state_dict(init_state)
            if ema is not None:
                ema.module.load_state_dict(model.state_dict())
        if resuming:
            try:
                # On the CPU: the RNG states must stay CPU ByteTensors for set_rng_state (a CUDA map_location would
                # move them), and load_state_dict moves the weights and the optimizer state to the model's device.
                ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=False)
            except Exception as err:  # pickle, zip, EOF or runtime errors: whatever torch raises for a bad file
                raise CheckpointError(f"{ckpt_path}: --resume: not a readable checkpoint ({type(err).__name__})") \
                    from err
            if not isinstance(ckpt, dict) or not {"model", "optimizer", "sampler", "torch_rng", "step"} <= set(ckpt):
                raise CheckpointError(f"{ckpt_path}: --resume: not a spartn training checkpoint")
            _check_resumable(ckpt, cfg, data)
            model.load_state_dict(ckpt.get("raw_model", ckpt["model"]))
            optimizer.load_state_dict(ckpt["optimizer"])
            if scheduler is not None and "scheduler" in ckpt:
                scheduler.load_state_dict(ckpt["scheduler"])
            if ema is not None and "ema" in ckpt:
                ema.load_state_dict(ckpt["ema"])
            sampler.load_state_dict(ckpt["sampler"])
            torch.set_rng_state(ckpt["torch_rng"])
            step, log = int(ckpt["step"]), list(ckpt.get("log", []))
            if "best" in ckpt:
                best = ckpt["best"]
            stable.update(ckpt.get("stable", {}))
        write_text(out / "config.json", json.dumps({"train": cfg.to_dict(), "policy": model.config.to_dict(),
                                                     "data": data.summary()}, indent=2))

        def policy_weights() -> dict:
            return (ema.module if ema is not None else model).state_dict()

        def save(step_now: int) -> None:
            selected = best is not None and cfg.keep != "last"
            kept = best["model"] if selected else policy_weights()
            _atomic_save({
                "format": CHECKPOINT_FORMAT,
                "policy_config": model.config.to_dict(),
                "train_config": cfg.to_dict(),
                "action_scale": np.asarray(data.action_scale, dtype=np.float64).tolist(),
                "image_size": list(data.image_size),
                # The policy is the weight average when EMA is on, with keep="best-valid" those weights at the
                # lowest validation loss, with keep="last-stable" at the last stable check; the training state is
                # kept beside it to resume.
                "model": kept,
                **({"raw_model": model.state_dict()} if ema is not None or selected else {}),
                "kept_step": best["step"] if selected else step_now,
                **({"ema": ema.state_dict()} if ema is not None else {}),
                **({"best": best} if best is not None else {}),
                "stable": dict(stable),
                # The running sums of the record in progress: a resumed run's next record averages the same steps.
                "pending": {"sums": sums.tolist(), **run},
                **({"scheduler": scheduler.state_dict()} if scheduler is not None else {}),
                "optimizer": optimizer.state_dict(),
                "sampler": sampler.state_dict(),
                "torch_rng": torch.get_rng_state(),
                "step": step_now,
                "log": log,
                "data": data.summary(),
            }, ckpt_path)
            write_text(out / "train_log.jsonl", "".join(json.dumps(r) + "\n" for r in log))
            plot_loss_curve(log, out / "loss_curve.png")

        model.train()
        t_start = time.perf_counter()
        # Running sums of (loss, pose, gripper) since the last record stay on the device (float64, as the Python
        # floats they replace), so a step queues its kernels and moves on: the only host syncs are at records and
        # checkpoints, where the sums are read and checked for a loss that stopped being finite.
        sums = torch.zeros(3, dtype=torch.float64, device=device)
        run = {"aug_fraction": 0.0, "n": 0, "since": step}
        if resuming and "pending" in ckpt:
            sums += torch.tensor(ckpt["pending"]["sums"], dtype=torch.float64, device=device)
            run.update({k: ckpt["pending"][k] for k in run})

        def check_finite(step_now: int, values) -> None:
            if not all(math.isfinite(v) for v in values):
                raise FloatingPointError(f"BC loss became {values[0]} between steps {run['since']} and {step_now}")

        with progress_bar(cfg.quiet, "status") as bar:
            task = bar.add_task("train", total=cfg.steps, completed=step, status="")
            while step < cfg.steps:
                _set_encoder_frozen(model, step < cfg.freeze_steps)
                batch, from_aug = sampler.sample()
                loss, parts = _batch_loss(model, batch, scale, cfg, device, augment)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.grad_clip > 0:  # the norm stays on the device: no host sync
                    torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
                optimizer.step()
                if scheduler is not None:
                    scheduler.step()
                if ema is not None:
                    ema.update_parameters(model)
                step += 1
                sums += torch.stack((loss.detach(), parts["pose"], parts["gripper"])).double()
                run["aug_fraction"] += float(from_aug.numpy().mean(dtype=np.float32))  # the sampler's, on the host
                run["n"] += 1
                if step % cfg.log_every == 0 or step == cfg.steps:
                    values = sums.tolist()
                    check_finite(step, values)
                    stable["sum"] += values[0]
                    stable["n"] += run["n"]
                    # Training losses are means over the steps since the previous record.
                    record = {"step": step, **{k: v / run["n"] for k, v in zip(("loss", "pose", "gripper"), values,
                                                                                strict=True)},
                              "aug_fraction": run["aug_fraction"] / run["n"],
                              "frozen_encoder": step <= cfg.freeze_steps,
                              "elapsed_s": round(time.perf_counter() - t_start, 3)}
                    if step % cfg.eval_every == 0 or step == cfg.steps:
                        v = validation_losses(ema.module if ema is not None else model, data.valid, scale, cfg,
                                              device)
                        record["valid_loss"] = None if v is None else v["loss"]
                        if v is not None:
                            record.update(valid_pose=v["pose"], valid_gripper=v["gripper"])
                            if cfg.keep == "best-valid" and (best is None or v["loss"] < best["valid_loss"]):
                                weights = {k: t.detach().clone() for k, t in policy_weights().items()}
                                best = {"step": step, "valid_loss": v["loss"], "model": weights}
                        window = stable["sum"] / stable["n"]
                        stable.update(floor=min(stable["floor"], window), sum=0.0, n=0)
                        record["window_loss"] = window
                        if cfg.keep == "last-stable" and window <= STABLE_FACTOR * stable["floor"]:
                            weights = {k: t.detach().clone() for k, t in policy_weights().items()}
                            best = {"step": step, "window_loss": window, "model": weights}
                    log.append(record)
                    bar.update(task, status=f"loss {record['loss']:.4f}")
                    sums.zero_()
                    run.update(aug_fraction=0.0, n=0, since=step)
                bar.update(task, completed=step)
                if step % cfg.ckpt_every == 0 and step < cfg.steps:
                    check_finite(step, sums.tolist())  # never checkpoint weights a non-finite loss has touched
                    save(step)
        save(step)
    return ckpt_path


def _init_weights(path: Path, architecture: PolicyConfig) -> dict:
    """The kept policy weights of the checkpoint ``path`` (``TrainConfig.init``), checked against this run's
    ``architecture``; a CheckpointError naming the file and the first differing setting otherwise."""
    ckpt = read_checkpoint(path, role="init: ")
    mine = json.loads(json.dumps(architecture.to_dict()))
    theirs = json.loads(json.dumps(ckpt["policy_config"]))
    for key in sorted(set(mine) | set(theirs)):
        if mine.get(key) != theirs.get(key):
            raise CheckpointError(f"{path}: init: policy_config.{key} is {theirs.get(key)!r}, this run's is "
                                  f"{mine.get(key)!r}")
    return ckpt["model"]


def _check_resumable(ckpt: dict, cfg: TrainConfig, data=None) -> None:
    """A checkpoint resumes only the run it came from: same settings and, when it records them, the same data."""
    old = ckpt.get("train_config", {})
    was = ckpt.get("data", {}).get("fingerprint")
    if data is not None and was is not None and was != data.fingerprint():
        d = ckpt["data"]
        raise ValueError(f"--resume: the checkpoint was trained on other data ({d['original_samples']} original + "
                         f"{d['augmented_samples']} augmented samples, fingerprint {was}); this run has "
                         f"{len(data.original)} + {len(data.augmented)}, fingerprint {data.fingerprint()}")
    new = cfg.to_dict()  # as the checkpoint stores its own: paths as strings, tuples as lists
    for key in ("encoder", "loss", "batch", "proprio", "time_input", "horizon", "seed", "ema", "lr_schedule",
                "grad_clip", "keep", "init"):
        if key in old and old[key] != new[key]:
            raise ValueError(f"--resume: checkpoint has {key}={old[key]!r} but this run asks {getattr(cfg, key)!r}")
