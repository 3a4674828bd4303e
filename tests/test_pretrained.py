"""The shipped model: a small checksummed file that says how it was made, better than linear interpolation on
rooms it never saw (at its training size and at one no stride divides), and the default of `complete` and
`eval`. Nothing here knows its numbers or digest: they are read from the file."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxdc.cli import main
from jaxdc.config import load_config
from jaxdc.data.sparse import sample_uniform
from jaxdc.data.synth import render_dataset, render_sequence, scene_seed
from jaxdc.eval.baselines import linear_fill
from jaxdc.eval.evaluate import make_forward
from jaxdc.pretrained import SHIPPED_LABEL, SHIPPED_MODEL, load_shipped_model
from jaxdc.train.model_file import save_model_file
from jaxdc.train.state import build_model

MAX_BYTES = 20 * 2**20
# Rooms of a dataset seed the model did not train on (it trained on seed 0's; the validation study used
# seed 1's): 3 rooms x 2 frames, 500 uniform sparse points each.
UNSEEN_SEED, ROOMS, FRAMES, POINTS = 7, 3, 2, 500


@pytest.fixture(scope="module")
def shipped():
    return load_shipped_model()


def test_the_shipped_model_is_small_checksummed_and_says_how_it_was_made(shipped):
    assert os.path.getsize(SHIPPED_MODEL) <= MAX_BYTES
    model, config, provenance = shipped  # loading verified the file's checksum
    assert {"command", "training_command", "config", "seed", "steps", "date"} <= set(provenance)
    assert provenance["config"] == config.name == "synthetic" and provenance["steps"] > 0
    # Its network is configs/synthetic.py's, so `jaxdc train --init` with that config fine-tunes it.
    assert config.model == load_config("synthetic").model
    printed = subprocess.run([sys.executable, "-m", "jaxdc.pretrained"], capture_output=True, text=True, timeout=120,
                             env=dict(os.environ, PYTHONPATH=os.getcwd()))
    assert printed.stdout.strip() == SHIPPED_MODEL, printed.stderr


def unseen_images(height: int, width: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """(rgb, sparse, K, gt) of every frame of the unseen rooms at this size."""
    images = []
    for room in range(ROOMS):
        sequence = render_sequence(scene_seed(UNSEEN_SEED, room), FRAMES, height, width)
        rng = np.random.default_rng(room)
        for k in range(FRAMES):
            gt = sequence.depth[k]
            images.append((sequence.rgb[k], sample_uniform(gt, POINTS, rng), sequence.K.astype(np.float32), gt))
    return images


def mean_errors(fill, images) -> tuple[float, float]:
    """(MAE, RMSE) in metres, each the mean over images, of fill(rgb, sparse, K) -> (H,W) against the truth."""
    maes, rmses = [], []
    for rgb, sparse, K, gt in images:
        error = (fill(rgb, sparse, K) - gt)[gt > 0]
        maes.append(np.abs(error).mean())
        rmses.append(np.sqrt(np.mean(error ** 2)))
    return float(np.mean(maes)), float(np.mean(rmses))


def network_fill(model):
    forward = make_forward(model)
    return lambda rgb, sparse, K: forward(rgb[None], sparse[None, ..., None], K[None])[1][0, ..., 0]


def beats(errors, baseline) -> bool:
    return errors[0] < baseline[0] and errors[1] < baseline[1]


@pytest.mark.parametrize("height, width", [(96, 128), (97, 131)], ids=["training size", "no stride divides"])
def test_the_shipped_model_beats_linear_interpolation_on_rooms_it_never_saw(shipped, height, width):
    model, config, _ = shipped
    images = unseen_images(height, width)
    linear = mean_errors(lambda rgb, sparse, K: linear_fill(sparse), images)
    ours = mean_errors(network_fill(model), images)
    assert beats(ours, linear), (ours, linear)
    # Negative control: the same network freshly initialised (its D0 starts at the scaffold) fails the test.
    fresh = mean_errors(network_fill(build_model(config)), images)
    assert not beats(fresh, linear), (fresh, linear)
    if (height, width) == (96, 128):
        return
    # At a size the encoder's stride does not divide, the network pads and crops back: a prediction two
    # pixels off (what a wrong crop gives) fails, so the pass above is a correctly aligned one.
    shifted = mean_errors(lambda *args: np.roll(network_fill(model)(*args), 2, axis=(0, 1)), images)
    assert not beats(shifted, linear), (shifted, linear)


def test_complete_without_checkpoint_uses_the_shipped_model_and_says_so(tmp_path, capsys, shipped, user_image):
    rgb, sparse, K = user_image
    inputs = ["complete", "--rgb", rgb, "--sparse", sparse, "--K", K]
    assert main(inputs + ["--out", str(tmp_path / "default")]) == 0
    assert f"no --checkpoint given: using the shipped model {SHIPPED_MODEL}" in capsys.readouterr().err
    assert main(inputs + ["--checkpoint", SHIPPED_MODEL, "--out", str(tmp_path / "named")]) == 0
    default = (tmp_path / "default" / "depth.png").read_bytes()
    assert default == (tmp_path / "named" / "depth.png").read_bytes()
    # Control: another model file gives another depth map, so the equality above identifies the shipped model.
    _, config, _ = shipped
    other = save_model_file(tmp_path / "fresh.npz", build_model(config), config, {"command": "test"})
    assert main(inputs + ["--checkpoint", other, "--out", str(tmp_path / "other")]) == 0
    assert (tmp_path / "other" / "depth.png").read_bytes() != default


def test_eval_without_checkpoint_evaluates_the_shipped_model(tmp_path, capsys):
    root = render_dataset(tmp_path / "data", scenes=2, frames=2, height=40, width=48, seed=UNSEEN_SEED, test_scenes=1)
    assert main(["eval", "--data", str(root), "--out", str(tmp_path / "eval")]) == 0
    assert "using the shipped model" in capsys.readouterr().err
    record = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert [n["label"] for n in record["networks"]] == [SHIPPED_LABEL]
    assert record["networks"][0]["checkpoint"] == SHIPPED_MODEL
    assert {e["method"] for e in record["results"] if e["kind"] == "network"} == {SHIPPED_LABEL}
