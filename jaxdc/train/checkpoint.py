"""orbax checkpoints of a training run, and `load_model` for evaluation and inference.

Layout of a run's workdir:

    <workdir>/config.json              the run's Config (human-readable copy)
    <workdir>/metrics.jsonl            one JSON line per logged step
    <workdir>/checkpoints/<step>/      one orbax CheckpointManager step, items:
        model/    params and the other nnx variables   (StandardSave of {"params", "rest"})
        train/    opt_state, step, rng, skipped         (StandardSave)
        data/     the grain iterator state              (grain.checkpoint: one JSON file per process)
        config/   the Config as JSON                    (JsonSave; what `load_model` rebuilds from)

`load_model` takes the workdir, its checkpoints/ folder, or one checkpoints/<step> folder; the first two
mean the latest step.
"""

from __future__ import annotations

import os

import grain
import jax
import orbax.checkpoint as ocp
from flax import nnx

from jaxdc.config import Config, config_from_dict, config_to_dict
from jaxdc.errors import InputDataError
from jaxdc.train.state import TrainState, build_model

CHECKPOINTS = "checkpoints"  # subfolder of the workdir


def _abstract(tree):
    """ShapeDtypeStructs (with the arrays' shardings) of a pytree: the restore target."""
    return jax.tree.map(ocp.utils.to_shape_dtype_struct, tree)


class Checkpointer:
    """Periodic orbax checkpoints of (TrainState, data iterator, config) under `directory`.

    Saves are asynchronous (the arrays are copied before `save` returns, the files are written in the
    background); `close` waits for the last one.
    """

    def __init__(self, directory: str | os.PathLike, max_to_keep: int):
        self.directory = os.path.abspath(os.fspath(directory))
        options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True)
        self.manager = ocp.CheckpointManager(self.directory, options=options)

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def save(self, state: TrainState, iterator, config: Config) -> None:
        """Checkpoints `state` at its step, with the iterator position and the config."""
        step = int(state.step)
        self.manager.save(step, args=ocp.args.Composite(
            model=ocp.args.StandardSave({"params": state.params, "rest": state.rest}),
            train=ocp.args.StandardSave({"opt_state": state.opt_state, "step": state.step, "rng": state.rng,
                                         "skipped": state.skipped}),
            data=grain.checkpoint.CheckpointSave(iterator),
            config=ocp.args.JsonSave(config_to_dict(config)),
        ))

    def restore(self, template: TrainState, iterator, step: int | None = None) -> TrainState:
        """The TrainState of `step` (default: the latest), shaped and sharded like `template`; the
        iterator (made like the saved one) is moved to the saved position in place."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise InputDataError(self.directory, "no checkpoint to restore")
        restored = self.manager.restore(step, args=ocp.args.Composite(
            model=ocp.args.StandardRestore(_abstract({"params": template.params, "rest": template.rest})),
            train=ocp.args.StandardRestore(_abstract({"opt_state": template.opt_state, "step": template.step,
                                                      "rng": template.rng, "skipped": template.skipped})),
            data=grain.checkpoint.CheckpointRestore(iterator),
        ))
        model, train = restored["model"], restored["train"]
        return template.replace(params=model["params"], rest=model["rest"], **train)

    def close(self) -> None:
        self.manager.wait_until_finished()
        self.manager.close()


def _locate(path: str | os.PathLike) -> tuple[str, int | None]:
    """(CheckpointManager folder, step or None for the latest) for a workdir, checkpoints/ or a step folder."""
    path = os.path.abspath(os.fspath(path))
    if os.path.isdir(os.path.join(path, CHECKPOINTS)):
        return os.path.join(path, CHECKPOINTS), None
    name = os.path.basename(path)
    if name.isdigit() and os.path.isdir(os.path.join(path, "model")):
        return os.path.dirname(path), int(name)
    if os.path.isdir(path):
        return path, None
    raise InputDataError(path, "checkpoint folder not found (expected a train workdir, its checkpoints/ "
                               "folder or one checkpoints/<step> folder)")


def load_model(checkpoint_dir: str | os.PathLike) -> tuple[nnx.Module, Config]:
    """(network in eval mode, its Config) from a training checkpoint, for evaluation and inference.

    checkpoint_dir: a train workdir or its checkpoints/ folder (latest step), or one checkpoints/<step>.
    Only the network variables and the config are read (no optimiser state).
    """
    directory, step = _locate(checkpoint_dir)
    manager = ocp.CheckpointManager(directory, options=ocp.CheckpointManagerOptions(read_only=True))
    try:
        step = manager.latest_step() if step is None else step
        if step is None:
            raise InputDataError(directory, "no checkpoint found (has `jaxdc train` saved one yet?)")
        config = config_from_dict(manager.restore(step, args=ocp.args.Composite(
            config=ocp.args.JsonRestore()))["config"])
        abstract_model = nnx.eval_shape(lambda: build_model(config))
        graphdef, params, rest = nnx.split(abstract_model, nnx.Param, ...)
        device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
        target = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=device),
                              {"params": params, "rest": rest})
        variables = manager.restore(step, args=ocp.args.Composite(model=ocp.args.StandardRestore(target)))["model"]
    finally:
        manager.close()
    model = nnx.merge(graphdef, variables["params"], variables["rest"])
    model.eval()
    return model, config
