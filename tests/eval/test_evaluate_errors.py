"""Evaluation refuses what it cannot score, with one error naming the file or value, before the work."""

from __future__ import annotations

import glob
import os

import cv2
import numpy as np
import pytest

from jaxdc.config import Config, apply_overrides
from jaxdc.data.synth import render_dataset
from jaxdc.errors import ConfigError, InputDataError
from jaxdc.eval.evaluate import Network, evaluate_networks


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """One training and one test scene of 2 frames at 24x32."""
    return render_dataset(tmp_path_factory.mktemp("synth"), scenes=2, frames=2, height=24, width=32, seed=0,
                          test_scenes=1)


def config(*overrides):
    """The default config without the propagation diagnostics (they need a real model)."""
    return apply_overrides(Config(), ["eval.diagnostics=False", *overrides])


class CountingNetwork(Network):
    """A Network whose forward pass only counts its calls (returns the sparse map as the depth)."""

    def __init__(self, config):
        super().__init__("Ours", config, model=None)
        self.calls = 0

    @property
    def forward(self):
        def run(rgb, sparse, K):
            self.calls += 1
            return np.maximum(sparse, 1.0), np.maximum(sparse, 1.0)
        return run


def test_a_missing_sparsity_fails_before_any_is_evaluated(root):
    network = CountingNetwork(config())
    with pytest.raises(InputDataError, match="test_sparse_depth_uniform_300.txt: list file not found"):
        evaluate_networks([network], root, sparsity=(200, 300))
    assert network.calls == 0  # 200 was not evaluated first
    # negative control: the sparsities that exist are evaluated
    record = evaluate_networks([network], root, sparsity=(200, 500))
    assert network.calls == 4 and {e["sparsity"] for e in record["results"]} == {200, 500}


def test_an_eval_crop_larger_than_the_images_names_the_value_and_the_image(root):
    too_tall = config("data.eval_height=48", "data.eval_width=32")
    with pytest.raises(ConfigError, match=r"data.eval_height x data.eval_width = 48x32: larger than the 24x32 test "
                                          r"image .*image/000000.png"):
        evaluate_networks([CountingNetwork(too_tall)], root)
    fits = config("data.eval_height=24", "data.eval_width=32")  # negative control
    evaluate_networks([CountingNetwork(fits)], root)


def test_a_test_image_without_sparse_points_is_named(root, tmp_path):
    import shutil

    copy = str(tmp_path / "synth")
    shutil.copytree(root, copy)
    emptied = sorted(glob.glob(os.path.join(copy, "data", "scene_001", "sparse_depth", "*.png")))[1]
    cv2.imwrite(emptied, np.zeros((24, 32), np.uint16))
    with pytest.raises(InputDataError, match=r"scene_001/image/000001.png: test frame 'scene_001/000001' has no "
                                             "sparse depth point"):
        evaluate_networks([CountingNetwork(config())], copy)
