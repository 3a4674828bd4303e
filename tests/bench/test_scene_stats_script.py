"""benchmarks/scene_stats.py on tiny renderings: every statistic present and sane, the contrast's controls."""

import json

import numpy as np
import pytest
from benchmark_scripts import load_benchmark_script

from jaxdc.data import synth


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("scene_stats.py")


def test_quick_run_writes_both_styles(script, tmp_path):
    assert script.main(["--quick", "--out", str(tmp_path)]) == 0
    with open(tmp_path / "stats.json") as f:
        results = json.load(f)["results"]
    assert [r["style"] for r in results] == list(synth.STYLES)
    for r in results:
        np.testing.assert_allclose(sum(r["depth_histogram"]), 1.0, rtol=1e-12)
        assert 0 <= r["edge_band_fraction"] <= 1 and r["sift_keypoints_per_frame"] >= 0
        assert 0 < r["depth_min_m"] < r["depth_max_m"] < 10
    assert results[0]["sensor_hole_fraction"] == 0 and results[1]["sensor_hole_fraction"] > 0
    markdown = (tmp_path / "stats.md").read_text()
    assert "furnished 24x32" in markdown and "photometric contrast, true depth" in markdown


def test_photometric_contrast_is_smallest_with_the_true_depth_and_pose(script):
    seq = synth.render_sequence(1, 2, 48, 64)
    T = np.linalg.inv(seq.cam_to_world[1]) @ seq.cam_to_world[0]
    wrong_depth = seq.depth[0] * 1.5
    (true_sum, count), (wrong_sum, _) = script.photometric_contrast(seq.rgb[0], seq.rgb[1],
                                                                    [seq.depth[0], wrong_depth], seq.K, T)
    true_mean, wrong_mean = true_sum / (3 * count), wrong_sum / (3 * count)
    assert count > 0.7 * 48 * 64 and true_mean < 8.0  # resampling error only, on 0-255
    assert wrong_mean > 1.5 * true_mean  # negative control: a wrong depth leaves a larger error
    shifted = T.copy()
    shifted[:3, 3] += [0.1, 0.0, 0.0]
    (moved_sum, moved_count), = script.photometric_contrast(seq.rgb[0], seq.rgb[1], [seq.depth[0]], seq.K, shifted)
    assert moved_sum / (3 * moved_count) > 1.5 * true_mean  # and so does a wrong pose


def test_timing_renders_the_demos_plan_for_both_styles(script, tmp_path, monkeypatch):
    import dataclasses

    from jaxdc.workflows import demo
    monkeypatch.setattr(demo, "FULL", dataclasses.replace(demo.FULL, scenes=1, test_scenes=0, frames=1, height=16,
                                                          width=24))
    assert script.main(["--timing", "--out", str(tmp_path)]) == 0
    with open(tmp_path / "render_time.json") as f:
        timing = json.load(f)["timing"]
    assert (timing["scenes"], timing["frames"], timing["height"], timing["width"]) == (1, 1, 16, 24)
    assert sorted(timing["seconds"]) == sorted(synth.STYLES)
    assert all(t["wall"] > 0 and t["cpu"] > 0 for t in timing["seconds"].values())
    assert "| furnished |" in (tmp_path / "render_time.md").read_text()
