"""Tests of validation.metrics: each expected value is written beside its assertion with its source."""

import numpy as np
import pytest

from validation import metrics

# Sharma, Wu and Dalal (2005), Color Res. Appl. 30(1), Table 1: (Lab1, Lab2, Delta E00), pairs
# 1, 2, 3, 4, 7, 13, 17, 25, 29 and 34 of the published 34 test pairs.
SHARMA_2005_PAIRS = [
    ((50.0000, 2.6772, -79.7751), (50.0000, 0.0000, -82.7485), 2.0425),
    ((50.0000, 3.1571, -77.2803), (50.0000, 0.0000, -82.7485), 2.8615),
    ((50.0000, 2.8361, -74.0200), (50.0000, 0.0000, -82.7485), 3.4412),
    ((50.0000, -1.3802, -84.2814), (50.0000, 0.0000, -82.7485), 1.0000),
    ((50.0000, 0.0000, 0.0000), (50.0000, -1.0000, 2.0000), 2.3669),
    ((50.0000, 2.4900, -0.0010), (50.0000, -2.4900, 0.0009), 7.1792),
    ((50.0000, 2.5000, 0.0000), (73.0000, 25.0000, -18.0000), 27.1492),
    ((60.2574, -34.0099, 36.2677), (60.4626, -34.1751, 39.4387), 1.2644),
    ((22.7233, 20.0904, -46.6940), (23.0331, 14.9730, -42.5619), 2.0373),
    ((2.0776, 0.0795, -1.1350), (0.9033, -0.0636, -0.5514), 0.9082),
]


def _image(seed=0, shape=(24, 32)):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.05, 0.6, size=shape + (3,))


@pytest.mark.parametrize("lab_a, lab_b, expected", SHARMA_2005_PAIRS)
def test_delta_e_2000_reproduces_sharma_2005(lab_a, lab_b, expected):
    # Expected: the published Delta E00 to 4 decimals (Sharma et al. 2005, Table 1).
    got = metrics.delta_e_2000(np.array(lab_a), np.array(lab_b))
    assert got == pytest.approx(expected, abs=5e-5)
    # CIEDE2000 is symmetric in its arguments (Sharma et al. 2005, pairs 7 and 8).
    assert metrics.delta_e_2000(np.array(lab_b), np.array(lab_a)) == pytest.approx(got, abs=1e-9)


def test_identical_images_have_zero_error():
    a = _image()
    m = metrics.image_metrics(a, a.copy())
    # Expected: 0 for every metric (a difference of an image with itself).
    assert m.delta_e_mean == 0.0 and m.delta_e_p95 == 0.0 and m.delta_e_median == 0.0
    assert m.relmse == 0.0 and m.smape == 0.0


def test_exposure_is_the_stated_percentile_and_masks_apply():
    b = _image(1)
    mask = np.zeros(b.shape[:2], dtype=bool)
    mask[:4, :4] = True
    b[:4, :4] = 100.0  # a bright emitter: must not set the white level
    m = metrics.image_metrics(b * 1.01, b, emitter_mask=mask)
    y = metrics.luminance(b[~mask])
    # Expected white level: the 99th percentile of the non-emitter luminance / 0.8 (module doc).
    assert m.white_level == pytest.approx(np.percentile(y, 99) / 0.8, rel=1e-12)
    # Masked: the 16 emitter pixels plus those whose normalised luminance exceeds 1 (L* > 100).
    saturated = (metrics.luminance(b / m.white_level) > 1) & ~mask
    assert m.masked_fraction == pytest.approx((16 + saturated.sum()) / mask.size)
    assert np.isnan(m.delta_e_map[:4, :4]).all()


def test_relmse_of_scaled_image():
    b = _image(2)
    s = 1.3
    eps = 1e-2
    # Expected: ((s b - b)^2 / (b^2 + eps)) = (s - 1)^2 b^2 / (b^2 + eps), averaged (definition).
    expected = (s - 1) ** 2 * np.mean(b**2 / (b**2 + eps))
    assert metrics.relmse(s * b, b, eps=eps) == pytest.approx(expected, rel=1e-12)


def test_smape_known_values():
    # Expected: 2 |1 - 3| / (1 + 3) = 1 and 2 |2 - 2| / 4 = 0, mean 0.5; 0/0 counts as 0, so
    # appending a (0, 0) pair gives (1 + 0 + 0) / 3.
    assert metrics.smape(np.array([1.0, 2.0]), np.array([3.0, 2.0])) == pytest.approx(0.5)
    assert metrics.smape(np.array([1.0, 2.0, 0.0]), np.array([3.0, 2.0, 0.0])) == \
        pytest.approx(1.0 / 3.0)


def test_luminance_ratio_of_a_darker_image_over_unmasked_pixels():
    b = _image(3)
    mask = np.zeros(b.shape[:2], dtype=bool)
    mask[:2] = True
    a = 0.84 * b
    a[:2] = 50.0  # masked pixels: must not count
    m = metrics.image_metrics(a, b, emitter_mask=mask)
    # Expected: a uniform scale s gives mean Y(s b) / mean Y(b) = s = 0.84 (luminance is linear),
    # and an error |0.84 - 1| = 0.16 (module docstring).
    assert m.luminance_ratio == pytest.approx(0.84, rel=1e-12)
    assert m.luminance_error == pytest.approx(0.16, rel=1e-12)
    assert {"luminance_ratio", "luminance_error"} <= set(m.summary())


def test_element_metrics_hand_made_case():
    # Four grey elements; errors |a - b| / b = 0.1, 0.0, 0.5, 0.2 with areas 1, 1, 1, 7.
    reference = np.array([1.0, 2.0, 1.0, 5.0])[:, None] * np.ones(3)
    radiosity = np.array([1.1, 2.0, 1.5, 4.0])[:, None] * np.ones(3)
    areas = np.array([1.0, 1.0, 1.0, 7.0])
    m = metrics.element_metrics(radiosity, reference, areas)
    # Expected mean: (0.1 + 0 + 0.5 + 7 * 0.2) / 10 = 0.2.
    assert m.mean == pytest.approx(0.2)
    # Expected weighted p95: sorted errors 0, 0.1, 0.2 (weight 7), 0.5 -> cumulative weights
    # 1, 2, 9, 10; 95 % of 10 = 9.5 is first reached at 0.5.
    assert m.p95 == pytest.approx(0.5)
    assert m.max == pytest.approx(0.5)


def test_element_metrics_floor_for_black_elements():
    # A black reference element (area 1) beside a lit one (area 9, Y = 10): the area-weighted
    # mean reference luminance is 9, the floor 1 % of it = 0.09. hradio's 0.009 on the black
    # element counts as 0.009 / 0.09 = 0.1, the exact lit element as 0: mean (1 * 0.1) / 10.
    reference = np.array([0.0, 10.0])
    radiosity = np.array([0.009, 10.0])
    m = metrics.element_metrics(radiosity, reference, np.array([1.0, 9.0]))
    assert m.mean == pytest.approx(0.01)
    assert m.max == pytest.approx(0.1)


def test_area_weighted_mean_per_group():
    values = np.array([1.0, 3.0, 10.0])
    areas = np.array([1.0, 3.0, 2.0])
    # Expected: group 0 = (1*1 + 3*3) / 4 = 2.5, group 1 = 10, group 2 empty = NaN.
    got = metrics.area_weighted_mean(values, areas, np.array([0, 0, 1]), 3)
    assert got[:2] == pytest.approx([2.5, 10.0])
    assert np.isnan(got[2])


def test_shape_mismatch_is_a_clear_error():
    with pytest.raises(ValueError, match="one size"):
        metrics.image_metrics(_image(0, (4, 4)), _image(0, (4, 5)))
