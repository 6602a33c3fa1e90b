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
