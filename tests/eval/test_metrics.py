import math

import numpy as np
import pytest

from jaxdc.errors import InputDataError
from jaxdc.eval.metrics import METRIC_NAMES, PRED_FLOOR_M, EdgeBand, MetricAccumulator, depth_edge_band, get_protocol, \
    image_metrics

# gt 0 is a hole; valid pixels (nyu) are gt = 1, 2, 4 with pred = 2, 2, 5:
#   errors 1, 0, 1 -> MAE 2/3, RMSE sqrt(2/3)
#   inverse errors 1/2 - 1 = -0.5, 0, 1/5 - 1/4 = -0.05 -> iMAE 0.55/3, iRMSE sqrt(0.2525/3)
#   relative errors 1, 0, 0.25 -> AbsREL 1.25/3
#   ratios 2, 1, 1.25 -> delta1 1/3 (1.25 is not < 1.25), delta2 2/3, delta3 2/3 (2 > 1.953125)
GT = np.array([[1.0, 2.0], [4.0, 0.0]])
PRED = np.array([[2.0, 2.0], [5.0, 3.0]])
EXPECTED_NYU = {"mae": 2 / 3, "rmse": math.sqrt(2 / 3), "imae": 0.55 / 3, "irmse": math.sqrt(0.2525 / 3),
                "absrel": 1.25 / 3, "delta1": 1 / 3, "delta2": 2 / 3, "delta3": 2 / 3}


def test_nyu_metrics_by_hand():
    scores = image_metrics(PRED, GT, get_protocol("nyu"))
    assert set(scores) == set(METRIC_NAMES)
    for name, value in EXPECTED_NYU.items():
        np.testing.assert_allclose(scores[name], value, rtol=1e-12, err_msg=name)


def test_void_range_and_units_mm_and_per_km():
    # gt 6 m is outside VOID's (0.2, 5.0) and gt 0.1 m below it; the rest equals the NYU case.
    gt = np.array([[1.0, 2.0], [4.0, 6.0], [0.1, 0.0]])[..., None]  # (H,W,1) is accepted too
    pred = np.array([[2.0, 2.0], [5.0, 1.0], [3.0, 3.0]])[..., None]
    scores = image_metrics(pred, gt, get_protocol("void"))
    np.testing.assert_allclose(scores["mae"], 1000 * 2 / 3, rtol=1e-12)  # mm
    np.testing.assert_allclose(scores["rmse"], 1000 * math.sqrt(2 / 3), rtol=1e-12)
    np.testing.assert_allclose(scores["imae"], 1000 * 0.55 / 3, rtol=1e-12)  # 1/km = 1000 * 1/m
    np.testing.assert_allclose(scores["irmse"], 1000 * math.sqrt(0.2525 / 3), rtol=1e-12)
    np.testing.assert_allclose(scores["absrel"], 1.25 / 3, rtol=1e-12)  # unitless: no scaling
    np.testing.assert_allclose(scores["delta1"], 1 / 3, rtol=1e-12)


def test_synthetic_protocol_bounds_are_exclusive():
    gt = np.array([[0.1, 10.0, 5.0]])
    pred = np.array([[1.0, 1.0, 6.0]])
    scores = image_metrics(pred, gt, get_protocol("synthetic"))  # only gt = 5 m counts
    np.testing.assert_allclose(scores["mae"], 1.0)
    np.testing.assert_allclose(scores["imae"], 1 / 5 - 1 / 6)


def test_holes_in_prediction_are_scored_at_the_floor():
    scores = image_metrics(np.array([[0.0]]), np.array([[1.0]]), get_protocol("nyu"))
    np.testing.assert_allclose(scores["imae"], 1 / PRED_FLOOR_M - 1.0)
    np.testing.assert_allclose(scores["mae"], 1.0 - PRED_FLOOR_M)


def test_mean_is_over_images_not_pixels():
    acc = MetricAccumulator(get_protocol("nyu"))
    acc.add(PRED, GT)  # MAE 2/3 over 3 pixels
    acc.add(np.array([[4.0, 9.0]]), np.array([[1.0, 0.0]]))  # MAE 3 over 1 pixel
    acc.add(np.ones((2, 2)), np.zeros((2, 2)))  # no valid pixel: skipped
    assert acc.count == 2 and acc.skipped == 1
    np.testing.assert_allclose(acc.mean()["mae"], (2 / 3 + 3) / 2)  # pooled pixels would give 5/4


def test_batches_split_into_images():
    acc = MetricAccumulator(get_protocol("nyu"))
    acc.add_batch(np.stack([PRED, PRED])[..., None], np.stack([GT, GT])[..., None])
    assert acc.count == 2
    np.testing.assert_allclose(acc.mean()["rmse"], math.sqrt(2 / 3))


def test_bad_inputs_raise_input_data_error():
    with pytest.raises(InputDataError, match="shape"):
        image_metrics(np.ones((2, 3)), np.ones((3, 2)), get_protocol("nyu"))
    with pytest.raises(InputDataError, match="NaN"):
        image_metrics(np.array([[np.nan]]), np.array([[1.0]]), get_protocol("nyu"))
    with pytest.raises(InputDataError, match="unknown protocol"):
        get_protocol("kitti")
    with pytest.raises(InputDataError, match="no image"):
        MetricAccumulator(get_protocol("nyu")).mean()


# A hand-made step edge: columns 0-4 at 1 m, columns 5-9 at 2 m (a 100 % jump), one hole at (0, 0).
STEP_GT = np.where(np.arange(10)[None, :] < 5, 1.0, 2.0) * np.ones((6, 1))
STEP_GT[0, 0] = 0.0


def _band(gt, band):
    return depth_edge_band(gt, gt > 0, band)


def test_edge_band_of_a_step_is_the_columns_within_the_radius():
    for radius, columns in ((0, [4, 5]), (1, [3, 4, 5, 6]), (2, [2, 3, 4, 5, 6, 7])):
        expected = np.zeros(STEP_GT.shape, bool)
        expected[:, columns] = True
        np.testing.assert_array_equal(_band(STEP_GT, EdgeBand(0.1, radius)), expected & (STEP_GT > 0),
                                      err_msg=f"radius {radius}")
    # Negative control: a radius off by one gives another pixel set.
    assert not np.array_equal(_band(STEP_GT, EdgeBand(0.1, 1)), _band(STEP_GT, EdgeBand(0.1, 2)))


def test_edge_band_ignores_gradual_slopes_and_holes():
    ramp = 1.0 + 0.05 * np.arange(10)[None, :] * np.ones((6, 1))  # at most 5 % between neighbours
    assert not _band(ramp, EdgeBand(0.1, 3)).any()
    assert _band(ramp, EdgeBand(0.04, 0)).any()  # negative control: a lower threshold calls the slope an edge
    holes = np.ones((6, 10))
    holes[2, 3] = 0.0  # a hole next to valid depth is no discontinuity (its depth is unknown)
    assert not _band(holes, EdgeBand(0.1, 3)).any()
    vertical = STEP_GT.T.copy()  # the same step along the other axis
    assert _band(vertical, EdgeBand(0.1, 0)).sum() == 2 * vertical.shape[1]  # rows 4 and 5 (the hole is at row 0)


def test_edge_metrics_split_the_error_between_band_and_rest():
    band = EdgeBand(0.1, 1)
    pred = STEP_GT.copy()
    pred[:, 3:7] += 0.5  # wrong only in the band
    pred[:, 9] += 0.2  # and in one column of the rest
    scores = image_metrics(pred, STEP_GT, get_protocol("nyu"), band)
    np.testing.assert_allclose(scores["edge_mae"], 0.5, rtol=1e-12)
    np.testing.assert_allclose(scores["edge_rmse"], 0.5, rtol=1e-12)
    rest = ~_band(STEP_GT, band) & (STEP_GT > 0)
    np.testing.assert_allclose(scores["rest_mae"], 0.2 * 6 / rest.sum(), rtol=1e-12)
    assert rest.sum() == 6 * 6 - 1  # six columns of six rows, less the hole
    assert not np.isclose(scores["rest_mae"], scores["mae"])  # negative control: not the overall MAE
    assert "edge_mae" not in image_metrics(pred, STEP_GT, get_protocol("nyu"))  # only with a band


def test_edge_metrics_average_over_the_images_that_have_a_band():
    acc = MetricAccumulator(get_protocol("nyu"), EdgeBand(0.1, 1))
    acc.add(STEP_GT + 0.5, STEP_GT)
    acc.add(np.full((6, 10), 2.0), np.ones((6, 10)))  # a flat image: no edge band, MAE 1
    means = acc.mean()
    np.testing.assert_allclose(means["edge_mae"], 0.5)  # the flat image does not count
    np.testing.assert_allclose(means["rest_mae"], (0.5 + 1.0) / 2)
    flat = MetricAccumulator(get_protocol("nyu"), EdgeBand(0.1, 1))
    flat.add(np.ones((4, 4)), np.ones((4, 4)))
    assert "edge_mae" not in flat.mean() and "rest_mae" in flat.mean()
