"""benchmarks/real_frame_adaptation.py: the second view's sparse map holds the view's own points, moved by the
stereo geometry (or any pose: checked against OpenCV's projection); the adaptation runs the documented fine-tuning
commands; a quick run writes the pair (for RPX's frame, with the pose stage's estimate in place of the pose it
lacks), scores what the adaptation returns and reports it; an existing runs folder is refused. (Training from an init
checkpoint is tests/train/test_loop.py's to check; here a stand-in for it keeps the suite short.)"""

import json
import os

import cv2
import numpy as np
import pytest
from benchmark_scripts import load_benchmark_script
from test_real_frame_script import write_frame, write_rpx_frame

from jaxdc.data import middlebury
from jaxdc.poses import estimate as pose_estimate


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
    T = middlebury.left_to_right(middlebury.StereoCalibration(120.0, 63.3, 47.6, 0.0, baseline))
    right = script.points_in_view(sparse, K, T)
    # The same points back-projected, moved by the relative pose left -> right, and projected again.
    points = np.linalg.solve(K, np.stack([u, v, np.ones_like(u)]).astype(float)).T * z[:, None]
    moved = np.c_[points, np.ones(len(points))] @ T.T
    projected = moved[:, :3] @ K.T
    u_right = np.round(projected[:, 0] / projected[:, 2]).astype(int)
    seen = u_right >= 0
    assert 0 < seen.sum() < len(seen)  # some points leave the view
    np.testing.assert_allclose(right[v[seen], u_right[seen]], moved[seen, 2], rtol=1e-12)
    assert np.count_nonzero(right) == seen.sum()
    # Control: moving the points the other way puts them on other pixels.
    assert not np.allclose(right, script.points_in_view(sparse, K, np.linalg.inv(T)))
    # Two points reaching one pixel: the nearer one is kept.
    clash = np.zeros((4, 20))
    clash[1, 10], clash[1, 11] = 2.0, 1.0  # disparities 1.2 and 2.4 px: both land on column 9
    shift = np.eye(4)
    shift[0, 3] = -0.01
    crowded = script.points_in_view(clash, np.array([[240.0, 0, 10], [0, 240.0, 2], [0, 0, 1]]), shift)
    assert crowded[1, 9] == 1.0 and np.count_nonzero(crowded) == 1


def test_points_under_any_pose_land_where_opencv_projects_them(script):
    K = np.array([[100.0, 0, 31.5], [0, 100.0, 23.5], [0, 0, 1]])
    rng = np.random.default_rng(1)
    sparse = np.where(rng.random((48, 64)) < 0.1, rng.uniform(1.0, 5.0, (48, 64)), 0.0)
    rvec, tvec = np.array([0.02, -0.05, 0.03]), np.array([0.04, -0.01, 0.02])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = cv2.Rodrigues(rvec)[0], tvec
    moved = script.points_in_view(sparse, K, T)
    v, u = np.nonzero(sparse)
    points = np.linalg.solve(K, np.stack([u, v, np.ones_like(u)]).astype(float)).T * sparse[v, u][:, None]
    pixels = cv2.projectPoints(points, rvec, tvec, K, None)[0][:, 0]
    depth = (points @ T[:3, :3].T + tvec)[:, 2]
    col, row = np.round(pixels).astype(int).T
    inside = (col >= 0) & (col < 64) & (row >= 0) & (row < 48)
    expected = np.full((48, 64), np.inf)
    np.minimum.at(expected, (row[inside], col[inside]), depth[inside])
    np.testing.assert_allclose(moved, np.where(np.isfinite(expected), expected, 0.0), rtol=1e-12)
    assert 0 < inside.sum() < len(inside)
    # Control: the identity pose leaves the points where they were, which this pose does not.
    np.testing.assert_array_equal(script.points_in_view(sparse, K, np.eye(4)), sparse)
    assert np.count_nonzero(moved != sparse) > 0.5 * np.count_nonzero(sparse)


def test_the_second_view_pose_is_the_true_one_or_the_pose_stages_estimate(script, monkeypatch):
    T = np.eye(4)
    T[1, 3] = 0.05
    assert script.second_view_pose(None, None, None, None, T) is T
    estimated = np.eye(4)
    estimated[2, 3] = 0.02
    answers = iter([pose_estimate.PoseEstimate(estimated, True, {"status": "ok"}),
                    pose_estimate.PoseEstimate(np.eye(4), False, {"status": "too_few_matches"})])
    monkeypatch.setattr(pose_estimate, "estimate_relative_pose", lambda *args: next(answers))
    assert script.second_view_pose(None, None, None, None, None) is estimated
    with pytest.raises(RuntimeError, match=r"refused the pair \(too_few_matches\)"):
        script.second_view_pose(None, None, None, None, None)


def test_the_control_arm_is_the_recipe_without_its_photometric_term(script):
    from jaxdc.config import apply_overrides, load_config

    recipe = load_config("synthetic")
    control = apply_overrides(recipe, script.ARMS["no_photometric"])
    assert recipe.loss.geometry_consistency and not control.loss.geometry_consistency
    assert apply_overrides(recipe, script.ARMS["stereo"]) == recipe
    assert script.arms("rpx") == {"two_frames": [], "no_photometric": script.ARMS["no_photometric"]}
    assert script.arms("motorcycle") == script.ARMS


def test_adapt_runs_the_documented_fine_tuning_commands(script, monkeypatch, tmp_path):
    from jaxdc import cli

    calls = []
    monkeypatch.setattr(cli, "main", lambda argv: calls.append(argv) or 0)
    run = script.adapt("SEQ", str(tmp_path / "run"), (24, 32), 7, script.ARMS["no_photometric"])
    assert run == str(tmp_path / "run")
    poses, train = calls
    assert poses[:4] == ["poses", "--config", "synthetic", "--data"] and "data.dataset=tum" in poses
    assert train[:5] == ["train", "--config", "synthetic", "--init", "furnished"]
    for override in ("data.root=SEQ", f"train.workdir={run}", "train.num_steps=7", "train.batch_size=2",
                     "data.height=24", "data.width=32", "loss.geometry_consistency=False", "data.adjacent_offsets=(-1,1)"):
        assert override in train
    monkeypatch.setattr(cli, "main", lambda argv: 1)
    with pytest.raises(RuntimeError, match="jaxdc poses failed on SEQ"):
        script.adapt("SEQ", str(tmp_path / "run"), (24, 32), 7, [])


def test_quick_run_writes_the_pair_and_scores_the_adapted_run(script, tmp_path, monkeypatch):
    # The fine-tuning itself (seconds of compile per run) is the shipped rooms model standing in for the adapted
    # run: what is checked here is the pair the run would adapt on, and that its result is scored and reported.
    from jaxdc.data.tum import TumDataset
    from jaxdc.pretrained import SHIPPED_MODELS

    pairs = []

    def stand_in(sequence, workdir, size, steps, overrides):
        pair = TumDataset(sequence, "train", num_sparse=10**6)  # every stored point
        pairs.append(([pair.load(i) for i in range(len(pair))], size, steps, overrides))
        return SHIPPED_MODELS["rooms"]

    monkeypatch.setattr(script, "adapt", stand_in)
    data = write_frame(tmp_path / "frame")
    out = tmp_path / "out"
    assert script.main(["--quick", "--data", str(data), "--out", str(out)]) == 0
    ((pair, size, steps, overrides),) = pairs
    assert (size, steps, overrides) == ((24, 32), 2, script.ARMS["stereo"])
    left, right = pair
    assert np.count_nonzero(left["sparse"]) == script.SPARSE_POINTS
    assert 0 < np.count_nonzero(right["sparse"]) <= script.SPARSE_POINTS  # the same points, some out of view
    assert np.all(np.isin(right["sparse"][right["sparse"] > 0], left["sparse"][left["sparse"] > 0]))
    report = json.loads((out / "real_frame_adaptation.json").read_text())
    (draw,) = report["draws"]
    methods = draw["methods"]
    assert {script.LINEAR, "Ours (shipped furnished model)", "furnished, adapted: stereo"} <= set(methods)
    assert all(np.isfinite(m["rmse"]) for m in methods.values())
    assert "| furnished, adapted: stereo |" in (out / "real_frame_adaptation.md").read_text()
    # A second run into the same --out would resume those runs instead of redoing them: refused.
    (out / "runs").mkdir()
    assert script.main(["--quick", "--data", str(data), "--out", str(out)]) == 2


def test_quick_rpx_run_moves_the_points_by_the_estimated_pose_and_writes_no_true_pose(script, tmp_path,
                                                                                      monkeypatch):
    from jaxdc.data.tum import TumDataset
    from jaxdc.pretrained import SHIPPED_MODELS

    T = np.eye(4)
    T[0, 3] = -0.05  # the next camera 5 cm to the right: points move left by f * 0.05 / z
    monkeypatch.setattr(pose_estimate, "estimate_relative_pose",
                        lambda *args: pose_estimate.PoseEstimate(T, True, {"status": "ok"}))
    sequences = []

    def stand_in(sequence, workdir, size, steps, overrides):
        pair = TumDataset(sequence, "train", num_sparse=10**6)
        sequences.append((sequence, [pair.load(i) for i in range(len(pair))], overrides))
        return SHIPPED_MODELS["rooms"]

    monkeypatch.setattr(script, "adapt", stand_in)
    out = tmp_path / "out"
    assert script.main(["--frame", "rpx", "--quick", "--data", str(write_rpx_frame(tmp_path / "frame")),
                        "--out", str(out)]) == 0
    ((sequence, (view, second), overrides),) = sequences
    assert overrides == script.arms("rpx")["two_frames"]
    assert not os.path.exists(os.path.join(sequence, "groundtruth.txt"))  # no true pose to give
    expected = script.points_in_view(view["sparse"][..., 0], view["K"], T)
    np.testing.assert_allclose(second["sparse"][..., 0], expected, atol=2e-4)  # TUM's depth steps of 0.2 mm
    assert not np.allclose(second["sparse"], view["sparse"])
    report = json.loads((out / "real_frame_adaptation.json").read_text())
    assert report["settings"]["frame"] == "rpx"
    markdown = (out / "real_frame_adaptation.md").read_text()
    assert "--frame rpx" in markdown and "| furnished, adapted: two_frames |" in markdown
