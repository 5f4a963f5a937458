"""Tests of renderer.metrics: PSNR, SSIM and image conversion, on generated data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from renderer.errors import InputError
from renderer.metrics import gaussian_window, psnr, ssim, ssim_map_of, to_float


def _random_image(shape: tuple[int, ...], seed: int = 0) -> np.ndarray:
    """Smooth-ish random float32 image in [0, 1] (noise blurred by a box, so SSIM has structure)."""
    rng = np.random.default_rng(seed)
    noise = rng.random(shape)
    blurred = (
        noise + np.roll(noise, 1, 0) + np.roll(noise, 1, 1) + np.roll(noise, (1, 1), (0, 1))
    ) / 4.0
    return blurred.astype(np.float32)


# -- to_float ---------------------------------------------------------------


def test_to_float_scales_integer_types_to_unit_range() -> None:
    assert to_float(np.array([0, 51, 255], dtype=np.uint8)).tolist() == pytest.approx(
        [0.0, 0.2, 1.0]
    )
    assert to_float(np.array([0, 65535], dtype=np.uint16)).tolist() == [0.0, 1.0]
    assert to_float(np.array([0, 255], dtype=np.uint8)).dtype == np.float32


def test_to_float_keeps_float_values_as_float32() -> None:
    values = np.array([0.25, 0.5], dtype=np.float64)
    converted = to_float(values)
    assert converted.dtype == np.float32
    assert converted.tolist() == [0.25, 0.5]


def test_to_float_rejects_other_dtypes() -> None:
    with pytest.raises(InputError):
        to_float(np.array([1, 2], dtype=np.int32))


# -- PSNR -------------------------------------------------------------------


def test_psnr_of_constant_error_0_1_is_20_db() -> None:
    a = np.zeros((8, 9, 3), dtype=np.float32)
    assert psnr(a, a + np.float32(0.1)) == pytest.approx(20.0, abs=1e-5)


def test_psnr_converts_uint8_and_uint16() -> None:
    a8 = np.zeros((4, 4), dtype=np.uint8)
    b8 = np.full((4, 4), 51, dtype=np.uint8)  # error 0.2
    assert psnr(a8, b8) == pytest.approx(10.0 * math.log10(1.0 / 0.04), abs=1e-5)
    a16 = np.zeros((4, 4, 3), dtype=np.uint16)
    b16 = np.full((4, 4, 3), 6553.5, dtype=np.float64).round().astype(np.uint16)  # error ~0.1
    assert psnr(a16, b16) == pytest.approx(20.0, abs=1e-3)
    # Mixed input types compare on the same [0, 1] scale.
    assert psnr(a8, b8.astype(np.float32) / 255.0) == pytest.approx(psnr(a8, b8), abs=1e-5)


def test_psnr_is_infinite_for_identical_images() -> None:
    image = _random_image((16, 16, 3))
    assert psnr(image, image.copy()) == float("inf")


def test_psnr_peak_scales_the_ratio() -> None:
    a = np.zeros((4, 4), dtype=np.float32)
    b = a + np.float32(0.1)
    assert psnr(a, b, peak=2.0) - psnr(a, b) == pytest.approx(20.0 * math.log10(2.0), abs=1e-5)


def test_psnr_mask_selects_the_pixels_that_count() -> None:
    a = np.zeros((10, 10, 3), dtype=np.float32)
    b = a.copy()
    b[:, 5:] = 0.5  # error only on the right half
    left = np.zeros((10, 10), dtype=bool)
    left[:, :5] = True
    assert psnr(a, b, mask=left) == float("inf")
    assert psnr(a, b, mask=~left) == pytest.approx(10.0 * math.log10(1.0 / 0.25), abs=1e-5)
    # Unmasked: half the pixels err by 0.5, MSE 0.125.
    assert psnr(a, b) == pytest.approx(10.0 * math.log10(1.0 / 0.125), abs=1e-5)


def test_psnr_rejects_empty_mask_and_bad_shapes() -> None:
    a = np.zeros((4, 4, 3), dtype=np.float32)
    with pytest.raises(InputError):
        psnr(a, a, mask=np.zeros((4, 4), dtype=bool))
    with pytest.raises(InputError):
        psnr(a, a, mask=np.ones((4, 5), dtype=bool))
    with pytest.raises(InputError):
        psnr(a, np.zeros((4, 5, 3), dtype=np.float32))


# -- SSIM -------------------------------------------------------------------


def test_gaussian_window_is_normalised_and_symmetric() -> None:
    window = gaussian_window()
    assert window.shape == (11,)
    assert window.sum() == pytest.approx(1.0)
    assert np.allclose(window, window[::-1])
    assert window[5] / window[6] == pytest.approx(math.exp(1.0 / (2 * 1.5**2)))


def test_ssim_is_one_for_identical_images() -> None:
    image = _random_image((24, 30, 3))
    assert ssim(image, image) == pytest.approx(1.0, abs=1e-9)
    grey = image[..., 0]
    assert ssim(grey, grey) == pytest.approx(1.0, abs=1e-9)


def test_ssim_drops_with_noise_monotonically() -> None:
    image = _random_image((32, 32, 3))
    rng = np.random.default_rng(1)
    noise = rng.standard_normal(image.shape).astype(np.float32)
    scores = [ssim(image, np.clip(image + level * noise, 0, 1)) for level in (0.01, 0.05, 0.2)]
    assert 1.0 > scores[0] > scores[1] > scores[2]
    assert scores[2] < 0.5


def test_ssim_of_constant_images_follows_the_luminance_term() -> None:
    # Zero variance: SSIM = (2 a b + C1) / (a^2 + b^2 + C1) everywhere.
    a = np.full((16, 16), 0.5, dtype=np.float32)
    b = np.full((16, 16), 0.6, dtype=np.float32)
    c1 = 0.01**2
    assert ssim(a, b) == pytest.approx((2 * 0.5 * 0.6 + c1) / (0.25 + 0.36 + c1), abs=1e-6)


def test_ssim_map_matches_a_direct_2d_window_computation() -> None:
    x = _random_image((14, 17), seed=2).astype(np.float64)
    y = np.clip(x + 0.1 * np.random.default_rng(3).standard_normal(x.shape), 0, 1)
    window = np.outer(gaussian_window(), gaussian_window())
    px = np.pad(x, 5, mode="symmetric")
    py = np.pad(y, 5, mode="symmetric")
    c1, c2 = 0.01**2, 0.03**2
    expected = np.empty(x.shape)
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            wx, wy = px[i : i + 11, j : j + 11], py[i : i + 11, j : j + 11]
            mx, my = (window * wx).sum(), (window * wy).sum()
            vx = (window * wx * wx).sum() - mx * mx
            vy = (window * wy * wy).sum() - my * my
            cxy = (window * wx * wy).sum() - mx * my
            expected[i, j] = ((2 * mx * my + c1) * (2 * cxy + c2)) / (
                (mx * mx + my * my + c1) * (vx + vy + c2)
            )
    assert np.allclose(ssim_map_of(x, y), expected, atol=1e-10)


def test_ssim_mask_ignores_the_corrupted_region() -> None:
    image = _random_image((40, 40, 3))
    damaged = image.copy()
    damaged[:, 20:] = np.random.default_rng(4).random((40, 20, 3))
    clean = np.zeros((40, 40), dtype=bool)
    clean[:, :14] = True  # more than the window radius (5) from the damage
    assert ssim(image, damaged, mask=clean) == pytest.approx(1.0, abs=1e-9)
    assert ssim(image, damaged) < 0.8
    assert ssim(image, damaged, mask=~clean) < ssim(image, damaged)


def test_ssim_accepts_uint8_and_rejects_bad_masks() -> None:
    image = (_random_image((16, 16, 3)) * 255).astype(np.uint8)
    assert ssim(image, image) == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(InputError):
        ssim(image, image, mask=np.zeros((16, 16), dtype=bool))
    with pytest.raises(InputError):
        ssim(image, image[:8])
