"""SIGINT / SIGTERM in the pose stage: the pairs done are saved, the command stops with 130 / 143, and a
rerun completes the same table."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from jaxdc.config import load_config
from jaxdc.data.synth import render_dataset
from jaxdc.errors import Interrupted
from jaxdc.poses import stage
from jaxdc.poses.table import PoseTable


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stop_signal_saves_the_pairs_done_and_a_rerun_finishes_the_table(tmp_path, monkeypatch, signum, code):
    root = render_dataset(tmp_path / "synth", scenes=1, frames=4, height=24, width=32, seed=0, test_scenes=0)
    config = load_config("synthetic", ["data.adjacent_offsets=(-1, 1)"])
    out = str(tmp_path / "poses.npz")

    def run():
        return stage.run_pose_command(config, data=root, split="train", out=out, workers=1, source="dataset",
                                      summary_only=False)

    solve = stage.PairSolver.solve
    # What the handlers were before (SIG_IGN, not Python's default, under `nohup cmd &`): they must be put back.
    handlers = [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)]
    calls = {"n": 0}

    def signal_on_second_frame(self, i, js):
        calls["n"] += 1
        if calls["n"] == 2:
            os.kill(os.getpid(), signum)
        return solve(self, i, js)

    with monkeypatch.context() as patch:
        patch.setattr(stage.PairSolver, "solve", signal_on_second_frame)
        with pytest.raises(Interrupted, match="the 3 of 6 pairs done are saved") as stopped:
            run()
    assert stopped.value.exit_code == code
    assert len(PoseTable.load(out)) == 3  # frame 0's pair and frame 1's two
    assert [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)] == handlers  # handlers restored
    assert run() == 0
    resumed = PoseTable.load(out)
    full = str(tmp_path / "full.npz")
    stage.run_pose_command(config, data=root, split="train", out=full, workers=1, source="dataset",
                           summary_only=False)
    np.testing.assert_array_equal(resumed.T, PoseTable.load(full).T)
    assert len(resumed) == 6
