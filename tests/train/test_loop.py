"""The training loop: metrics lines, config, checkpoints, resume equivalence, load_model."""

from __future__ import annotations

import dataclasses
import json
import os
import shlex
import subprocess

import jax
import numpy as np
import pytest
from tiny_setup import tiny_config
from flax import nnx

from jaxdc.config import ConfigError, config_from_dict
from jaxdc.data.pipeline import make_train_iterator
from jaxdc.model import diagnostics
from jaxdc.train import loop
from jaxdc.train.checkpoint import load_model
from jaxdc.train.step import optimizer_and_step, step_inputs


class Killed(Exception):
    """Stands in for the process dying mid-run."""


def read_lines(workdir):
    with open(os.path.join(workdir, "metrics.jsonl")) as f:
        return [json.loads(line) for line in f]


def variables(model):
    return jax.tree.leaves(jax.device_get(nnx.state(model)))


@pytest.fixture(scope="module")
def runs(dataset_root, tmp_path_factory):
    """An uninterrupted 4-step run, and one killed after step 3 (last checkpoint: step 2) then resumed."""
    base = tmp_path_factory.mktemp("runs")
    full_dir, resumed_dir = str(base / "full"), str(base / "resumed")
    full = loop.train(tiny_config(dataset_root, full_dir))

    calls = {"n": 0}

    def dies_at_step_4(batch):
        calls["n"] += 1
        if calls["n"] == 4:
            raise Killed()
        return step_inputs(batch)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(loop, "step_inputs", dies_at_step_4)
        with pytest.raises(Killed):
            loop.train(tiny_config(dataset_root, resumed_dir))
    killed_lines = read_lines(resumed_dir)
    resumed = loop.train(tiny_config(dataset_root, resumed_dir), resume=True)
    return {"full": full, "resumed": resumed, "full_dir": full_dir, "resumed_dir": resumed_dir,
            "killed_lines": killed_lines, "root": dataset_root}


def test_resumed_run_matches_uninterrupted_run_step_for_step(runs):
    assert [r["step"] for r in runs["killed_lines"]] == [1, 2, 3]
    assert runs["resumed"]["start_step"] == 2 and runs["resumed"]["steps"] == 4
    full, resumed = read_lines(runs["full_dir"]), read_lines(runs["resumed_dir"])
    assert [r["step"] for r in resumed] == [1, 2, 3, 4]  # the killed run's line for step 3 was replaced
    for a, b in zip(full, resumed):
        for key in ("loss", "sparse_mse", "photometric", "smoothness", "grad_norm", "learning_rate"):
            assert a[key] == b[key], (a["step"], key)
    model_full, _ = load_model(runs["full_dir"])
    model_resumed, _ = load_model(runs["resumed_dir"])
    for a, b in zip(variables(model_full), variables(model_resumed)):
        np.testing.assert_array_equal(a, b)  # bitwise


def test_metrics_lines_and_config_json(runs):
    lines = read_lines(runs["full_dir"])
    assert [r["step"] for r in lines] == [1, 2, 3, 4]
    for key in ("loss", "sparse_mse", "photometric", "smoothness", "photometric_coverage", "pose_valid_fraction",
                "grad_norm", "learning_rate", "skipped", "images_per_sec", "seconds_per_step"):
        assert all(np.isfinite(r[key]) for r in lines), key
    assert all(r["pose_valid_fraction"] == 1.0 and r["skipped"] == 0.0 for r in lines)
    with open(os.path.join(runs["full_dir"], "config.json")) as f:
        assert config_from_dict(json.load(f)) == tiny_config(runs["root"], runs["full_dir"])
    assert runs["full"]["steps"] == 4 and runs["full"]["steps_per_epoch"] == 4
    assert sorted(os.listdir(os.path.join(runs["full_dir"], "checkpoints"))) == ["2", "4"]


def test_load_model_accepts_workdir_checkpoints_folder_and_step_folder(runs):
    workdir = runs["full_dir"]
    latest, config = load_model(workdir)
    assert config == tiny_config(runs["root"], workdir)
    for path in (os.path.join(workdir, "checkpoints"), os.path.join(workdir, "checkpoints", "4")):
        for a, b in zip(variables(latest), variables(load_model(path)[0])):
            np.testing.assert_array_equal(a, b)
    step_2, _ = load_model(os.path.join(workdir, "checkpoints", "2"))
    assert any(not np.array_equal(a, b) for a, b in zip(variables(latest), variables(step_2)))


def test_export_writes_the_newest_good_step_or_a_named_one_as_a_model_file(runs, tmp_path, capsys):
    from jaxdc.cli import main
    from jaxdc.train.checkpoint import split_model, state_digest
    from jaxdc.train.model_file import load_model_file

    workdir = runs["full_dir"]
    out = tmp_path / "model.npz"
    argv = ["export", "--checkpoint", workdir, "--out", str(out), "--training-command", "jaxdc train ..."]
    assert main(argv) == 0
    assert f"model file written: {out}" in capsys.readouterr().out
    model, config, provenance = load_model_file(out)
    assert config == tiny_config(runs["root"], workdir)
    assert provenance["steps"] == 4 and provenance["seed"] == 0 and provenance["checkpoint"] == workdir
    # The command as given to main (quoted so that it runs again), not the process's own argv (pytest's).
    assert provenance["command"] == shlex.join(["jaxdc", *argv]) and provenance["training_command"] == "jaxdc train ..."
    assert provenance["date"].endswith("+00:00")
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=os.path.dirname(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__)))), capture_output=True, text=True)
    assert provenance["git_commit"] == (head.stdout.strip() if head.returncode == 0 else None)
    latest, _ = load_model(workdir)
    assert state_digest(split_model(model)[1]) == state_digest(split_model(latest)[1])
    # A named step; its network differs from the newest (the control that the digests above can differ).
    step_2 = tmp_path / "step2.npz"
    assert main(["export", "--checkpoint", os.path.join(workdir, "checkpoints", "2"), "--out", str(step_2)]) == 0
    assert load_model_file(step_2)[2]["steps"] == 2
    assert state_digest(split_model(load_model_file(step_2)[0])[1]) != state_digest(split_model(latest)[1])
    # An existing file is not replaced without --overwrite; a folder or a name without .npz is an argument error.
    before = out.read_bytes()
    for argv, code, message in (([str(out)], 1, "model.npz: exists already"),
                                ([str(tmp_path)], 2, "is a folder, not a file"),
                                ([str(tmp_path / "model.pkl")], 2, "a model file is named FILE.npz")):
        with pytest.raises(SystemExit) as exit_info:
            main(["export", "--checkpoint", os.path.join(workdir, "checkpoints", "2"), "--out", *argv])
        assert exit_info.value.code == code and message in capsys.readouterr().err, argv
    assert out.read_bytes() == before
    assert main(["export", "--checkpoint", os.path.join(workdir, "checkpoints", "2"), "--out", str(out),
                 "--overwrite"]) == 0
    assert load_model_file(out)[2]["steps"] == 2


def test_a_resumed_state_shares_the_compilation_of_a_fresh_one(runs):
    """The `runs` fixture trains from a fresh state and from a restored one through the one shared step of
    these settings: one cache entry, whatever other test module ran before. A restored array that came back
    uncommitted, on another device or with another dtype would be a second entry, i.e. a recompilation
    on every resume."""
    config = tiny_config(runs["root"], runs["full_dir"])
    _, train_step = optimizer_and_step(config.train, runs["full"]["steps_per_epoch"], config.loss)
    assert runs["resumed"]["start_step"] == 2  # the resumed run did run steps, from a restored state
    assert train_step._cache_size() == 1
    # the count does see such a difference: an uncommitted and a committed argument are two entries
    probe = jax.jit(lambda x: x + 1)
    probe(np.ones(3, np.float32))
    probe(jax.device_put(np.ones(3, np.float32), jax.local_devices()[0]))
    assert probe._cache_size() == 2


def test_fresh_run_refuses_a_workdir_with_checkpoints(runs):
    with pytest.raises(ConfigError, match="--resume"):
        loop.train(tiny_config(runs["root"], runs["full_dir"]))


def test_metrics_lines_hold_the_propagation_diagnostics_of_the_logged_batch(runs):
    config = tiny_config(runs["root"], runs["full_dir"])
    last = read_lines(runs["full_dir"])[-1]
    # The last line's diagnostics: the final model on the first images of step 4's batch (batch index 3).
    batch = step_inputs(next(make_train_iterator(config, start_step=3)))
    images = config.train.diagnostics_images
    model, _ = load_model(runs["full_dir"])
    expected = diagnostics.log_record(diagnostics.diagnose(model, *(batch[k][:images] for k in ("rgb", "sparse", "K"))))
    assert len(expected) == 3 * config.model.propagation_steps
    for key, value in expected.items():
        np.testing.assert_allclose(last[key], value, rtol=1e-5, err_msg=key)
    other = step_inputs(next(make_train_iterator(config, start_step=0)))  # negative control: another batch
    wrong = diagnostics.log_record(diagnostics.diagnose(model, *(other[k][:images] for k in ("rgb", "sparse", "K"))))
    assert not np.isclose(last["prop1_change_m"], wrong["prop1_change_m"], rtol=1e-5)


def test_init_checkpoint_starts_a_fresh_run_from_a_trained_network(runs, tmp_path, capsys):
    from jaxdc.train.checkpoint import initial_model
    from jaxdc.train.state import build_model
    from tiny_setup import replace_train

    trained, _ = load_model(runs["full_dir"])
    config = replace_train(tiny_config(runs["root"], str(tmp_path / "tuned")), init_checkpoint=runs["full_dir"])
    started = initial_model(config)
    for a, b in zip(variables(started), variables(trained)):
        np.testing.assert_array_equal(a, b)
    # Control: the same config without init_checkpoint starts from the seed's initialisation, which training moved.
    fresh = variables(build_model(config))
    assert max(float(np.abs(a - b).max()) for a, b in zip(fresh, variables(trained))) > 1e-4
    # A model field that leaves the shapes alone is taken from the current config, with a note.
    remat = dataclasses.replace(config, model=dataclasses.replace(config.model, remat=True))
    initial_model(remat)
    assert "model.remat: False there, True here" in capsys.readouterr().err
    # A network of other shapes is refused, naming the field.
    wider = dataclasses.replace(config, model=dataclasses.replace(config.model, mlp_hidden=16))
    with pytest.raises(ConfigError, match="model.mlp_hidden: 8 there, 16 here"):
        initial_model(wider)
    # The loop uses it. Same seed, so the same first batch: without init_checkpoint the first loss would equal
    # the uninterrupted run's first loss bit for bit (fresh initialisation, deterministic step); from the
    # trained network it differs.
    summary = loop.train(replace_train(config, num_steps=1, checkpoint_every=1))
    first = read_lines(summary["workdir"])[0]
    assert first["step"] == 1 and first["loss"] != read_lines(runs["full_dir"])[0]["loss"]


def test_init_from_a_model_file_starts_from_its_network(runs, tmp_path):
    from jaxdc.train.checkpoint import initial_model
    from jaxdc.train.model_file import export_checkpoint
    from tiny_setup import replace_train

    path, _ = export_checkpoint(runs["full_dir"], tmp_path / "model.npz", command="test")
    config = replace_train(tiny_config(runs["root"], str(tmp_path / "tuned")), init_checkpoint=path)
    trained, _ = load_model(runs["full_dir"])
    for a, b in zip(variables(initial_model(config)), variables(trained)):
        np.testing.assert_array_equal(a, b)
    # Control: an exported step 2 is another start, so the equality above is the file's doing.
    other, _ = export_checkpoint(os.path.join(runs["full_dir"], "checkpoints", "2"), tmp_path / "2.npz", command="t")
    started = variables(initial_model(replace_train(config, init_checkpoint=other)))
    assert any(not np.array_equal(a, b) for a, b in zip(started, variables(trained)))


def test_a_checkpoint_without_checksum_loads_for_inference_with_a_note(runs, tmp_path, capsys):
    """Checkpoints written before checksums existed: eval/complete/--init read them (values checked finite),
    with a note; the checksummed copy loads silently to the same values."""
    import shutil

    copy = tmp_path / "old"
    shutil.copytree(runs["full_dir"], copy)
    steps = sorted(int(d) for d in os.listdir(copy / "checkpoints") if d.isdigit())
    shutil.rmtree(copy / "checkpoints" / str(steps[-1]) / "integrity")
    capsys.readouterr()
    old, _ = load_model(str(copy / "checkpoints" / str(steps[-1])))
    assert "has no checksum (written by an older jaxdc)" in capsys.readouterr().err
    current, _ = load_model(runs["full_dir"])
    assert "no checksum" not in capsys.readouterr().err
    for a, b in zip(variables(old), variables(current)):
        np.testing.assert_array_equal(a, b)
