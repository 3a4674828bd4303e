"""Nothing lost, nothing silently wrong in training: the workdir lock (two real processes), damaged
checkpoints, resume with another config, Ctrl-C / kill, a run gone non-finite, data without sparse points."""

from __future__ import annotations

import glob
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from tiny_setup import replace_train, tiny_config

from jaxdc.errors import ConfigError, InputDataError, Interrupted, TrainingDiverged
from jaxdc.train import loop
from jaxdc.train.checkpoint import DAMAGED, load_model, non_finite_leaves
from jaxdc.train.step import step_inputs
from jaxdc.train.workdir_lock import WorkdirLock

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def strict_json_lines(path):
    """metrics.jsonl parsed as strict JSON: a bare NaN / Infinity token fails."""
    def refuse(token):
        raise ValueError(f"not JSON: {token}")
    with open(path) as f:
        return [json.loads(line, parse_constant=refuse) for line in f]


@pytest.fixture(scope="module")
def finished_run(dataset_root, tmp_path_factory):
    """A 4-step run with checkpoints at steps 2 and 4; tests copy it before changing anything."""
    workdir = str(tmp_path_factory.mktemp("reliability") / "run")
    loop.train(tiny_config(dataset_root, workdir))
    return workdir


def copy_run(finished_run, tmp_path):
    workdir = str(tmp_path / "run")
    shutil.copytree(finished_run, workdir)
    return workdir


# --- the workdir lock ------------------------------------------------------------------------------------

def start_lock_holder(workdir):
    """A second real process holding the workdir lock until its stdin closes."""
    code = textwrap.dedent(f"""
        import sys
        from jaxdc.train.workdir_lock import WorkdirLock
        with WorkdirLock({workdir!r}):
            print("locked", flush=True)
            sys.stdin.read()
    """)
    holder = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONPATH=REPO))
    assert holder.stdout.readline().strip() == "locked", holder.stderr.read()
    return holder


def test_a_second_run_into_a_workdir_in_use_is_refused_naming_the_holder(finished_run, dataset_root, tmp_path):
    workdir = copy_run(finished_run, tmp_path)
    before = {name: open(os.path.join(workdir, name)).read() for name in ("config.json", "metrics.jsonl")}
    holder = start_lock_holder(workdir)
    try:
        for resume in (False, True):
            with pytest.raises(ConfigError, match=f"in use by another run \\(process {holder.pid} on host"):
                loop.train(tiny_config(dataset_root, workdir), resume=resume)
    finally:
        holder.stdin.close()
        holder.wait(timeout=60)
    after = {name: open(os.path.join(workdir, name)).read() for name in before}
    assert after == before  # nothing of the first run was touched
    # negative control: once the holder has released the lock, the same resume goes through
    assert loop.train(tiny_config(dataset_root, workdir), resume=True)["steps"] == 4


def test_a_stale_lock_of_a_killed_process_is_taken_over(tmp_path, capsys):
    workdir = str(tmp_path / "run")
    holder = start_lock_holder(workdir)
    holder.kill()  # SIGKILL: no chance to release anything
    holder.wait(timeout=60)
    with WorkdirLock(workdir):
        pass
    assert f"taking over the lock of a run that ended without releasing it (process {holder.pid}" \
        in capsys.readouterr().err
    with WorkdirLock(workdir):  # negative control: a cleanly released lock is taken without a message
        pass
    assert capsys.readouterr().err == ""


# --- damaged checkpoints ---------------------------------------------------------------------------------

def largest_file(folder):
    files = [p for p in glob.glob(os.path.join(folder, "**"), recursive=True) if os.path.isfile(p)]
    return max(files, key=os.path.getsize)


def corrupt_bytes(path, count=400):
    with open(path, "r+b") as f:
        size = os.path.getsize(path)
        f.seek(max(0, size // 2 - count // 2))
        f.write(bytes(np.random.default_rng(0).integers(0, 256, min(count, size), dtype=np.uint8)))


def tamper_digest(workdir, step):
    """Makes the stored model digest disagree: what a corruption that still decodes looks like."""
    path = next(p for p in glob.glob(os.path.join(workdir, "checkpoints", str(step), "integrity", "**"),
                                     recursive=True) if os.path.isfile(p) and not p.endswith("_METADATA"))
    with open(path) as f:
        values = json.load(f)
    values["model"] = "0" * 64
    with open(path, "w") as f:
        json.dump(values, f)


@pytest.mark.parametrize("damage", ["bytes", "digest", "missing_file"])
def test_resume_falls_back_to_the_newest_good_checkpoint(finished_run, dataset_root, tmp_path, capsys, damage):
    workdir = copy_run(finished_run, tmp_path)
    step_4 = os.path.join(workdir, "checkpoints", "4")
    if damage == "bytes":
        corrupt_bytes(largest_file(os.path.join(step_4, "model")))
    elif damage == "digest":
        tamper_digest(workdir, 4)
    else:
        os.remove(largest_file(os.path.join(step_4, "model")))
    summary = loop.train(tiny_config(dataset_root, workdir, num_steps=6), resume=True, allow_config_change=True)
    err = capsys.readouterr().err
    assert "checkpoint step 4 is damaged" in err and "resuming from step 2, the newest good checkpoint" in err
    if damage == "digest":
        assert "does not match the checksum written with it" in err
    assert summary["start_step"] == 2 and summary["steps"] == 6
    assert os.path.isdir(os.path.join(workdir, DAMAGED, "4"))  # set aside, not deleted
    assert sorted(os.listdir(os.path.join(workdir, "checkpoints"))) == ["2", "4", "6"]
    model, _ = load_model(workdir)
    assert non_finite_leaves(vars_of(model)) == []


def vars_of(model):
    from flax import nnx
    return nnx.state(model)


def test_load_model_skips_a_damaged_latest_step_and_refuses_it_when_asked_for(finished_run, tmp_path, capsys):
    workdir = copy_run(finished_run, tmp_path)
    tamper_digest(workdir, 4)
    model, _ = load_model(workdir)
    assert "checkpoint step 4 is damaged" in capsys.readouterr().err
    good, _ = load_model(os.path.join(finished_run, "checkpoints", "2"))
    for a, b in zip(jax_leaves(model), jax_leaves(good)):
        np.testing.assert_array_equal(a, b)  # it is step 2
    with pytest.raises(InputDataError, match="step 4: ValueError: model does not match the checksum"):
        load_model(os.path.join(workdir, "checkpoints", "4"))
    tamper_digest(workdir, 2)
    with pytest.raises(InputDataError, match="no usable checkpoint: step 4: .*; step 2: "):
        load_model(workdir)


def test_a_checkpoint_of_another_jaxdc_version_is_named_so_not_called_damaged(finished_run, tmp_path, capsys):
    # What a newer jaxdc's run looks like to this one: a config field this version does not know.
    workdir = copy_run(finished_run, tmp_path)
    path = next(p for p in glob.glob(os.path.join(workdir, "checkpoints", "4", "config", "**"), recursive=True)
                if os.path.isfile(p) and not p.endswith("_METADATA"))
    with open(path) as f:
        values = json.load(f)
    values["loss"]["a_field_from_the_future"] = 1.0
    with open(path, "w") as f:
        json.dump(values, f)
    with pytest.raises(InputDataError, match=r"checkpoints/4: written by another jaxdc version, not damaged: .*"
                                             r"unknown fields \['a_field_from_the_future'\]"):
        load_model(workdir)
    assert "damaged (" not in capsys.readouterr().err  # not reported as damage, and not skipped for step 2
    load_model(os.path.join(workdir, "checkpoints", "2"))  # control: the untouched step still reads


def jax_leaves(model):
    import jax
    return jax.tree.leaves(jax.device_get(vars_of(model)))


def test_a_resume_with_no_good_checkpoint_is_one_clear_error(finished_run, dataset_root, tmp_path):
    workdir = copy_run(finished_run, tmp_path)
    for step in (2, 4):
        tamper_digest(workdir, step)
    with pytest.raises(InputDataError, match="no usable checkpoint: step 4: .*; step 2: "):
        loop.train(tiny_config(dataset_root, workdir), resume=True)
    assert not os.path.exists(os.path.join(workdir, DAMAGED))  # with no good step to go to, nothing is moved


def test_a_non_finite_state_is_never_saved(finished_run, dataset_root, tmp_path):
    import jax
    import jax.numpy as jnp
    from jaxdc.train.checkpoint import Checkpointer
    from jaxdc.train.state import build_model, create_train_state
    from jaxdc.train.step import optimizer_and_step

    config = tiny_config(dataset_root, str(tmp_path / "run"))
    optimizer, _ = optimizer_and_step(config.train, 4, config.loss)
    state = create_train_state(build_model(config), optimizer, config.seed)
    broken = state.replace(params=jax.tree.map(lambda a: a * jnp.nan, state.params))
    checkpointer = Checkpointer(str(tmp_path / "checkpoints"), max_to_keep=1)
    try:
        with pytest.raises(TrainingDiverged, match="holds non-finite values"):
            checkpointer.save(broken, None, config)
        assert checkpointer.latest_step() is None
    finally:
        checkpointer.close()


# --- resume with another config --------------------------------------------------------------------------

@pytest.mark.parametrize("change, refused, flag_helps", [
    (dict(learning_rate=2e-3), "train.learning_rate (0.001 -> 0.002)", False),
    (dict(batch_size=1), "train.batch_size (2 -> 1)", False),
    (dict(num_steps=6), "train.num_steps (4 -> 6)", True),
])
def test_resume_refuses_a_changed_config_naming_the_fields(finished_run, dataset_root, tmp_path, change, refused,
                                                           flag_helps):
    workdir = copy_run(finished_run, tmp_path)
    config_json = open(os.path.join(workdir, "config.json")).read()
    config = replace_train(tiny_config(dataset_root, workdir), **change)
    with pytest.raises(ConfigError, match=refused.replace("(", r"\(").replace(")", r"\)")):
        loop.train(config, resume=True)
    if not flag_helps:
        with pytest.raises(ConfigError, match="start a fresh run in another train.workdir"):
            loop.train(config, resume=True, allow_config_change=True)
    assert open(os.path.join(workdir, "config.json")).read() == config_json  # not overwritten


def test_resume_refuses_a_changed_model_before_any_traceback(finished_run, dataset_root, tmp_path):
    import dataclasses
    workdir = copy_run(finished_run, tmp_path)
    config = tiny_config(dataset_root, workdir)
    config = dataclasses.replace(config, model=dataclasses.replace(config.model, base_width=16))
    with pytest.raises(ConfigError, match=r"model.base_width \(8 -> 16\)"):
        loop.train(config, resume=True, allow_config_change=True)


# --- Ctrl-C and kill -------------------------------------------------------------------------------------

@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stop_signal_saves_a_checkpoint_of_the_current_step(dataset_root, tmp_path, monkeypatch, signum, code):
    # What the handlers were before (SIG_IGN, not Python's default, under `nohup cmd &`): they must be put back.
    handlers = [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)]
    workdir = str(tmp_path / "run")
    calls = {"n": 0}

    def signal_at_step_3(batch):
        calls["n"] += 1
        if calls["n"] == 3:
            os.kill(os.getpid(), signum)
        return step_inputs(batch)

    monkeypatch.setattr(loop, "step_inputs", signal_at_step_3)
    with pytest.raises(Interrupted, match="stopped at step 3") as stopped:
        loop.train(tiny_config(dataset_root, workdir, checkpoint_every=100))
    assert stopped.value.exit_code == code
    assert sorted(os.listdir(os.path.join(workdir, "checkpoints"))) == ["3"]  # none before: only the stop saved
    assert [r["step"] for r in strict_json_lines(os.path.join(workdir, "metrics.jsonl"))] == [1, 2, 3]
    assert [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)] == handlers  # handlers restored


# --- a run gone non-finite -------------------------------------------------------------------------------

def nan_from_call(first_bad):
    calls = {"n": 0}

    def poisoned(batch):
        calls["n"] += 1
        inputs = step_inputs(batch)
        if calls["n"] >= first_bad:
            inputs["rgb"] = np.full_like(inputs["rgb"], np.nan)
        return inputs

    return poisoned


def test_consecutive_non_finite_steps_stop_the_run_keeping_the_last_checkpoint(dataset_root, tmp_path, monkeypatch):
    workdir = str(tmp_path / "run")
    monkeypatch.setattr(loop, "step_inputs", nan_from_call(3))
    config = tiny_config(dataset_root, workdir, num_steps=8, max_nonfinite_steps=2, checkpoint_every=2)
    with pytest.raises(TrainingDiverged, match=r"2 consecutive steps \(up to step 4\).*last checkpoint \(step 2\)"):
        loop.train(config)
    lines = strict_json_lines(os.path.join(workdir, "metrics.jsonl"))
    assert [r["step"] for r in lines] == [1, 2, 3, 4]
    assert lines[1]["loss"] is not None and lines[2]["loss"] is None and lines[3]["grad_norm"] is None
    assert sorted(os.listdir(os.path.join(workdir, "checkpoints"))) == ["2"]


def test_fewer_non_finite_steps_than_the_limit_are_skipped_and_training_goes_on(dataset_root, tmp_path,
                                                                                 monkeypatch):
    # negative control of the stop: one bad step in a row with a limit of 2 does not stop the run
    calls = {"n": 0}

    def one_bad_step(batch):
        calls["n"] += 1
        inputs = step_inputs(batch)
        if calls["n"] == 2:
            inputs["rgb"] = np.full_like(inputs["rgb"], np.nan)
        return inputs

    monkeypatch.setattr(loop, "step_inputs", one_bad_step)
    workdir = str(tmp_path / "run")
    summary = loop.train(tiny_config(dataset_root, workdir, max_nonfinite_steps=2))
    assert summary["steps"] == 4 and summary["final"]["skipped"] == 1.0
    lines = strict_json_lines(os.path.join(workdir, "metrics.jsonl"))
    assert lines[1]["loss"] is None and lines[2]["loss"] is not None


# --- data without any sparse point -----------------------------------------------------------------------

def test_a_dataset_without_any_sparse_point_is_refused(dataset_root, tmp_path):
    import cv2
    from jaxdc.poses.stage import run_pose_command

    root = str(tmp_path / "empty_sparse")
    shutil.copytree(dataset_root, root)
    for path in glob.glob(os.path.join(root, "data", "*", "sparse_depth", "*.png")):
        cv2.imwrite(path, np.zeros(cv2.imread(path, cv2.IMREAD_UNCHANGED).shape, np.uint16))
    os.remove(os.path.join(root, "poses_train.npz"))
    config = tiny_config(root, str(tmp_path / "run"))
    run_pose_command(config, data=root, split="train", out=None, workers=1, source="dataset", summary_only=False)
    with pytest.raises(InputDataError, match="holds no sparse depth point"):
        loop.train(config)


def test_ablate_refuses_a_stale_variant_folder(finished_run, dataset_root, tmp_path):
    from jaxdc.workflows.ablate import run_ablation

    out = tmp_path / "study"
    shutil.copytree(finished_run, out / "runs" / "no_attention")  # a folder left by another study
    with pytest.raises(ConfigError, match=r"model.attention \(True -> False\)"):
        run_ablation(tiny_config(dataset_root, "unused"), str(out))


def test_a_run_that_failed_before_its_first_checkpoint_leaves_a_usable_workdir(dataset_root, tmp_path, monkeypatch):
    workdir = str(tmp_path / "run")

    def fails(batch):
        raise InputDataError("batch", "unreadable")

    with monkeypatch.context() as patch:
        patch.setattr(loop, "step_inputs", fails)
        with pytest.raises(InputDataError, match="unreadable"):
            loop.train(tiny_config(dataset_root, workdir))
    assert loop.train(tiny_config(dataset_root, workdir))["steps"] == 4  # fresh, and the lock was released
    with pytest.raises(ConfigError, match=r"already holds checkpoints of a run \(newest: step 4\): continue it with "
                                          "--resume"):
        loop.train(tiny_config(dataset_root, workdir))


def test_a_training_crop_larger_than_the_images_is_refused(dataset_root, tmp_path):
    import dataclasses

    from jaxdc.data.pipeline import make_train_iterator

    config = tiny_config(dataset_root, str(tmp_path / "run"))
    too_tall = dataclasses.replace(config, data=dataclasses.replace(config.data, height=48))
    with pytest.raises(ConfigError, match=r"data.height x data.width = 48x32: larger than the 40x40 training image "
                                          r".*image/\d+.png"):
        next(make_train_iterator(too_tall))
    fits = dataclasses.replace(config, data=dataclasses.replace(config.data, height=40, width=40))
    assert next(make_train_iterator(fits))["rgb"].shape[1:3] == (40, 40)  # negative control: the full frame
