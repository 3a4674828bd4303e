"""benchmarks/objective_ranking.py on one small scene, with a stand-in network whose outputs are known."""

import numpy as np
import pytest
from benchmark_scripts import load_benchmark_script

from jaxdc.config import load_config
from jaxdc.data import synth


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("objective_ranking.py")


def test_blur_ramps_a_step_and_keeps_a_plane(script):
    plane = np.full((16, 16), 3.0, np.float32)
    np.testing.assert_allclose(script.blurred(plane, 2.0), plane, rtol=1e-6)
    step = np.where(np.arange(16)[None, :] < 8, 1.0, 5.0).astype(np.float32).repeat(16, axis=0)
    row = script.blurred(step, 1.0)[8]
    assert 1.0 < row[7] < 3.0 < row[8] < 5.0  # the two pixels beside the edge move towards each other
    np.testing.assert_allclose(row[[0, 15]], [1.0, 5.0], atol=1e-3)  # far from it nothing changes


@pytest.fixture(scope="module")
def ranking(script):
    """One scene at 48x64, three variants; stand-in network: D0 is the truth, final twice the truth."""
    def forward(rgb, sparse, K):
        truth = truths[forward.calls % len(truths)][None, ..., None]
        forward.calls += 1
        return truth, truth * 2.0

    forward.calls = 0
    seq = synth.render_sequence(synth.scene_seed(script.SEED, 0), 8, 48, 64, style="furnished")
    truths = [seq.depth[i] for i in range(2, 6)]
    variants = {name: script.VARIANTS[name] for name in ("recipe", "no_photometric", "intensity255")}
    result = script.ranking_statistics(1, 48, 64, forward, load_config("synthetic").loss, variants)
    assert forward.calls == len(truths) == result["frames"]
    return result


def test_the_truth_scores_zero_and_a_doubled_depth_scores_above_it(ranking):
    for variant, entry in ranking["variants"].items():
        d0, final = entry["depths"]["D0"], entry["depths"]["final"]
        assert d0["delta_loss"] == 0.0 and d0["below_truth"] == 0.0, variant
        # control: twice the true depth misses every sparse point by its depth (measured delta 15.3-15.9 m^2 here)
        assert final["delta_loss"] > 1.0 and final["below_truth"] == 0.0, variant
        assert entry["truth"]["loss"] > 0


def test_the_weighted_terms_add_up_to_the_delta(script, ranking):
    """The report's split of each delta into weight x term difference is exact (float32 sums: rtol 1e-4). A wrong
    weight fails it: intensity255's photometric difference is ~0.37 here, so weighing it 25.5 (its scale folded into
    gamma_1) instead of 0.1 would be off by ~9, far past the tolerance."""
    for variant, entry in ranking["variants"].items():
        weights = entry["weights"]
        for name, depth in entry["depths"].items():
            total = sum(weights[key] * depth["delta_terms"][key] for key in script.TERMS)
            np.testing.assert_allclose(total, depth["delta_loss"], rtol=1e-4, atol=1e-7, err_msg=f"{variant} {name}")
    assert ranking["variants"]["no_photometric"]["weights"]["photometric"] == 0.0
    assert ranking["variants"]["intensity255"]["weights"]["photometric"] == 0.1


def test_markdown_names_every_variant_and_depth(script, ranking):
    markdown = script.ranking_markdown(ranking)
    for variant in ranking["variants"]:
        assert f"| {variant} |" in markdown
    for name in script.depth_names()[1:]:
        assert f"| {name} |" in markdown
