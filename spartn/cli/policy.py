"""Policy commands (issue 6): train, policy-error, dagger."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer

from spartn.cli.common import SpartnInputError, app

# The training recipe's options, shared by `train` and `dagger` (whose every retraining uses them).
EmaOption = Annotated[float, typer.Option(help="EMA decay of the weights per step (0 = off). It averages over "
                                          "~1/(1 − decay) steps: keep that well below --steps (0.999 over 2,000 "
                                          "steps failed: docs/results.md).")]
LrScheduleOption = Annotated[str, typer.Option(help="constant | cosine (decays to 0 at --steps).")]
GradClipOption = Annotated[float, typer.Option(help="Largest global gradient norm of a step (0 = no clipping).")]
KeepOption = Annotated[str, typer.Option(help="The policy's weights: last-stable (the last check, every 250 steps "
                                         "and at the end, whose training loss since the one before is within 2x "
                                         "the lowest such loss: the last weights unless a loss spike has not "
                                         "healed) | best-valid (lowest validation loss of those checks) | last.")]


def check_weights(encoder: str, weights: Path | None) -> None:
    """``--weights`` of ``train`` and ``dagger``: a file that is not a ResNet-18 state dict, or weights for the conv
    encoder, is one line naming the file now, before the run folder exists (not when the first training builds
    its network, after DAgger's first rollouts). A missing file is the caller's "no such file" line."""
    from spartn.policy.model import check_encoder_weights

    try:
        check_encoder_weights(encoder, weights)
    except ValueError as err:
        raise SpartnInputError(str(err)) from None


@app.command("train")
def train_cmd(
    data: Annotated[Path, typer.Option(help="Original demonstrations D (DESIGN §3).")],
    out: Annotated[Path, typer.Option(help="Run folder: checkpoint.pt, train_log.jsonl, loss_curve.png.")],
    aug: Annotated[Path | None, typer.Option(help="Augmented set D~, mixed 50/50 with D (§3.4).")] = None,
    encoder: Annotated[str, typer.Option(help="conv (App. D.1, CPU default) | resnet18 (App. C.1).")] = "conv",
    loss: Annotated[str, typer.Option(help="Pose loss: mse | point-matching.")] = "mse",
    steps: Annotated[int, typer.Option(help="Gradient steps.")] = 2000,
    batch: Annotated[int, typer.Option(help="Mini-batch size.")] = 64,
    lr: Annotated[float, typer.Option(help="Adam learning rate.")] = 5e-4,
    seed: Annotated[int, typer.Option(help="Seed (same seed, same weights).")] = 0,
    image_aug: Annotated[bool, typer.Option("--image-aug", help="Random crop + colour jitter.")] = False,
    weights: Annotated[Path | None, typer.Option(help="Local ResNet-18 ImageNet state dict (resnet18).")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue from OUT/checkpoint.pt.")] = False,
    init: Annotated[Path | None, typer.Option(
        help="Start from this policy checkpoint's weights (same architecture; fresh optimizer, step 0).")] = None,
    device: Annotated[str | None, typer.Option(help="torch device (default cpu).")] = None,
    ckpt_every: Annotated[int, typer.Option(help="Checkpoint every K steps.")] = 1000,
    proprio: Annotated[bool, typer.Option("--proprio", help="Also feed T_world_ee to the head.")] = False,
    time_input: Annotated[bool, typer.Option("--time-input/--no-time-input",
                                             help="Feed the remaining time max(H - t, 1)/H to the head.")] = False,
    horizon: Annotated[int, typer.Option(help="H of the time input (GA-DDPG: 20 steps).")] = 20,
    threads: Annotated[int, typer.Option(help="torch threads while training (0: torch's default).")] = 1,
    ema: EmaOption = 0.0,
    lr_schedule: LrScheduleOption = "constant",
    grad_clip: GradClipOption = 1.0,
    keep: KeepOption = "last-stable",
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
):
    """Behaviour cloning on D (∪ D~): Algorithm 1 line 19. Prints the checkpoint path and final losses."""
    from spartn.policy import TrainConfig, train

    for path in (data, aug, weights, init):
        if path is not None and not path.exists():
            raise SpartnInputError(f"{path}: no such file")
    try:
        check_weights(encoder, weights)
        cfg = TrainConfig(data=data, aug=aug, encoder=encoder, loss=loss, steps=steps, batch=batch, lr=lr, seed=seed,
                          out=out, image_aug=image_aug, weights=weights, resume=resume, device=device,
                          quiet=quiet, ckpt_every=ckpt_every, proprio=proprio, time_input=time_input,
                          horizon=horizon, threads=threads or None, ema=ema, lr_schedule=lr_schedule,
                          grad_clip=grad_clip, keep=keep, init=init)
        ckpt = train(cfg)
    except ValueError as err:
        if type(err).__name__ == "DatasetError":
            raise
        raise SpartnInputError(str(err)) from None
    records = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    log, valid = records[-1], records[-1].get("valid_loss")
    import torch

    kept = int(torch.load(ckpt, map_location="cpu", weights_only=False).get("kept_step", log["step"]))
    at = {r["step"]: r.get("valid_loss") for r in records}.get(kept)
    typer.echo(f"wrote {ckpt}: step {log['step']}, train loss {log['loss']:.4f}"
               + (f", valid loss {valid:.4f}" if valid is not None else "")
               + (f"; the policy is step {kept}'s weights (valid loss {at:.4f})" if kept != log["step"] and at else ""))


@app.command("policy-error")
def policy_error(
    checkpoint: Annotated[Path, typer.Argument(help="A policy checkpoint (or its run folder).")],
    data: Annotated[Path, typer.Option(help="Demonstrations to compare with (DESIGN §3), ideally unseen ones.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
):
    """Offline action error on a demo file: translation / rotation / gripper, normalised and decoded."""
    from spartn.policy import Policy
    from spartn.policy.offline import action_errors

    if not data.exists():
        raise SpartnInputError(f"{data}: no such file")
    r = action_errors(Policy.load(checkpoint), data)  # a bad checkpoint or dataset is one line (main)
    if as_json:
        typer.echo(json.dumps(r))
        return
    typer.echo(f"{r['frames']} frames: |Δ| translation {r['translation_abs_error']:.4f} "
               f"({1000 * r['translation_error_m']:.1f} mm), rotation {r['rotation_abs_error']:.4f} "
               f"({math.degrees(r['rotation_error_rad']):.2f}°), gripper disagreement "
               f"{100 * r['gripper_disagreement']:.1f} %")


@app.command("dagger")
def dagger_cmd(
    data: Annotated[Path, typer.Option(help="Expert demonstrations to start from (DESIGN §3).")],
    out: Annotated[Path, typer.Option(help="Run folder (round_<r>/ checkpoints, aggregated data).")] = Path(
        "runs/dagger"),
    objects: Annotated[str, typer.Option(help="Objects to roll out on: train | heldout-id | paths.")] = "train",
    rounds: Annotated[int, typer.Option(help="DAgger rounds after the initial BC policy.")] = 2,
    episodes_per_round: Annotated[int, typer.Option(help="Policy rollouts relabelled per round.")] = 10,
    steps: Annotated[int, typer.Option(help="BC steps per (re)training.")] = 2000,
    encoder: Annotated[str, typer.Option(help="conv | resnet18.")] = "conv",
    loss: Annotated[str, typer.Option(help="mse | point-matching.")] = "mse",
    batch: Annotated[int, typer.Option(help="Mini-batch size.")] = 64,
    lr: Annotated[float, typer.Option(help="Adam learning rate.")] = 5e-4,
    seed: Annotated[int, typer.Option(help="Seed of training and of the rollout scenes.")] = 0,
    init_policy: Annotated[Path | None, typer.Option(help="Start from this BC checkpoint instead of training.")] = None,
    time_input: Annotated[bool, typer.Option("--time-input/--no-time-input",
                                             help="Policies get the remaining time max(H - t, 1)/H.")] = False,
    horizon: Annotated[int, typer.Option(min=1, help="H of the time input.")] = 20,
    warm_start: Annotated[bool, typer.Option(
        "--warm-start/--from-scratch",
        help="Each round fine-tunes the previous round's policy (GA-DDPG's online network) instead of retraining "
             "from a random initialisation (Ross et al.).")] = False,
    label_steps: Annotated[str, typer.Option(
        help="FIRST,STOP: relabel only rollout steps FIRST <= t < STOP (default: GA-DDPG's window); "
             "'all': every visited step.")] = "6,12",
    weights: Annotated[Path | None, typer.Option(
        help="Local ResNet-18 ImageNet state dict (resnet18) every (re)training starts from; the encoder is frozen "
             "for the first 20 % of each training's steps (App. C.1).")] = None,
    device: Annotated[str | None, typer.Option(help="torch device of the retraining (default cpu).")] = None,
    ema: EmaOption = 0.0,
    lr_schedule: LrScheduleOption = "constant",
    grad_clip: GradClipOption = 1.0,
    keep: KeepOption = "last-stable",
    quiet: Annotated[bool, typer.Option(help="No progress bars.")] = False,
):
    """DAgger (the paper's online baseline): roll out, relabel with the expert, aggregate, retrain."""
    from spartn.eval.dagger import DaggerConfig, dagger

    for path in (data, init_policy, weights):
        if path is not None and not path.exists():
            raise SpartnInputError(f"{path}: no such file")
    check_weights(encoder, weights)
    window = None
    if label_steps.strip().lower() != "all":
        try:
            first, stop = (int(v) for v in label_steps.split(","))
        except ValueError:
            raise SpartnInputError(f"--label-steps {label_steps!r}: expected FIRST,STOP (two integers)") from None
        window = (first, stop)
    try:  # DaggerConfig checks the window (0 <= FIRST < STOP), the schedule and the training recipe
        cfg = DaggerConfig(data=data, out=out, objects=objects, rounds=rounds, episodes_per_round=episodes_per_round,
                           steps=steps, encoder=encoder, loss=loss, batch=batch, lr=lr, seed=seed,
                           init_policy=init_policy, time_input=time_input, horizon=horizon, label_steps=window,
                           warm_start=warm_start, weights=weights,
                           device=device, ema=ema, lr_schedule=lr_schedule, grad_clip=grad_clip, keep=keep,
                           quiet=quiet)
    except ValueError as err:
        bad_window = str(err).startswith("label_steps")
        raise SpartnInputError(f"--label-steps {label_steps!r}: {err}" if bad_window else str(err)) from None
    summary = dagger(cfg)
    for r in summary["rounds"]:
        rate = r.get("rollout_success")
        typer.echo(f"round {r['round']}: {r['dagger_samples']} relabelled samples"
                   + (f", rollout success {100 * rate:.0f}%" if rate is not None else ""))
    typer.echo(f"wrote {summary['checkpoint']}")
