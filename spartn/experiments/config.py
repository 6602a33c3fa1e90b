"""Experiment profiles: plain TOML files (``profiles/*.toml``) a user can copy, edit and override.

``load_profile("quick", ["train.steps=3000", "methods.run=['bc','spartn']"])`` returns the nested dict;
an override's value is parsed as a TOML literal (so numbers, lists and booleans work), else kept as a string.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

PROFILE_DIR = Path(__file__).parent / "profiles"
PROFILES = ("quick", "paper-lite", "paper-lite-imgaug", "paper", "robosuite-lite")


def profile_path(name: str) -> Path:
    """A bundled profile's file, or ``name`` itself when it is a path to a TOML file."""
    p = Path(name)
    if p.suffix == ".toml" and p.exists():
        return p
    bundled = PROFILE_DIR / f"{name}.toml"
    if not bundled.exists():
        raise ValueError(f"unknown profile {name!r}: use one of {', '.join(PROFILES)} or a path to a .toml file")
    return bundled


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


#: Keys a profile may leave out (their defaults apply) and an override may still set: the devices
#: (``cpu`` when absent), the pre-demo scan (``collect.scan``: 0 views; ``nerf.scan``: fit on them, true), the
#: training recipe (``ema``: 0 = off, ``lr_schedule``: constant; ``grad_clip``: 1.0 and ``keep``: last-stable,
#: TrainConfig's), the corrective label rule (``label``: the paper's Eq. 6, ``label_k``: 3), DAgger's schedule
#: (``label_steps``: every step, ``rounds``: 1, ``episodes_per_round``: 10, ``warm_start``: false, from scratch),
#: DART's window (``dart_steps``: 5–13) and seed (``dart_seed``: ``collect.seed + 1``, other scenes than the expert
#: demos'; ``collect.seed`` gives DART the expert demos' objects and start scenes), the evaluation budget
#: (``episodes`` per set: else ``trials`` per object), the report's held-out DART demos for the offline action error
#: (``report.heldout_dart_episodes``: 0, the error is measured on ``dart.hdf5``; ``heldout_dart_seed``: one past the
#: collect seeds)
#: and the per-stage Ray requests of ``[resources]``. The runner passes each on only when it is set, so runs made
#: before the key existed keep their cache keys; ``grad_clip`` and ``keep`` always, since a run before them trained
#: unclipped and kept its last weights.
OPTIONAL_KEYS = {
    "collect": ("close", "dart_steps", "dart_seed", "scan"),
    "dagger": ("label_steps", "rounds", "episodes_per_round", "warm_start"),
    "eval": ("episodes",),
    "nerf": ("device", "scan"),
    "augment": ("label", "label_k"),
    "train": ("device", "ema", "lr_schedule", "grad_clip", "keep", "weights"),
    "resources": ("collect", "nerf", "augment", "train", "dagger", "eval", "report"),
    "report": ("heldout_dart_episodes", "heldout_dart_seed"),
}


def apply_override(config: dict, override: str) -> None:
    """Apply ``section.key=value`` in place; unknown sections or keys are errors (typos must not pass)."""
    if "=" not in override or "." not in override.split("=", 1)[0]:
        raise ValueError(f"override {override!r}: expected section.key=value")
    dotted, value = override.split("=", 1)
    section, key = dotted.strip().split(".", 1)
    optional = OPTIONAL_KEYS.get(section, ())
    if section not in config and not optional:
        raise ValueError(f"override {override!r}: no section [{section}] (have {', '.join(config)})")
    have = list(config.get(section, {})) + [k for k in optional if k not in config.get(section, {})]
    if key not in have:
        raise ValueError(f"override {override!r}: no key {key!r} in [{section}] (have {', '.join(have)})")
    config.setdefault(section, {})[key] = _parse_value(value.strip())


def load_profile(name: str, overrides: list[str] | None = None) -> dict:
    """Read a profile and apply overrides. The result is what the runner saves as ``config.json``."""
    path = profile_path(name)
    with open(path, "rb") as f:
        config = tomllib.load(f)
    for o in overrides or []:
        apply_override(config, o)
    config.setdefault("experiment", {})["profile"] = name if path.parent == PROFILE_DIR else str(path)
    return config
