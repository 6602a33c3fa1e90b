"""Experiments: profiles (quick, paper-lite, paper) and the cached, resumable runner of the whole pipeline."""

from spartn.experiments.config import PROFILES, load_profile
from spartn.experiments.runner import STAGES, parse_method, run_experiment

__all__ = ["PROFILES", "STAGES", "load_profile", "parse_method", "run_experiment"]
