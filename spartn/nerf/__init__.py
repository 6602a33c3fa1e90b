"""Radiance fields of the demonstration scenes: Algorithm 1 line 4 (train ``F_Θ^τ`` per demo) and line 17
(render ``Ĩ_k`` at perturbed camera poses).

Public API: :class:`FieldConfig`, :class:`Field` (``save``/``load``), :func:`fit`, :func:`render`,
:func:`fit_demo`, :func:`fit_many`, and :mod:`spartn.nerf.metrics` (``psnr``, ``ssim``).
"""

from spartn.nerf.demo import fit_demo, fit_many
from spartn.nerf.field import Field, FieldConfig, resolve_device
from spartn.nerf.render import render
from spartn.nerf.train import fit

__all__ = ["Field", "FieldConfig", "fit", "fit_demo", "fit_many", "render", "resolve_device"]
