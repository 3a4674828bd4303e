"""ratio_of_means_interval: exact where the ratio cannot vary, the stated coverage of a known ratio over simulated
draws (with a shifted truth as the control it must mostly miss), narrower with more draws, and clear errors."""

import numpy as np
import pytest

from jaxdc.eval.ratio_interval import ratio_of_means_interval


def simulated_draws(n, true_ratio, rng):
    """Per-draw errors of a reference and of a method `true_ratio` times as large on average: each draw has its own
    difficulty (shared by both, as one sparse pattern is for every method) and the method its own 3 % noise."""
    difficulty = rng.lognormal(0.0, 0.2, n)
    return true_ratio * difficulty * (1 + 0.03 * rng.standard_normal(n)), difficulty


def test_a_constant_ratio_gives_a_point_interval():
    reference = np.array([0.10, 0.14, 0.12, 0.20])
    np.testing.assert_allclose(ratio_of_means_interval(1.25 * reference, reference), (1.25,) * 3, rtol=1e-12)
    np.testing.assert_allclose(ratio_of_means_interval([0.3], [0.2]), (1.5,) * 3, rtol=1e-12)
    assert ratio_of_means_interval([0.0, 0.0], [0.1, 0.2]) == (0.0, 0.0, 0.0)  # a method exact on every draw


def test_the_ratio_is_of_means_and_lies_inside_its_interval():
    values, reference = np.array([1.0, 3.0]), np.array([2.0, 2.0])
    ratio, low, high = ratio_of_means_interval(values, reference)
    assert ratio == pytest.approx(1.0)  # the mean of the per-draw ratios would be 1.25
    assert low < ratio < high and low >= 0.5 and high <= 1.5


def test_the_interval_is_the_5th_and_95th_percentile_of_ratios_over_draws_resampled_in_pairs():
    rng = np.random.default_rng(3)
    values, reference = simulated_draws(12, 1.1, rng)
    # By hand: resample draw indices with the function's generator, keep each draw's pair together.
    picks = np.random.default_rng(7).integers(0, 12, size=(300, 12))
    expected = np.percentile(values[picks].mean(axis=1) / reference[picks].mean(axis=1), (5, 95))
    ratio, low, high = ratio_of_means_interval(values, reference, resamples=300, seed=7)
    np.testing.assert_allclose((low, high), expected, rtol=1e-12)
    assert ratio == pytest.approx(values.mean() / reference.mean(), rel=1e-12)
    # Controls: unpaired resampling (values and reference drawn separately), or a 95 % interval, differ from it.
    unpaired = np.percentile(values[picks].mean(axis=1) / reference[picks[::-1]].mean(axis=1), (5, 95))
    assert not np.allclose(unpaired, expected, rtol=1e-3)
    assert not np.allclose(ratio_of_means_interval(values, reference, level=0.95, resamples=300, seed=7)[1:],
                           expected, rtol=1e-3)


def test_the_90_percent_interval_covers_a_known_ratio_about_90_percent_of_the_time():
    rng = np.random.default_rng(0)
    covered, covered_shifted = 0, 0
    experiments = 300
    for _ in range(experiments):
        values, reference = simulated_draws(32, 1.10, rng)
        _, low, high = ratio_of_means_interval(values, reference, resamples=500, seed=int(rng.integers(1 << 30)))
        covered += low <= 1.10 <= high
        covered_shifted += low <= 1.10 * 1.02 <= high  # a truth 2 % off: within the draws' noise, yet mostly missed
    assert 0.82 <= covered / experiments <= 0.96
    assert covered_shifted / experiments < 0.5


def test_more_draws_narrow_the_interval_about_as_one_over_the_square_root():
    rng = np.random.default_rng(1)
    widths = {}
    for n in (16, 256):
        _, low, high = ratio_of_means_interval(*simulated_draws(n, 1.0, rng))
        widths[n] = high - low
    assert 2.5 < widths[16] / widths[256] < 6.5  # sqrt(256 / 16) = 4


@pytest.mark.parametrize("values, reference, message", [
    ([1.0, 2.0], [1.0], "equal-length"),
    ([], [], "equal-length"),
    ([1.0, -0.1], [1.0, 1.0], ">= 0"),
    ([1.0, 1.0], [1.0, 0.0], "reference's > 0"),
    ([1.0, np.nan], [1.0, 1.0], "finite"),
])
def test_bad_input_is_a_clear_error(values, reference, message):
    with pytest.raises(ValueError, match=message):
        ratio_of_means_interval(values, reference)


def test_a_level_outside_zero_one_is_an_error():
    with pytest.raises(ValueError, match="level"):
        ratio_of_means_interval([1.0, 2.0], [1.0, 2.0], level=90)
