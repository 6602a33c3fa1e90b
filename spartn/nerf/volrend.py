"""Volume rendering as small pure functions (nerfacc-style), the "NeRF-Render" of Algorithm 1 lines 4 and 17.

Every function works on dense ``(n_rays, n_samples)`` tensors: samples a field skips (empty space) simply
carry zero density, so no ragged/packed bookkeeping is needed and everything stays vectorised.
"""

from __future__ import annotations

import torch


def render_weight_from_density(
    t_starts: torch.Tensor, t_ends: torch.Tensor, sigmas: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Quadrature weights of the volume-rendering integral (NeRF, Eq. 3 of Mildenhall et al.).

    ``α_i = 1 − exp(−σ_i δ_i)`` with ``δ_i = t_end_i − t_start_i``; transmittance
    ``T_i = Π_{j<i} (1 − α_j) = exp(−Σ_{j<i} σ_j δ_j)``; weight ``w_i = T_i α_i``. ``Σ_i w_i = 1 − T_final ≤ 1``.

    Args:
        t_starts, t_ends: (n_rays, n_samples) interval bounds along each ray (any consistent unit).
        sigmas: (n_rays, n_samples) non-negative densities in 1/unit.
    Returns:
        weights (n_rays, n_samples), transmittance T_i before each sample (n_rays, n_samples), alphas.

    Example:
        >>> w, T, a = render_weight_from_density(torch.tensor([[0., 1.]]), torch.tensor([[1., 2.]]),
        ...                                      torch.tensor([[float("inf"), 1.]]))
        >>> w.tolist()   # the first sample is opaque and hides the second
        [[1.0, 0.0]]
    """
    sigma_delta = sigmas * (t_ends - t_starts)
    alphas = 1.0 - torch.exp(-sigma_delta)
    # Exclusive cumulative sum: optical depth accumulated *before* each sample.
    depth_before = torch.cumsum(sigma_delta, dim=-1) - sigma_delta
    trans = torch.exp(-depth_before)
    weights = trans * alphas
    return weights, trans, alphas


def render_weight_from_alpha(alphas: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``w_i = α_i Π_{j<i}(1 − α_j)`` for per-sample opacities ``alphas`` (n_rays, n_samples) in [0, 1].

    Returns (weights, transmittance before each sample), both (n_rays, n_samples).

    Example:
        >>> w, T = render_weight_from_alpha(torch.tensor([[0.5, 0.5]]))
        >>> w.tolist(), T.tolist()
        ([[0.5, 0.25]], [[1.0, 0.5]])
    """
    log_keep = torch.log1p(-alphas.clamp(max=1.0 - 1e-7))
    trans = torch.exp(torch.cumsum(log_keep, dim=-1) - log_keep)
    return trans * alphas, trans


def accumulate_along_rays(weights: torch.Tensor, values: torch.Tensor | None = None) -> torch.Tensor:
    """``Σ_i w_i v_i`` per ray.

    Args:
        weights: (n_rays, n_samples).
        values: (n_rays, n_samples, C), or None to accumulate the weights themselves (opacity).
    Returns:
        (n_rays, C), or (n_rays, 1) for the opacity.
    """
    if values is None:
        return weights.sum(dim=-1, keepdim=True)
    return torch.einsum("rs,rsc->rc", weights, values)


def composite_background(rgb: torch.Tensor, opacity: torch.Tensor, background: torch.Tensor) -> torch.Tensor:
    """``C = Σ w_i c_i + (1 − Σ w_i) · c_bg``: light not absorbed along the ray comes from the background.

    Args:
        rgb: (n_rays, 3) accumulated colour; opacity: (n_rays, 1); background: (3,) or (n_rays, 3).
    """
    return rgb + (1.0 - opacity) * background


def distortion_loss(weights: torch.Tensor, s_mid: torch.Tensor, s_delta: torch.Tensor) -> torch.Tensor:
    """mip-NeRF 360's distortion regulariser, per ray, in O(S) (pulls each ray's weights into one compact
    surface instead of a fog spread along it)::

        L = Σ_i Σ_j w_i w_j |m_i − m_j| + ⅓ Σ_i w_i² δ_i
          = 2 Σ_i w_i (m_i W_{<i} − (wm)_{<i}) + ⅓ Σ_i w_i² δ_i

    Args:
        weights, s_mid (interval midpoints), s_delta (interval lengths): (R, S), in one distance unit.
    Returns:
        (R,) loss per ray.
    """
    w_before = torch.cumsum(weights, dim=-1) - weights
    wm = weights * s_mid
    wm_before = torch.cumsum(wm, dim=-1) - wm
    inter = 2.0 * (weights * (s_mid * w_before - wm_before)).sum(-1)
    intra = (weights.pow(2) * s_delta).sum(-1) / 3.0
    return inter + intra
