"""benchmarks/real_frame_adaptation.py: the right view's sparse map holds the left view's own points, projected
by the stereo geometry; a quick run adapts both arms and scores them; an existing runs folder is refused."""

import json

import numpy as np
import pytest
from benchmark_scripts import load_benchmark_script
from test_real_frame_script import write_frame

from jaxdc.data import middlebury


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("real_frame_adaptation.py")


def test_points_move_along_the_baseline_by_their_disparity_and_keep_their_depth(script):
    K = np.array([[120.0, 0, 63.3], [0, 120.0, 47.6], [0, 0, 1]])
    baseline = 0.2
    rng = np.random.default_rng(0)
    v, u, z = np.arange(0, 96, 2), rng.integers(0, 128, 48), rng.uniform(1.0, 4.0, 48)  # one point a row
    sparse = np.zeros((96, 128))
    sparse[v, u] = z
    right = script.points_in_right_view(sparse, K, baseline)
    # The same points back-projected, moved by the relative pose left -> right, and projected again.
    points = np.linalg.solve(K, np.stack([u, v, np.ones_like(u)]).astype(float)).T * z[:, None]
    moved = np.c_[points, np.ones(len(points))] @ middlebury.left_to_right(
        middlebury.StereoCalibration(120.0, 63.3, 47.6, 0.0, baseline)).T
    projected = moved[:, :3] @ K.T
    u_right = np.round(projected[:, 0] / projected[:, 2]).astype(int)
    seen = u_right >= 0
    assert 0 < seen.sum() < len(seen)  # some points leave the view
    np.testing.assert_allclose(right[v[seen], u_right[seen]], moved[seen, 2], rtol=1e-12)
    assert np.count_nonzero(right) == seen.sum()
    # Control: moving the points the other way puts them on other pixels.
    assert not np.allclose(right, script.points_in_right_view(sparse, K, -baseline))
    # Two points reaching one pixel: the nearer one is kept.
    clash = np.zeros((4, 20))
    clash[1, 10], clash[1, 11] = 2.0, 1.0  # disparities 1.2 and 2.4 px: both land on column 9
    crowded = script.points_in_right_view(clash, np.array([[240.0, 0, 10], [0, 240.0, 2], [0, 0, 1]]), 0.01)
    assert crowded[1, 9] == 1.0 and np.count_nonzero(crowded) == 1


def test_the_control_arm_is_the_recipe_without_its_photometric_term(script):
    from jaxdc.config import apply_overrides, load_config

    recipe = load_config("synthetic")
    control = apply_overrides(recipe, script.ARMS["no_photometric"])
    assert recipe.loss.geometry_consistency and not control.loss.geometry_consistency
    assert apply_overrides(recipe, script.ARMS["stereo"]) == recipe


def test_quick_run_adapts_and_scores(script, tmp_path):
    data = write_frame(tmp_path / "frame")
    out = tmp_path / "out"
    assert script.main(["--quick", "--data", str(data), "--out", str(out)]) == 0
    report = json.loads((out / "real_frame_adaptation.json").read_text())
    (draw,) = report["draws"]
    methods = draw["methods"]
    assert {script.LINEAR, "Ours (shipped furnished model)", "furnished, adapted: stereo"} <= set(methods)
    assert all(np.isfinite(m["rmse"]) for m in methods.values())
    assert (out / "runs" / "draw0_stereo" / "metrics.jsonl").is_file()
    assert "| furnished, adapted: stereo |" in (out / "real_frame_adaptation.md").read_text()
    # A second run into the same --out would resume those runs instead of redoing them: refused.
    assert script.main(["--quick", "--data", str(data), "--out", str(out)]) == 2
