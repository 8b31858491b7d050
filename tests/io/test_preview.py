"""Previews: exposure, tone curves, sRGB, and the files Pillow writes (PNG, JPEG)."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from pathtracer.io.preview import aces_fitted, display, linear_to_srgb, preview_format, write_preview


def test_srgb_transfer_function_matches_the_standard_at_its_knots():
    """IEC 61966-2-1: linear below 0.0031308 (slope 12.92), 1.055 x^(1/2.4) - 0.055 above; the two
    pieces meet there; 0 -> 0, 1 -> 1, 0.18 (mid grey) -> 0.4614."""
    x = np.array([0.0, 0.0031308, 0.18, 1.0, 2.0])
    y = linear_to_srgb(x)
    assert y[0] == 0 and y[1] == pytest.approx(12.92 * 0.0031308) and y[3] == pytest.approx(1.0)
    assert y[2] == pytest.approx(0.461356, abs=1e-6) and y[4] == y[3]
    assert 1.055 * 0.0031308 ** (1 / 2.4) - 0.055 == pytest.approx(12.92 * 0.0031308, rel=1e-4)


def test_exposure_is_a_power_of_two_and_clip_saturates():
    image = np.full((2, 2, 3), 0.25)
    assert (display(image, exposure=2) == 255).all()  # 0.25 x 4 = 1: white
    assert (display(image, exposure=1) == display(np.full((2, 2, 3), 0.5))).all()
    assert (display(np.full((1, 1, 3), 7.0)) == 255).all()


def test_aces_curve_is_monotone_bounded_and_rolls_off_highlights():
    x = np.concatenate([[0.0], np.geomspace(1e-6, 1e6, 2000), [np.inf]])
    y = aces_fitted(x)
    assert y[0] == 0 and y[-1] == 1 and np.all(np.diff(y) >= 0) and np.all((0 <= y) & (y <= 1))
    # Narkowicz's formula at 0.6 x, checked at one point by hand: x = 1 -> 0.6 -> 0.8038...
    t = 0.6
    assert aces_fitted(np.array([1.0]))[0] == pytest.approx(t * (2.51 * t + 0.03) / (t * (2.43 * t + 0.59) + 0.14))
    # a highlight 4x brighter than white is not clipped: still distinguishable from 8x
    assert aces_fitted(np.array([4.0]))[0] < aces_fitted(np.array([8.0]))[0] < 1


def test_bad_values_map_to_black_or_white_and_bad_names_are_refused():
    image = np.array([[[np.nan, -1.0, np.inf]]])
    for curve in ("clip", "aces"):
        assert display(image, tonemap=curve).tolist() == [[[0, 0, 255]]]
    with pytest.raises(ValueError, match="tonemap"):
        display(image, tonemap="reinhard")
    with pytest.raises(ValueError, match="must end in"):
        preview_format("shot.exr")


@pytest.mark.parametrize("name, fmt", [("p.png", "PNG"), ("p.JPG", "JPEG"), ("p.jpeg", "JPEG")])
def test_preview_files_follow_the_suffix_and_decode_to_what_was_displayed(tmp_path, name, fmt):
    y, x = np.mgrid[0:9, 0:13] / 12.0
    image = np.stack([x, y, x * y], axis=2) * 3  # smooth, as renders are where JPEG is meant for
    path = str(tmp_path / name)
    write_preview(path, image, exposure=-1, tonemap="aces")
    with Image.open(path) as picture:
        assert picture.format == fmt and picture.size == (13, 9) and picture.mode == "RGB"
        decoded = np.asarray(picture)
    expected = display(image, exposure=-1, tonemap="aces")
    if fmt == "PNG":  # lossless
        assert np.array_equal(decoded, expected)
    else:  # JPEG at quality 95: close
        assert np.abs(decoded.astype(int) - expected).mean() < 4
    assert [p.name for p in tmp_path.iterdir()] == [name]  # written atomically: no temporary left
