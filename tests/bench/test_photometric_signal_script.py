"""benchmarks/photometric_signal.py on one tiny scene, with a stand-in network whose outputs are known."""

import numpy as np
import pytest
from benchmark_scripts import load_benchmark_script

from jaxdc.data import synth


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("photometric_signal.py")


def test_per_pixel_minimum_and_mean_of_the_frames(script):
    errors = np.array([[[1.0, 4.0]], [[3.0, 2.0]]])  # (J=2, H=1, W=2)
    np.testing.assert_array_equal(script.reduce_frames(errors, "min"), [[1.0, 2.0]])
    np.testing.assert_array_equal(script.reduce_frames(errors, "mean"), [[2.0, 3.0]])


def test_signal_is_zero_for_the_truth_and_positive_for_a_wrong_depth(script):
    """Stand-in network: D0 is the true depth itself (signal exactly 0), final the true depth x 2 (a negative
    control: the loss must charge it more, under both reductions, in the edge band and off it)."""
    def forward(rgb, sparse, K):
        truth = truths[forward.calls % len(truths)][None, ..., None]
        forward.calls += 1
        return truth, truth * 2.0

    forward.calls = 0
    seq = synth.render_sequence(synth.scene_seed(script.SEED, 0), script.FRAMES, 48, 64, style="furnished")
    truths = [seq.depth[i] for i in range(2, script.FRAMES - 2)]
    result = script.signal_statistics(1, 48, 64, forward)
    assert forward.calls == len(truths)
    assert all(count > 100 for by_region in result["pixels"].values() for count in by_region.values())
    for kind in script.ERRORS:
        for how in script.REDUCTIONS:
            table = result["error"][kind][how]
            for region in ("edge", "rest"):
                np.testing.assert_allclose(table["D0"][region], table["true"][region], rtol=1e-6)
                # measured at 48x64: 1.37x for the L1 in the edge band under the minimum (the least), 2.7x off it
                assert table["final"][region] > 1.2 * table["true"][region], (kind, how, region)
        # the minimum of two errors is never above their mean
        assert all(result["error"][kind]["min"][name][region] <= result["error"][kind]["mean"][name][region]
                   for name in script.DEPTHS for region in ("edge", "rest"))
    markdown = script.signal_markdown(result)
    assert "| L1 | min | final |" in markdown and "| SSIM | mean | linear |" in markdown
