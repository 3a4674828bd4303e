"""Fixtures of the train tests: a rendered dataset with its pose table (helpers in tiny_setup.py)."""

from __future__ import annotations

import pytest

from jaxdc.data.synth import render_dataset
from jaxdc.poses.stage import run_pose_command
from tiny_setup import tiny_config


@pytest.fixture(scope="session")
def dataset_root(tmp_path_factory) -> str:
    """One 8-frame training scene (and one test scene) at 40x40, with the renderer's exact poses."""
    root = render_dataset(tmp_path_factory.mktemp("synthetic"), scenes=2, frames=8, height=40, width=40, seed=0,
                          test_scenes=1)
    config = tiny_config(root, "unused")
    run_pose_command(config, data=root, split="train", out=None, workers=1, source="dataset", summary_only=False)
    return root
