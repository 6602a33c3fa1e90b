"""spartn — Synthetic Perturbations for Augmenting Robot Trajectories via NeRF (Zhou et al., CVPR 2023).

Stages of Algorithm 1, one subpackage each: ``data`` (demonstrations), ``poses`` (camera poses),
``nerf`` (one radiance field per demo), ``augment`` (perturb, label, render, splice), ``policy`` (BC),
``sim`` + ``eval`` (the bundled benchmark), ``experiments`` (the cached runner).
"""

__version__ = "0.1.0"
