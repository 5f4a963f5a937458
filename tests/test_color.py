"""sRGB and linear light (renderer.color): the curves of IEC 61966-2-1."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.color import is_srgb, linear_to_srgb, srgb_to_linear
from renderer.errors import InputError
from renderer.views import SynthesisSettings


def test_known_values_of_the_curves() -> None:
    # Half the light of white is code 0.7354; code 0.5 is 21.4 % of the light.
    assert linear_to_srgb(np.array(0.5)) == pytest.approx(0.735357, abs=1e-6)
    assert srgb_to_linear(np.array(0.5)) == pytest.approx(0.214041, abs=1e-6)
    assert srgb_to_linear(np.array([0.0, 1.0])) == pytest.approx([0.0, 1.0])
    # The linear toe and the power segment meet without a jump.
    assert srgb_to_linear(np.array(0.04045)) == pytest.approx(0.04045 / 12.92)
    assert linear_to_srgb(np.array(0.0031308)) == pytest.approx(0.0031308 * 12.92, rel=1e-4)


def test_the_curves_invert_each_other() -> None:
    codes = np.linspace(0.0, 1.0, 1001)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(codes)), codes, atol=1e-12)


def test_auto_means_linear_for_float_images_only() -> None:
    assert is_srgb("auto", np.dtype(np.uint8)) and is_srgb("auto", np.dtype(np.uint16))
    assert not is_srgb("auto", np.dtype(np.float32))
    assert is_srgb("srgb", np.dtype(np.float32)) and not is_srgb("linear", np.dtype(np.uint8))
    with pytest.raises(InputError, match="color_encoding"):
        SynthesisSettings(color_encoding="gamma22")  # type: ignore[arg-type]
