"""The single-file model format: a bitwise round trip, and a refused file for every way one can be bad."""

from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np
import pytest
from flax import nnx
from tiny_setup import synthetic_batch, tiny_config

from jaxdc.errors import InputDataError
from jaxdc.eval.evaluate import make_forward
from jaxdc.train.checkpoint import load_model, state_digest, split_model
from jaxdc.train.model_file import META_KEY, load_model_file, save_model_file
from jaxdc.train.state import build_model

PROVENANCE = {"command": "test", "config": "tiny", "seed": 0, "steps": 0}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """(path, model, config) of a tiny network whose variables are all non-trivial (a fresh one has a
    zero depth head), saved to a model file."""
    config = tiny_config("unused", "unused")
    model = build_model(config)
    rng = np.random.default_rng(0)
    nnx.update(model, jax.tree.map(lambda x: x + 0.01 * rng.standard_normal(x.shape).astype(np.float32),
                                   nnx.state(model, nnx.Param)))
    path = tmp_path_factory.mktemp("model") / "tiny.npz"
    save_model_file(path, model, config, PROVENANCE)
    return path, model, config


def predictions(model):
    batch = synthetic_batch()
    return make_forward(model)(batch["rgb"], batch["sparse"], batch["K"])


def test_a_loaded_model_predicts_bitwise_what_the_saved_one_did(saved):
    path, model, config = saved
    loaded, loaded_config, provenance = load_model_file(path)
    assert loaded_config == config and provenance == PROVENANCE
    assert state_digest(split_model(loaded)[1]) == state_digest(split_model(model)[1])
    for got, want in zip(predictions(loaded), predictions(model)):
        np.testing.assert_array_equal(got, want)
    # `load_model`, behind every --checkpoint, takes the file too.
    via_load_model, _ = load_model(str(path))
    np.testing.assert_array_equal(predictions(via_load_model)[1], predictions(model)[1])
    with pytest.raises(InputDataError, match="gone.npz: model file not found"):
        load_model(str(path.parent / "gone.npz"))
    # Control: another network's predictions differ, so bitwise equality above is not vacuous.
    other = build_model(dataclasses.replace(config, seed=1))
    assert np.abs(predictions(other)[1] - predictions(model)[1]).max() > 1e-3


def test_an_existing_file_is_not_overwritten_without_asking(saved, tmp_path):
    path, model, config = saved
    target = tmp_path / "mine.npz"
    target.write_bytes(b"mine")
    with pytest.raises(InputDataError, match="mine.npz: exists already"):
        save_model_file(target, model, config, PROVENANCE)
    assert target.read_bytes() == b"mine"
    save_model_file(target, model, config, PROVENANCE, overwrite=True)
    assert load_model_file(target)[2] == PROVENANCE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.npz"]  # no partial file left beside it


def test_missing_folders_are_made_and_an_unwritable_place_is_a_clear_error(saved, tmp_path):
    path, model, config = saved
    nested = tmp_path / "new" / "models" / "mine.npz"
    save_model_file(nested, model, config, PROVENANCE)
    assert load_model_file(nested)[2] == PROVENANCE
    (tmp_path / "afile").write_bytes(b"mine")
    with pytest.raises(InputDataError, match=r"afile/mine.npz: could not be written \(.*afile\)"):
        save_model_file(tmp_path / "afile" / "mine.npz", model, config, PROVENANCE)
    assert (tmp_path / "afile").read_bytes() == b"mine"


def test_a_non_finite_model_is_not_written(saved, tmp_path):
    _, model, config = saved
    broken = build_model(config)
    nnx.update(broken, jax.tree.map(lambda x: x.at[0].set(np.nan), nnx.state(broken, nnx.Param)))
    with pytest.raises(InputDataError, match="non-finite values"):
        save_model_file(tmp_path / "nan.npz", broken, config, PROVENANCE)
    assert not (tmp_path / "nan.npz").exists()


def _rewritten(source, target, change):
    """A copy of the model file `source` at `target` with `change(arrays)` applied (the zip itself intact)."""
    with np.load(source) as npz:
        arrays = {name: npz[name] for name in npz.files}
    change(arrays)
    with open(target, "wb") as f:
        np.savez(f, **arrays)
    return target


def _edit_meta(**fields):
    def change(arrays):
        meta = json.loads(str(arrays[META_KEY]))
        meta.update(fields)
        arrays[META_KEY] = np.array(json.dumps(meta))
    return change


def _perturb_one_value(arrays):
    name = next(n for n in sorted(arrays) if n.startswith("params/"))
    arrays[name] = arrays[name].copy()
    arrays[name].flat[0] = np.nextafter(arrays[name].flat[0], np.float32(1))  # one bit of one value


@pytest.mark.parametrize("damage, message", [
    ("flip", "truncated or corrupted"),
    ("truncate", "truncated or corrupted"),
    ("not_npz", "truncated or corrupted"),
    ("value_changed", "do not match the checksum"),
    ("no_meta", f"no {META_KEY} entry"),
    ("version", "format version 99; this jaxdc reads version 1"),
    ("variable_missing", "missing: params/"),
    ("other_network", "variable params/"),
])
def test_a_damaged_or_foreign_file_is_refused_in_one_line_naming_it(saved, tmp_path, damage, message):
    path, _, _ = saved
    data = path.read_bytes()
    bad = tmp_path / "bad.npz"
    if damage == "flip":  # a byte inside the arrays: the zip's CRC catches it
        bad.write_bytes(data[:len(data) // 2] + bytes([data[len(data) // 2] ^ 0xFF]) + data[len(data) // 2 + 1:])
    elif damage == "truncate":
        bad.write_bytes(data[:len(data) // 3])
    elif damage == "not_npz":
        bad.write_text("x,y\n1,2\n")
    elif damage == "value_changed":  # a valid zip whose arrays are not those the digest was taken of
        _rewritten(path, bad, _perturb_one_value)
    elif damage == "no_meta":
        _rewritten(path, bad, lambda arrays: arrays.pop(META_KEY))
    elif damage == "version":
        _rewritten(path, bad, _edit_meta(version=99))
    elif damage == "variable_missing":
        _rewritten(path, bad, lambda arrays: arrays.pop(min(n for n in arrays if n.startswith("params/"))))
    elif damage == "other_network":  # a config whose network has other shapes than the arrays
        config = json.loads(str(np.load(path)[META_KEY]))["config"]
        config["model"]["mlp_hidden"] = 16
        _rewritten(path, bad, _edit_meta(config=config))
    with pytest.raises(InputDataError) as error:
        load_model_file(bad)
    text = str(error.value)
    assert text.startswith(f"{bad}: ") and message in text and "\n" not in text, text


def test_the_checksum_check_is_what_refuses_a_changed_value(saved, tmp_path):
    # Control for "value_changed": the same rewrite without a change loads, so the refusal above is the digest's.
    path, model, _ = saved
    same = _rewritten(path, tmp_path / "same.npz", lambda arrays: None)
    np.testing.assert_array_equal(predictions(load_model_file(same)[0])[1], predictions(model)[1])
