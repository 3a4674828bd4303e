"""Data-parallel training: per-process data shards, batch-size checks, and a 2-device run on CPU.

The 2-device run needs XLA_FLAGS=--xla_force_host_platform_device_count=2 before jax is imported, so it
runs this file as a script in a subprocess (`main` below); the test process compares what it saved.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tiny_setup import replace_train, tiny_config

STEPS, RESUME_AT = 5, 2  # steps of the 2-device run; its checkpoint, restored for the resumed run
# The first step's metrics come from one forward and backward pass before any update: the two runs differ
# only in the order of float32 sums (~1e-7 relative), so a wrong batch split or gradient shows at once.
FIRST_STEP_RTOL = 1e-5
# After that, Adam: its first updates are lr * sign(gradient) for every parameter, so a parameter whose
# float32 gradient is summation noise (the L1 photometric and smoothness terms have many near-zero parts)
# steps by +-lr differently in the two runs, and the runs drift apart. Measured over 6 steps: every metric
# within 1.5e-3 relative. A trajectory one update behind misses this tolerance (checked in the test).
TRAJECTORY_RTOL = 1e-2


def small_config(root: str, workdir: str):
    """`tiny_config` with the smallest network (one encoder block per stage, 2-layer MLPs) but two
    propagation steps and every loss term (sparse, photometric at two scales, smoothness) weighted as
    in training."""
    config = tiny_config(root, workdir)
    return dataclasses.replace(
        config, model=dataclasses.replace(config.model, encoder_depth=10, propagation_steps=2, mlp_layers=2))


def initial_network(config):
    """The network of `config` with LeCun-normal kernels, unit scales and zero biases drawn on the host.

    Eager flax initialisation compiles one small program per layer, which costs more CPU here than the
    train steps themselves; both runs start from this same network, so its exact init does not matter.
    """
    import jax
    from flax import nnx

    from jaxdc.train.state import build_model

    rng = np.random.default_rng(config.seed)
    graphdef, params, rest = nnx.split(nnx.eval_shape(lambda: build_model(config)), nnx.Param, ...)

    def draw(path, leaf):
        name = jax.tree_util.keystr(path)  # e.g. "['encoder_decoder']['fuse']['conv']['kernel'].value"
        if "['scale']" in name:
            return np.ones(leaf.shape, leaf.dtype)
        if "['kernel']" in name:
            fan_in = int(np.prod(leaf.shape[:-1]))
            return (rng.standard_normal(leaf.shape) / np.sqrt(fan_in)).astype(leaf.dtype)
        return np.zeros(leaf.shape, leaf.dtype)

    return nnx.merge(graphdef, jax.tree.map_with_path(draw, params), jax.tree.map_with_path(draw, rest))


def test_batch_size_must_split_evenly_over_devices():
    from jaxdc.config import ConfigError
    from jaxdc.train.distributed import per_process_batch_size

    assert per_process_batch_size(8, num_devices=4, num_processes=2) == 4
    assert per_process_batch_size(6, num_devices=2) == 6
    for batch, devices in ((3, 2), (0, 1), (6, 4)):
        with pytest.raises(ConfigError, match="multiple of the number of devices"):
            per_process_batch_size(batch, num_devices=devices)


def test_distributed_config_from_env():
    from jaxdc.config import ConfigError
    from jaxdc.train.distributed import DistributedConfig, initialize_from_env

    assert not DistributedConfig.from_env({}).enabled
    assert initialize_from_env({}) is False  # nothing configured: single process, jax.distributed untouched
    config = DistributedConfig.from_env({"JAXDC_COORDINATOR": "10.0.0.1:1234", "JAXDC_NUM_PROCESSES": "4",
                                         "JAXDC_PROCESS_ID": "3", "JAXDC_LOCAL_DEVICE_IDS": "0,1"})
    assert config == DistributedConfig("10.0.0.1:1234", 4, 3, (0, 1), None) and config.enabled
    assert DistributedConfig.from_env({"JAXDC_DISTRIBUTED": "auto"}).enabled
    for env, problem in (({"JAXDC_COORDINATOR": "h:1"}, "missing"),
                         ({"JAXDC_COORDINATOR": "h:1", "JAXDC_NUM_PROCESSES": "two", "JAXDC_PROCESS_ID": "0"},
                          "not an integer"),
                         ({"JAXDC_COORDINATOR": "h:1", "JAXDC_NUM_PROCESSES": "2", "JAXDC_PROCESS_ID": "2"},
                          "must lie in")):
        with pytest.raises(ConfigError, match=problem):
            DistributedConfig.from_env(env)


def test_process_shards_partition_the_global_batches(dataset_root):
    """Process p of 2 gets rows p, p+2, ... of every global batch, across epoch boundaries (8 frames,
    batch 6: 1 step per epoch, 2 frames dropped per epoch) and from a start step."""
    from jaxdc.data.pipeline import make_train_iterator
    from jaxdc.train.distributed import process_train_iterator

    config = replace_train(tiny_config(dataset_root, "unused"), batch_size=6)
    steps = 3
    iterator = make_train_iterator(config)
    full = [next(iterator) for _ in range(steps)]
    single = process_train_iterator(config, process_index=0, process_count=1)
    for batch in full:
        for key, value in next(single).items():
            np.testing.assert_array_equal(value, batch[key], err_msg=key)
    for p in range(2):
        shard = process_train_iterator(config, process_index=p, process_count=2)
        for batch in full:
            local = next(shard)
            assert local["rgb"].shape[0] == 3
            for key, value in local.items():
                np.testing.assert_array_equal(value, batch[key][p::2], err_msg=f"process {p} {key}")
    later = next(process_train_iterator(config, start_step=2, process_index=1, process_count=2))
    np.testing.assert_array_equal(later["index"], full[2]["index"][1::2])
    assert not np.array_equal(full[0]["index"], full[1]["index"])  # each epoch is reshuffled


@pytest.fixture(scope="module")
def two_device_run(dataset_root, tmp_path_factory):
    """Runs `main` with 2 CPU devices; returns the arrays it saved."""
    out = tmp_path_factory.mktemp("distributed")
    env = dict(os.environ, XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    result = subprocess.run([sys.executable, os.path.abspath(__file__), dataset_root, str(out)], env=env,
                            capture_output=True, text=True, timeout=450)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    with open(out / "summary.json") as f:
        summary = json.load(f)
    return summary, np.load(out / "params.npz")


def metric_table(records: list[dict]) -> dict:
    """{metric: values per step} from the per-step metric dicts."""
    return {key: np.array([r[key] for r in records]) for key in records[0]}


def test_two_device_run_matches_one_device_run(two_device_run):
    summary, _ = two_device_run
    assert summary["devices"] == 2 and summary["batch_devices"] == 2 and summary["state_replicated"]
    one, two = metric_table(summary["metrics_one"]), metric_table(summary["metrics_two"])
    assert set(one) == set(two) and {"loss", "sparse_mse", "photometric", "smoothness", "grad_norm"} <= set(one)
    assert np.all(one["photometric"] > 0) and np.all(one["smoothness"] > 0)  # every term takes part
    for key in one:  # every loss term, coverage, gradient norm
        np.testing.assert_allclose(two[key][0], one[key][0], rtol=FIRST_STEP_RTOL, atol=1e-7, err_msg=key)
        np.testing.assert_allclose(two[key], one[key], rtol=TRAJECTORY_RTOL, atol=1e-7, err_msg=key)
    assert one["loss"][-1] < 0.7 * one["loss"][0]  # Adam trains: the trajectory is not flat
    # A run one update behind (or ahead) fails the trajectory tolerance: it can tell the steps apart.
    lagging = np.abs(one["loss"][1:] - one["loss"][:-1]) > TRAJECTORY_RTOL * np.abs(one["loss"][:-1])
    assert lagging.any(), one["loss"]


def test_two_device_resume_matches_uninterrupted(two_device_run):
    summary, params = two_device_run
    assert summary["restored_step"] == RESUME_AT
    resumed, two = metric_table(summary["metrics_resumed"]), metric_table(summary["metrics_two"][RESUME_AT:])
    for key in two:
        np.testing.assert_allclose(resumed[key], two[key], rtol=1e-6, atol=1e-8, err_msg=key)
    for key in (k for k in params if k.startswith("two/")):
        np.testing.assert_allclose(params[key.replace("two/", "resumed/")], params[key], atol=1e-6, rtol=0,
                                   err_msg=key)


def test_jaxdc_train_runs_data_parallel(two_device_run):
    """`loop.train` on 2 devices: the sharded step (compiled once), metric lines, checkpoint; with the same
    optimiser and data as the one-device run, its steps are that run's steps."""
    summary, _ = two_device_run
    # one compilation for the fresh, the restored and `jaxdc train`'s states on the mesh
    assert summary["loop_shares_step"] and summary["loop_compilations"] == 1
    assert [line["step"] for line in summary["loop_lines"]] == [1, 2] and summary["loop_checkpoints"] == ["2"]
    one = metric_table(summary["metrics_one"])
    for key in ("loss", "sparse_mse", "photometric", "smoothness", "grad_norm"):
        lines = np.array([line[key] for line in summary["loop_lines"]])
        np.testing.assert_allclose(lines[0], one[key][0], rtol=FIRST_STEP_RTOL, err_msg=key)
        np.testing.assert_allclose(lines, one[key][:2], rtol=TRAJECTORY_RTOL, err_msg=key)


def test_two_device_indivisible_batch_is_refused(two_device_run):
    summary, _ = two_device_run
    for error in summary["indivisible_errors"]:  # place_batch, then `jaxdc train` with train.batch_size = 3
        assert "train.batch_size = 3 (the global batch) must be a positive multiple of the number of devices, 2" \
            in error


def main(root: str, out: str) -> None:
    """The 2-device side (run with 2 host devices): the same STEPS steps on one device with the plain jitted
    step and on the mesh with the sharded step (checkpointed after step RESUME_AT), the resumed steps, a
    2-step `loop.train`, and a global batch of 3 offered to `place_batch` and to `loop.train`. The
    optimiser is training's own (`make_optimizer`: Adam on the config's schedule)."""
    import jax

    from jaxdc.config import ConfigError
    from jaxdc.data.pipeline import make_train_iterator, steps_per_epoch
    from jaxdc.train import distributed, loop
    from jaxdc.train.checkpoint import Checkpointer
    from jaxdc.train.state import create_train_state
    from jaxdc.train.step import optimizer_and_step, step_inputs

    config = small_config(root, os.path.join(out, "run"))
    # The very optimiser and compiled steps `loop.train` takes below (shared within the process), so the
    # 2-step `jaxdc train` adds no compilation and its cache count covers the runs here too.
    optimizer, one_device_step = optimizer_and_step(config.train, steps_per_epoch(config), config.loss)
    mesh = distributed.make_data_mesh()
    sharded_step = distributed.sharded_train_step(optimizer, config.loss, mesh)
    initial = jax.device_get(create_train_state(initial_network(config), optimizer, config.seed))

    def run(state, step, iterator, steps, place, checkpointer=None):
        records = []
        for _ in range(steps):
            state, metrics = step(state, place(step_inputs(next(iterator))))
            records.append({key: float(value) for key, value in metrics.items()})
            if checkpointer is not None and int(state.step) == RESUME_AT:
                checkpointer.save(state, iterator, config)
        return state, records

    one, metrics_one = run(jax.device_put(initial, jax.devices()[0]), one_device_step,
                           make_train_iterator(config), STEPS, place=lambda batch: batch)
    checkpointer = Checkpointer(os.path.join(out, "checkpoints"), max_to_keep=2)
    place = functools.partial(distributed.place_batch, mesh=mesh)
    probe = place(step_inputs(next(distributed.process_train_iterator(config))))
    two, metrics_two = run(distributed.replicate(initial, mesh), sharded_step,
                           distributed.process_train_iterator(config), STEPS, place, checkpointer)
    checkpointer.close()

    checkpointer = Checkpointer(os.path.join(out, "checkpoints"), max_to_keep=2)
    iterator = distributed.process_train_iterator(config)
    restored = checkpointer.restore(distributed.replicate(initial, mesh), iterator, step=RESUME_AT)
    restored_step = int(restored.step)
    resumed, metrics_resumed = run(restored, sharded_step, iterator, STEPS - RESUME_AT, place)
    checkpointer.close()

    # `jaxdc train` itself on the 2 devices, from the same network (its slow eager init patched out).
    loop.initial_model = initial_network  # the network a fresh `jaxdc train` starts from
    loop.train(replace_train(config, num_steps=2))
    with open(os.path.join(config.train.workdir, "metrics.jsonl")) as f:
        loop_lines = [json.loads(line) for line in f]
    loop_optimizer, _ = optimizer_and_step(config.train, steps_per_epoch(config), config.loss)
    loop_step = distributed.sharded_train_step(loop_optimizer, config.loss, distributed.make_data_mesh())

    refusals = []
    for attempt in (lambda: place({"rgb": np.zeros((3, 4), np.float32)}),
                    lambda: loop.train(replace_train(config, batch_size=3, workdir=os.path.join(out, "odd")))):
        try:
            attempt()
            refusals.append("")
        except ConfigError as error:
            refusals.append(str(error))
    leaves = {name: jax.tree.leaves(jax.device_get(state.params)) for name, state in
              (("two", two), ("resumed", resumed))}
    np.savez(os.path.join(out, "params.npz"),
             **{f"{name}/{i}": leaf for name, values in leaves.items() for i, leaf in enumerate(values)})
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump({"devices": jax.device_count(), "batch_devices": len(probe["rgb"].sharding.device_set),
                   "state_replicated": all(leaf.sharding.is_fully_replicated for leaf in jax.tree.leaves(two)),
                   "metrics_one": metrics_one, "metrics_two": metrics_two, "metrics_resumed": metrics_resumed,
                   "restored_step": restored_step, "indivisible_errors": refusals, "loop_lines": loop_lines,
                   "loop_compilations": loop_step._cache_size(), "loop_shares_step": loop_step is sharded_step,
                   "loop_checkpoints": sorted(os.listdir(os.path.join(config.train.workdir, "checkpoints")))}, f)


if __name__ == "__main__":
    main(*sys.argv[1:3])
