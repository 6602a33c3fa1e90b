"""Augmentation stage (Algorithm 1 lines 10–20): perturb, label, render, splice, write."""

from spartn.augment.pipeline import BENCHMARK_WINDOW, AugmentParams, augment_demo, augmentation_steps
from spartn.augment.run import augment
from spartn.augment.synthesizers import (
    HomographySynthesizer,
    NerfSynthesizer,
    OracleSynthesizer,
    make_synthesizer,
)

__all__ = [
    "BENCHMARK_WINDOW",
    "AugmentParams",
    "HomographySynthesizer",
    "NerfSynthesizer",
    "OracleSynthesizer",
    "augment",
    "augment_demo",
    "augmentation_steps",
    "make_synthesizer",
]
