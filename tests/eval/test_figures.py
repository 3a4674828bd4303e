import json

import cv2
import numpy as np
import pytest

from jaxdc.errors import InputDataError
from jaxdc.eval.figures import colourise_depth, qualitative_grid, training_curves


def test_colourise_depth_near_is_warm_and_holes_black():
    depth = np.array([[1.0, 2.0, 0.0]], np.float32)
    rgb = colourise_depth(depth, lo=1.0, hi=2.0)
    assert rgb.shape == (1, 3, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb[0, 2], 0)
    # turbo: the top end (near) is red, the bottom end (far) blue-ish
    assert rgb[0, 0, 0] > rgb[0, 0, 2] and rgb[0, 1, 2] > rgb[0, 1, 0]


def test_figures_are_written(tmp_path):
    pytest.importorskip("matplotlib", reason="figures are the optional 'figures' extra")
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 3, size=(24, 32)).astype(np.float32)
    sample = {"rgb": rng.uniform(size=(24, 32, 3)).astype(np.float32), "sparse": np.where(gt > 2.8, gt, 0),
              "pred": gt + 0.1, "gt": gt, "label": "frame 0"}
    grid = cv2.imread(qualitative_grid([sample, sample], tmp_path / "grid.png", title="t"))
    assert grid is not None and grid.shape[0] > 200 and grid.shape[1] > 1000  # 2 rows x 5 panels
    metrics = tmp_path / "metrics.jsonl"
    metrics.write_text("\n".join(json.dumps({"step": s, "loss": 1.0 / s, "lr": 1e-3, "tag": "x"}) for s in (1, 2, 3)))
    curves = cv2.imread(training_curves(metrics, tmp_path / "curves.png"))
    assert curves is not None and curves.shape[1] >= 2 * 400  # two numeric panels: loss, lr
    with pytest.raises(InputDataError, match="no records"):
        (tmp_path / "empty.jsonl").write_text("{}\n")
        training_curves(tmp_path / "empty.jsonl", tmp_path / "c.png")
