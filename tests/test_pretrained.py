"""The shipped models: small checksummed files that say how they were made, each better than linear
interpolation on scenes of its style it never saw (at its training size and at one no stride divides), and
the furnished one the default of `complete` and `eval`. Nothing here knows their numbers or digests: they are
read from the files."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest
from flax import nnx

from jaxdc.cli import main
from jaxdc.config import load_config
from jaxdc.data.sparse import sample_uniform
from jaxdc.data.synth import render_dataset, render_sequence, scene_seed
from jaxdc.eval.baselines import linear_fill
from jaxdc.eval.evaluate import make_forward
from jaxdc.pretrained import DEFAULT_SHIPPED, SHIPPED_MODEL, SHIPPED_MODELS, init_path, load_shipped_model, \
    recorded_path, shipped_label
from jaxdc.train.model_file import save_model_file
from jaxdc.train.state import build_model

MAX_BYTES = 20 * 2**20
# Scenes of a dataset seed the models did not train on (they trained on seed 0's; the validation studies used
# seed 1's): 4 scenes x 2 frames, 500 uniform sparse points each (furnished: from the sensor's depth, as the
# style's datasets draw them; the error is against the true depth).
UNSEEN_SEED, SCENES, FRAMES, POINTS = 7, 4, 2, 500


@pytest.fixture(scope="module")
def shipped():
    return load_shipped_model()


def test_the_default_is_the_furnished_model():
    assert DEFAULT_SHIPPED == "furnished" and SHIPPED_MODEL == SHIPPED_MODELS["furnished"]
    assert set(SHIPPED_MODELS) == {"furnished", "rooms"}


@pytest.mark.parametrize("name", sorted(SHIPPED_MODELS))
def test_a_shipped_model_is_small_checksummed_and_says_how_it_was_made(name):
    assert os.path.getsize(SHIPPED_MODELS[name]) <= MAX_BYTES
    model, config, provenance = load_shipped_model(name)  # loading verified the file's checksum
    assert {"command", "training_command", "config", "seed", "steps", "date"} <= set(provenance)
    assert provenance["config"] == config.name == "synthetic" and provenance["steps"] > 0
    assert (f"--style {name}" in provenance["training_command"]) == (name == "furnished")  # rooms: the default style
    # Its network is configs/synthetic.py's, so `jaxdc train --init` with that config fine-tunes it.
    assert config.model == load_config("synthetic").model
    argv = [sys.executable, "-m", "jaxdc.pretrained"] + ([] if name == DEFAULT_SHIPPED else [name])
    printed = subprocess.run(argv, capture_output=True, text=True, timeout=120, env=dict(os.environ, PYTHONPATH=os.getcwd()))
    assert printed.stdout.strip() == SHIPPED_MODELS[name], printed.stderr


def test_an_unknown_shipped_name_is_one_line_naming_the_shipped_ones():
    printed = subprocess.run([sys.executable, "-m", "jaxdc.pretrained", "kitchen"], capture_output=True, text=True,
                             timeout=120, env=dict(os.environ, PYTHONPATH=os.getcwd()))
    assert printed.returncode == 1 and printed.stdout == ""
    assert printed.stderr.strip() == "python -m jaxdc.pretrained: no shipped model 'kitchen'; shipped: furnished, rooms"


def unseen_images(style: str, height: int, width: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """(rgb, sparse, K, gt) of every frame of the unseen scenes of `style` at this size."""
    images = []
    for scene in range(SCENES):
        sequence = render_sequence(scene_seed(UNSEEN_SEED, scene), FRAMES, height, width, style=style)
        rng = np.random.default_rng(scene)
        for k in range(FRAMES):
            measured = sequence.depth[k] if sequence.sensor_depth is None else sequence.sensor_depth[k]
            images.append((sequence.rgb[k], sample_uniform(measured, POINTS, rng), sequence.K.astype(np.float32),
                           sequence.depth[k]))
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


@pytest.mark.parametrize("name", sorted(SHIPPED_MODELS))
@pytest.mark.parametrize("height, width", [(96, 128), (97, 131)], ids=["training size", "no stride divides"])
def test_a_shipped_model_beats_linear_interpolation_on_scenes_of_its_style_it_never_saw(name, height, width):
    model, config, _ = load_shipped_model(name)
    images = unseen_images(name, height, width)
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
    assert [n["label"] for n in record["networks"]] == [shipped_label("furnished")]
    # Recorded by its place in the package, not by this machine's install path.
    assert record["networks"][0]["checkpoint"] == "jaxdc/pretrained/furnished.npz"
    assert {e["method"] for e in record["results"] if e["kind"] == "network"} == {shipped_label("furnished")}


def test_results_record_a_shipped_model_by_its_place_in_the_package_and_other_paths_as_given(tmp_path):
    for name, path in SHIPPED_MODELS.items():
        assert recorded_path(path) == f"jaxdc/pretrained/{name}.npz"
    # Control: a copy of a shipped file elsewhere is a user's file, recorded as given.
    copy = tmp_path / "rooms.npz"
    copy.write_bytes(open(SHIPPED_MODELS["rooms"], "rb").read())
    assert recorded_path(copy) == str(copy) and recorded_path("runs/mine") == "runs/mine"


def test_init_records_a_shipped_model_by_its_place_in_the_package_and_starts_from_it_in_any_directory(
        tmp_path, monkeypatch):
    from jaxdc.train.checkpoint import initial_model

    recorded = {name: init_path(name) for name in SHIPPED_MODELS}
    assert recorded == {name: f"jaxdc/pretrained/{name}.npz" for name in SHIPPED_MODELS}
    assert init_path(SHIPPED_MODELS["rooms"]) == recorded["rooms"]
    monkeypatch.chdir(tmp_path)  # where no jaxdc/pretrained/ exists: the record still means the package's file
    config = load_config("synthetic")
    shipped_rooms = load_shipped_model("rooms")[0]
    for name in SHIPPED_MODELS:
        started = initial_model(dataclasses.replace(config, train=dataclasses.replace(
            config.train, init_checkpoint=recorded[name])))
        same = [np.array_equal(a, b) for a, b in zip(jax.tree.leaves(nnx.state(started, nnx.Param)),
                                                     jax.tree.leaves(nnx.state(shipped_rooms, nnx.Param)))]
        assert all(same) == (name == "rooms")  # control: the furnished start differs from the rooms model
    # Any other path is made absolute (found again by --resume from elsewhere), and an existing folder named like a
    # shipped model is the user's, not the shipped one.
    (tmp_path / "furnished").mkdir()
    assert init_path("furnished") == str(tmp_path / "furnished") and init_path("runs/a") == str(tmp_path / "runs/a")


def test_train_init_by_name_sets_the_recorded_shipped_path(monkeypatch):
    import jaxdc.train.loop as loop

    seen = []
    monkeypatch.setattr(loop, "train", lambda config, **_: seen.append(config.train.init_checkpoint))
    assert main(["train", "--config", "synthetic", "--init", "furnished"]) == 0
    assert seen == ["jaxdc/pretrained/furnished.npz"]
