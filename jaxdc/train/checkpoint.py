"""orbax checkpoints of a training run, verified on restore, and `load_model` for evaluation and inference.

Layout of a run's workdir:

    <workdir>/config.json              the run's Config (human-readable copy)
    <workdir>/metrics.jsonl            one JSON line per logged step
    <workdir>/checkpoints/<step>/      one orbax CheckpointManager step, items:
        model/      params and the other nnx variables   (StandardSave of {"params", "rest"})
        train/      opt_state, step, rng, skipped         (StandardSave)
        data/       the grain iterator state              (grain.checkpoint: one JSON file per process)
        config/     the Config as JSON                    (JsonSave; what `load_model` rebuilds from)
        integrity/  SHA-256 of the model and train items' values (JsonSave; `state_digest`)
    <workdir>/damaged_checkpoints/<step>/   checkpoints that failed verification, moved out of rotation

Integrity: only a state whose parameters and optimiser state are all finite is saved (else
`TrainingDiverged`), and its digest (every leaf's path, dtype, shape and bytes) is written with it in
the same orbax step, so the step is complete only with its digest. A restore recomputes the digest of
what it read and checks that it is finite; a step that cannot be read or fails either check is
damaged. `Checkpointer.restore` then falls back to the newest good step, with a message, and moves the
newer damaged ones to damaged_checkpoints/ (so that the run's next save at that step and the rotation of
`max_to_keep` only ever count good checkpoints). `load_model` falls back the same way without
moving anything, unless one step folder was asked for.

`load_model` takes the workdir, its checkpoints/ folder, or one checkpoints/<step> folder (the first two
mean the newest good step), or a single-file model (`jaxdc.train.model_file`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import sys

import grain
import jax
import numpy as np
import orbax.checkpoint as ocp
from flax import nnx

from jaxdc.config import Config, config_from_dict, config_to_dict
from jaxdc.errors import ConfigError, InputDataError, TrainingDiverged
from jaxdc.train.state import TrainState, build_model

CHECKPOINTS = "checkpoints"  # subfolder of the workdir
DAMAGED = "damaged_checkpoints"  # subfolder of the workdir: steps that failed verification


def _abstract(tree):
    """ShapeDtypeStructs (with the arrays' shardings) of a pytree: the restore target."""
    return jax.tree.map(ocp.utils.to_shape_dtype_struct, tree)


def _host_leaves(tree) -> list[tuple[str, np.ndarray]]:
    """(path, numpy value) of every leaf; a replicated array is read from this process's first shard
    (on several hosts it is not addressable as a whole)."""
    leaves = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]:
        if isinstance(leaf, jax.Array) and not leaf.is_fully_addressable:
            leaf = leaf.addressable_data(0)
        leaves.append((jax.tree_util.keystr(path), np.asarray(leaf)))
    return leaves


def state_digest(tree) -> str:
    """SHA-256 (hex) over every leaf's path, dtype, shape and bytes: equal iff the trees are bitwise equal."""
    digest = hashlib.sha256()
    for path, value in _host_leaves(tree):
        digest.update(f"{path}|{value.dtype.str}|{value.shape}|".encode())
        digest.update(np.ascontiguousarray(value).tobytes())
    return digest.hexdigest()


def non_finite_leaves(tree) -> list[str]:
    """Paths of the floating-point leaves holding a NaN or an infinity."""
    return [path for path, value in _host_leaves(tree)
            if np.issubdtype(value.dtype, np.floating) and not np.isfinite(value).all()]


def _model_item(state: TrainState) -> dict:
    return {"params": state.params, "rest": state.rest}


def split_model(model: nnx.Module) -> tuple[nnx.GraphDef, dict]:
    """(graphdef, {"params", "rest"}) of a network: its variables as a checkpoint's model item holds them,
    so that their `state_digest` is the checkpoint's model digest. `nnx.merge(graphdef, item["params"],
    item["rest"])` rebuilds it."""
    graphdef, params, rest = nnx.split(model, nnx.Param, ...)
    return graphdef, {"params": params, "rest": rest}


def _train_item(state: TrainState) -> dict:
    return {"opt_state": state.opt_state, "step": state.step, "rng": state.rng, "skipped": state.skipped}


def _verify(items: dict, integrity: dict) -> None:
    """ValueError naming the problem unless every item is finite and matches its stored digest."""
    for name, tree in items.items():
        bad = non_finite_leaves(tree)
        if bad:
            raise ValueError(f"{name} holds non-finite values ({', '.join(bad[:3])})")
        if state_digest(tree) != integrity.get(name):
            raise ValueError(f"{name} does not match the checksum written with it")


def _reason(error: Exception) -> str:
    """One line for a failed step: orbax and tensorstore errors can span hundreds of lines."""
    lines = str(error).strip().splitlines()
    return f"{type(error).__name__}: {lines[0] if lines else ''}"[:300]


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
        """Checkpoints `state` at its step, with the iterator position, the config and the digest.

        TrainingDiverged (and nothing written) if a parameter or optimiser value is not finite: such a
        state must never rotate a good checkpoint away.
        """
        step = int(state.step)
        model, train = _model_item(state), _train_item(state)
        bad = non_finite_leaves(model) + non_finite_leaves(train)
        if bad:
            raise TrainingDiverged(f"the state at step {step} holds non-finite values ({', '.join(bad[:3])}): not "
                                   f"saved; the newest checkpoint in {self.directory} is step {self.latest_step()}")
        self.manager.save(step, args=ocp.args.Composite(
            model=ocp.args.StandardSave(model),
            train=ocp.args.StandardSave(train),
            data=grain.checkpoint.CheckpointSave(iterator),
            config=ocp.args.JsonSave(config_to_dict(config)),
            integrity=ocp.args.JsonSave({"model": state_digest(model), "train": state_digest(train)}),
        ))

    def stored_config(self) -> Config | None:
        """The Config of the newest step whose config item reads (None without any checkpoint)."""
        for step in sorted(self.manager.all_steps(), reverse=True):
            try:
                values = self.manager.restore(step, args=ocp.args.Composite(config=ocp.args.JsonRestore()))
                return config_from_dict(values["config"])
            except Exception:  # noqa: BLE001 - a damaged step: the next older one decides
                continue
        return None

    def restore(self, template: TrainState, iterator, step: int | None = None) -> TrainState:
        """The TrainState of `step` (default: the newest good one, module docstring), shaped and sharded like
        `template`; the iterator (made like the saved one) is moved to the saved position in place.

        InputDataError if no step is usable (or the given `step` is damaged), naming each step's problem.
        """
        steps = [step] if step is not None else sorted(self.manager.all_steps(), reverse=True)
        if not steps:
            raise InputDataError(self.directory, "no checkpoint to restore")
        damaged = {}
        for candidate in steps:
            try:
                restored = self._restore_verified(template, iterator, candidate)
            except Exception as error:  # noqa: BLE001 - any failure to read a step makes it damaged
                damaged[candidate] = _reason(error)
                continue
            # Set aside only once a good step is found: when none reads (e.g. another jaxdc version's
            # layout), the folder stays as it was.
            for bad, reason in damaged.items():
                print(f"checkpoint step {bad} is damaged ({reason}); moved to {self._set_aside(bad)}", file=sys.stderr)
            if damaged:
                print(f"resuming from step {candidate}, the newest good checkpoint", file=sys.stderr)
            return restored
        raise InputDataError(self.directory, "no usable checkpoint: "
                             + "; ".join(f"step {bad}: {reason}" for bad, reason in damaged.items()))

    def _restore_verified(self, template: TrainState, iterator, step: int) -> TrainState:
        restored = self.manager.restore(step, args=ocp.args.Composite(
            model=ocp.args.StandardRestore(_abstract(_model_item(template))),
            train=ocp.args.StandardRestore(_abstract(_train_item(template))),
            integrity=ocp.args.JsonRestore(),
        ))
        _verify({"model": restored["model"], "train": restored["train"]}, restored["integrity"])
        # The iterator only moves once the arrays are known good (a damaged step leaves it untouched).
        self.manager.restore(step, args=ocp.args.Composite(data=grain.checkpoint.CheckpointRestore(iterator)))
        model, train = restored["model"], restored["train"]
        return template.replace(params=model["params"], rest=model["rest"], **train)

    def _set_aside(self, step: int) -> str:
        """Moves a damaged step out of the manager's folder (kept for inspection, never deleted)."""
        source = os.path.join(self.directory, str(step))
        target = os.path.join(os.path.dirname(self.directory), DAMAGED, str(step))
        suffix = 1
        while os.path.exists(target):
            target = os.path.join(os.path.dirname(self.directory), DAMAGED, f"{step}.{suffix}")
            suffix += 1
        if jax.process_index() == 0:
            os.makedirs(os.path.dirname(target), exist_ok=True)
            shutil.move(source, target)
        self.manager.reload()
        return target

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


def _load_verified(manager: ocp.CheckpointManager, step: int) -> tuple[nnx.Module, Config]:
    config = config_from_dict(manager.restore(step, args=ocp.args.Composite(config=ocp.args.JsonRestore()))["config"])
    graphdef, abstract = split_model(nnx.eval_shape(lambda: build_model(config)))
    device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    target = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=device), abstract)
    items = {"model": ocp.args.StandardRestore(target)}
    # A step written before checkpoints carried a checksum has no "integrity" item: for evaluation and
    # inference it is still read (its values checked finite) with a note; `--resume` refuses it.
    has_checksum = os.path.isdir(os.path.join(os.fspath(manager.directory), str(step), "integrity"))
    if has_checksum:
        items["integrity"] = ocp.args.JsonRestore()
    restored = manager.restore(step, args=ocp.args.Composite(**items))
    if has_checksum:
        _verify({"model": restored["model"]}, restored["integrity"])
    else:
        bad = non_finite_leaves(restored["model"])
        if bad:
            raise ValueError(f"model holds non-finite values ({', '.join(bad[:3])})")
        print(f"{manager.directory}: checkpoint step {step} has no checksum (written by an older jaxdc); "
              "its values are checked finite only", file=sys.stderr)
    model = nnx.merge(graphdef, restored["model"]["params"], restored["model"]["rest"])
    model.eval()
    return model, config


def load_model(path: str | os.PathLike) -> tuple[nnx.Module, Config]:
    """(network in eval mode, its Config) from a training checkpoint or a model file, for evaluation,
    inference and fine-tuning.

    path: a `.npz` model file (`jaxdc.train.model_file`), or what `load_checkpoint` takes.
    """
    if os.path.isfile(path) or os.fspath(path).endswith(".npz"):  # a missing FILE.npz: "model file not found"
        # Deferred: the model-file module builds on this one's digest and loader.
        from jaxdc.train.model_file import load_model_file
        model, config, _ = load_model_file(path)
        return model, config
    model, config, _ = load_checkpoint(path)
    return model, config


def load_checkpoint(checkpoint_dir: str | os.PathLike) -> tuple[nnx.Module, Config, int]:
    """(network in eval mode, its Config, its step) from a training checkpoint.

    checkpoint_dir: a train workdir or its checkpoints/ folder (the newest good step, with a message for
    each damaged one skipped), or one checkpoints/<step> (InputDataError if it is damaged).
    Only the network variables, the config and the digest are read (no optimiser state).
    """
    directory, step = _locate(checkpoint_dir)
    manager = ocp.CheckpointManager(directory, options=ocp.CheckpointManagerOptions(read_only=True))
    try:
        steps = [step] if step is not None else sorted(manager.all_steps(), reverse=True)
        if not steps:
            raise InputDataError(directory, "no checkpoint found (has `jaxdc train` saved one yet?)")
        problems = []
        for candidate in steps:
            try:
                model, config = _load_verified(manager, candidate)
            except ConfigError as error:  # the files read, but their config is another jaxdc version's
                raise InputDataError(os.path.join(directory, str(candidate)),
                                     f"written by another jaxdc version, not damaged: its config cannot be used "
                                     f"by this one ({error}); read it with the version that wrote it") from None
            except Exception as error:  # noqa: BLE001 - any other failure to read a step makes it damaged
                problems.append(f"step {candidate}: {_reason(error)}")
                print(f"{directory}: checkpoint step {candidate} is damaged ({_reason(error)})", file=sys.stderr)
                continue
            if problems:
                print(f"{directory}: using step {candidate}, the newest good checkpoint", file=sys.stderr)
            return model, config, candidate
    finally:
        manager.close()
    raise InputDataError(directory, "no usable checkpoint: " + "; ".join(problems))


def _parameter_shapes(model: nnx.Module) -> list[tuple[str, tuple[int, ...], str]]:
    """(path, shape, dtype) of every nnx.Param of `model`, in path order."""
    flat = jax.tree_util.tree_flatten_with_path(nnx.state(model, nnx.Param))[0]
    return [(jax.tree_util.keystr(path), tuple(leaf.shape), str(leaf.dtype)) for path, leaf in flat]


def _installed_file(path: str) -> str:
    """`jaxdc/pretrained/<file>`, how a run records a shipped model (`jaxdc.pretrained.init_path`), is that file
    of the installed package, from any working directory; any other path as given."""
    prefix = "jaxdc/pretrained/"
    if not path.startswith(prefix):
        return path
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "pretrained", path[len(prefix):])


def initial_model(config: Config) -> nnx.Module:
    """The network a fresh run of `config` starts from: `build_model(config)`, or, with
    config.train.init_checkpoint, that checkpoint's or model file's network (fine-tuning).

    The checkpoint's parameters must have the shapes `config.model` builds (ConfigError naming the model
    fields that differ otherwise); model fields that leave the parameters' shapes alone (e.g. `remat`,
    `propagation_block_pixels`, `d0_log_range`) take the current config's values, with a note on stderr.
    """
    model = build_model(config)
    path = config.train.init_checkpoint
    if not path:
        return model
    loaded, stored = load_model(_installed_file(path))
    differing = {f.name: (getattr(stored.model, f.name), getattr(config.model, f.name))
                 for f in dataclasses.fields(config.model)
                 if getattr(stored.model, f.name) != getattr(config.model, f.name)}
    named = ", ".join(f"model.{name}: {old!r} there, {new!r} here" for name, (old, new) in differing.items())
    if _parameter_shapes(loaded) != _parameter_shapes(model):
        why = named or "the parameter shapes differ"
        raise ConfigError(f"train.init_checkpoint {path}: its network does not fit this config's ({why}); "
                          "fine-tune with the model section it was trained with")
    if differing:
        print(f"train.init_checkpoint {path}: same parameters, but {named}; this run uses the values here",
              file=sys.stderr)
    nnx.update(model, nnx.state(loaded, nnx.Param))
    return model
