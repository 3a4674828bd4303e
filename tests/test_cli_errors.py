"""The command's promise: one line on stderr and a stated exit code, never a traceback, and no work
before a bad output path is found."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from jaxdc.cli import main
from jaxdc.errors import Interrupted, TrainingDiverged

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def exit_code_and_err(argv, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return exit_.value.code, err


@pytest.mark.parametrize("raised, code, text", [
    (Interrupted(signal.SIGINT, "training stopped at step 3"), 130, "interrupted by SIGINT: training stopped"),
    (Interrupted(signal.SIGTERM, "training stopped at step 3"), 143, "interrupted by SIGTERM"),
    (TrainingDiverged("5 consecutive steps"), 1, "stopped: 5 consecutive steps"),
    (KeyboardInterrupt(), 130, "interrupted (Ctrl-C)"),
])
def test_stops_map_to_exit_codes(monkeypatch, capsys, raised, code, text):
    import jaxdc.train.loop

    def stopped(*args, **kwargs):
        raise raised

    monkeypatch.setattr(jaxdc.train.loop, "train", stopped)
    exit_code, err = exit_code_and_err(["train"], capsys)
    assert exit_code == code and err.startswith(f"jaxdc train: {text}")


@pytest.mark.parametrize("override, named", [
    ("data.adjacent_offsets=(1.5, 2)", "expected elements of type int, got float 1.5"),
    ("train.learning_rate=-0.001", "train.learning_rate=-0.001: must be a finite number > 0"),
    ("loss.sparse_holdout=1.0", "loss.sparse_holdout=1.0: must lie in [0, 1)"),
])
def test_bad_config_values_exit_2_naming_the_field(capsys, override, named):
    code, err = exit_code_and_err(["train", "--set", override], capsys)
    assert code == 2 and named in err


@pytest.mark.parametrize("argv", [
    ["synth", "--out", "{file}", "--scenes", "1", "--frames", "1"],
    ["eval", "--checkpoint", "nowhere", "--data", "nowhere", "--out", "{file}"],
    ["reach", "--checkpoint", "nowhere", "--data", "nowhere", "--out", "{file}"],
    ["ablate", "--out", "{file}"],
])
def test_an_output_folder_that_is_a_file_is_refused_before_any_work(tmp_path, capsys, argv):
    target = tmp_path / "taken"
    target.write_text("a user's file\n")
    code, err = exit_code_and_err([a.replace("{file}", str(target)) for a in argv], capsys)
    assert code == 2 and f"--out {target}: is a file, not a folder" in err
    assert target.read_text() == "a user's file\n"


@pytest.mark.parametrize("earlier", ["results.json", "tables.md"])
def test_eval_refuses_to_replace_an_earlier_evaluation_before_any_work(tmp_path, capsys, earlier):
    out = tmp_path / "eval"
    out.mkdir()
    (out / earlier).write_text("an earlier evaluation\n")
    argv = ["eval", "--checkpoint", str(tmp_path / "nowhere"), "--data", str(tmp_path), "--out", str(out)]
    code, err = exit_code_and_err(argv, capsys)
    assert code == 1 and f"{out / earlier}: exists already: choose another --out, or pass --overwrite" in err, err
    assert (out / earlier).read_text() == "an earlier evaluation\n"
    # Control: with --overwrite the guard lets the command go on, to the missing checkpoint.
    code, err = exit_code_and_err(argv + ["--overwrite"], capsys)
    assert code == 1 and "exists already" not in err and "nowhere" in err, err


def test_complete_checks_its_output_folder_before_the_network_runs(tmp_path, capsys, monkeypatch):
    import cv2

    import jaxdc.train.checkpoint

    def network_loaded(*args):
        raise AssertionError("the network was loaded before --out was checked")

    monkeypatch.setattr(jaxdc.train.checkpoint, "load_model", network_loaded)
    cv2.imwrite(str(tmp_path / "rgb.png"), np.zeros((8, 8, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "sparse.png"), np.full((8, 8), 512, np.uint16))
    np.savetxt(tmp_path / "K.txt", [[8, 0, 4], [0, 8, 4], [0, 0, 1]])
    (tmp_path / "out").write_text("")
    code, err = exit_code_and_err(["complete", "--rgb", str(tmp_path / "rgb.png"), "--sparse",
                                   str(tmp_path / "sparse.png"), "--K", str(tmp_path / "K.txt"),
                                   "--checkpoint", str(tmp_path), "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and "is a file, not a folder" in err


def test_poses_out_naming_a_folder_is_refused(tmp_path, capsys):
    code, err = exit_code_and_err(["poses", "--data", str(tmp_path), "--out", str(tmp_path)], capsys)
    assert code == 2 and "is a folder, not a file" in err


def test_a_closed_pipe_ends_quietly(tmp_path):
    from jaxdc.poses.table import DatasetId, PoseTable

    path = PoseTable.from_rows(DatasetId.of(tmp_path, "train", ["s/0", "s/1"]), {"source": "dataset"}, (),
                               [("s/0", "s/1", np.eye(4), True, {"status": "ok"})]).save(tmp_path / "t.npz")
    # `true` exits at once without reading: every write of the command meets a closed pipe
    command = f"{sys.executable} -m jaxdc.cli poses --data {tmp_path} --out {path} --summary | true"
    result = subprocess.run(["bash", "-o", "pipefail", "-c", command], capture_output=True, text=True,
                            env=dict(os.environ, PYTHONPATH=REPO))
    assert result.stderr == "" and result.returncode == 141
    ok = subprocess.run([sys.executable, "-m", "jaxdc.cli", "poses", "--data", str(tmp_path), "--out", path,
                         "--summary"], capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=REPO))
    assert ok.returncode == 0 and "pairs 1, valid 1" in ok.stdout  # negative control: the same command, read
