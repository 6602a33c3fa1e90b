"""PSNR and SSIM: known values, the mask convention (True = excluded), uint8 and float inputs."""

import numpy as np
import pytest

from spartn.nerf.metrics import psnr, ssim


def test_psnr_known_value_and_dtypes():
    a = np.zeros((2, 4, 4, 3), np.uint8)
    b = np.full((2, 4, 4, 3), 51, np.uint8)  # 0.2 everywhere: MSE 0.04 → 13.98 dB
    assert psnr(a, b) == pytest.approx(10 * np.log10(1 / 0.04))
    assert psnr(a.astype(np.float32), b / 255.0) == pytest.approx(psnr(a, b))
    assert psnr(a, a) == float("inf")


def test_mask_excludes_pixels():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (3, 8, 8, 3), dtype=np.uint8)
    b = a.copy()
    mask = np.zeros((8, 8), bool)
    mask[6:, :] = True
    b[:, mask] = 255 - b[:, mask]
    assert psnr(a, b, mask) == float("inf")
    assert psnr(a, b) < 20
    assert ssim(a, b, mask) > ssim(a, b)


def test_ssim_identical_is_one_and_falls_with_noise():
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (2, 24, 24, 3), dtype=np.uint8)
    assert ssim(img, img) == pytest.approx(1.0)
    noisy = np.clip(img + rng.normal(0, 20, img.shape), 0, 255).astype(np.uint8)
    noisier = np.clip(img + rng.normal(0, 60, img.shape), 0, 255).astype(np.uint8)
    assert 1.0 > ssim(img, noisy) > ssim(img, noisier)


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match="shapes"):
        psnr(np.zeros((4, 4, 3)), np.zeros((4, 5, 3)))


def _ssim_reference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Wang et al. 2004's SSIM map, written out with scipy: 11-tap Gaussian window (σ = 1.5, radius 5) applied
    separably with mirrored borders, C1 = (0.01·L)², C2 = (0.03·L)², L = 1; averaged over channels."""
    from scipy.ndimage import gaussian_filter

    def blur(x):  # (H, W, 3): filter the two image axes only
        return gaussian_filter(x, sigma=(1.5, 1.5, 0), truncate=5 / 1.5, mode="mirror")

    x, y = a.astype(np.float64) / 255, b.astype(np.float64) / 255
    mx, my = blur(x), blur(y)
    vx, vy, cxy = blur(x * x) - mx**2, blur(y * y) - my**2, blur(x * y) - mx * my
    c1, c2 = 0.01**2, 0.03**2
    return (((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx**2 + my**2 + c1) * (vx + vy + c2))).mean(-1)


def test_ssim_matches_an_independent_computation():
    rng = np.random.default_rng(2)
    a = rng.integers(0, 256, (2, 20, 28, 3), dtype=np.uint8)
    b = np.clip(a * 0.7 + rng.normal(30, 25, a.shape), 0, 255).astype(np.uint8)
    ref = np.stack([_ssim_reference(x, y) for x, y in zip(a, b, strict=True)])
    assert ssim(a, b) == pytest.approx(ref.mean(), abs=1e-10)
    mask = np.zeros((20, 28), bool)
    mask[-6:, 8:20] = True  # excluded: the mean runs over the other pixels of every image
    assert ssim(a, b, mask) == pytest.approx(ref[:, ~mask].mean(), abs=1e-10)


def test_ssim_of_two_flat_images_is_the_luminance_term():
    """Constant images have zero variance and covariance: SSIM = (2μxμy + C1) / (μx² + μy² + C1)."""
    a = np.full((16, 16, 3), 0.2)
    b = np.full((16, 16, 3), 0.6)
    expected = (2 * 0.2 * 0.6 + 0.01**2) / (0.2**2 + 0.6**2 + 0.01**2)
    assert ssim(a, b) == pytest.approx(expected, abs=1e-12)
