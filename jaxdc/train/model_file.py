"""A trained network as one `.npz` file: what `jaxdc export` writes, the package ships and `--checkpoint` reads.

Contents (numpy's npz, read without pickle):

- one array per nnx variable of the network (parameters and the rest; no optimiser state), named by
  its path, e.g. `params/encoder_decoder/depth_head/kernel/value`;
- `__meta__`: a JSON string with `format` ("jaxdc-model"), `version` (FORMAT_VERSION), `config` (the
  Config the network is built from), `sha256` (`state_digest` of the variables: the same digest as
  the checkpoint step they came from, which is recorded in the provenance) and `provenance` (how the
  model was made: command, config name, seed, steps, source checkpoint, git commit if known, date).

Loading rebuilds the network from the config, checks that the file holds exactly its variables with
their shapes and dtypes, that they are finite and that their digest matches: a truncated, corrupted or
foreign file is refused with one line naming it (InputDataError). The predictions of a loaded model
are bitwise those of the saved one.
"""

from __future__ import annotations

import datetime
import json
import os
import shlex
import subprocess
import sys
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxdc.config import Config, config_from_dict, config_to_dict
from jaxdc.errors import InputDataError, refuse_existing
from jaxdc.train.checkpoint import load_checkpoint, non_finite_leaves, split_model, state_digest
from jaxdc.train.state import build_model

FORMAT = "jaxdc-model"
FORMAT_VERSION = 1
META_KEY = "__meta__"


def _variable_name(path) -> str:
    """'params/encoder_decoder/depth_head/kernel/value' for a pytree path of the model item."""
    return jax.tree_util.keystr(path, simple=True, separator="/")


def _named_leaves(tree) -> list[tuple[str, object]]:
    return [(_variable_name(path), leaf) for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]]


def _refuse_existing(path: str | os.PathLike, overwrite: bool) -> None:
    if not overwrite:
        refuse_existing([path], instead="another file")


def save_model_file(path: str | os.PathLike, model: nnx.Module, config: Config, provenance: dict,
                    overwrite: bool = False) -> str:
    """Writes `model` (built from `config`) and `provenance` (JSON-ready) to the model file `path`.

    The file appears complete or not at all (written beside it, then renamed); missing folders above it are
    made. InputDataError naming `path` if it exists and `overwrite` is off, if a variable is not finite, or if
    it cannot be written (a file where a folder should be, no permission): nothing is written then.
    Returns the path.
    """
    path = os.fspath(path)
    _refuse_existing(path, overwrite)
    _, variables = split_model(model)
    bad = non_finite_leaves(variables)
    if bad:
        raise InputDataError(path, f"the model holds non-finite values ({', '.join(bad[:3])}): not written")
    meta = {"format": FORMAT, "version": FORMAT_VERSION, "config": config_to_dict(config),
            "sha256": state_digest(variables), "provenance": provenance}
    arrays = {name: np.asarray(leaf) for name, leaf in _named_leaves(variables)}
    arrays[META_KEY] = np.array(json.dumps(meta, sort_keys=True))
    partial = f"{path}.partial-{os.getpid()}"
    try:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(partial, "wb") as f:
            np.savez(f, **arrays)
        os.replace(partial, path)
    except OSError as error:
        where = f": {error.filename}" if error.filename else ""
        raise InputDataError(path, f"could not be written ({error.strerror or error}{where})") from None
    finally:
        if os.path.exists(partial):
            os.remove(partial)
    return path


def _read(path: str) -> tuple[dict, dict[str, np.ndarray]]:
    """(metadata, {variable name: array}) of a model file; InputDataError naming it if it cannot be read."""
    if not os.path.isfile(path):
        raise InputDataError(path, "model file not found")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
        meta = json.loads(str(arrays.pop(META_KEY)))
    except KeyError:
        raise InputDataError(path, f"not a jaxdc model file (no {META_KEY} entry)") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        first_line = (str(error).strip().splitlines() or [type(error).__name__])[0][:200]
        raise InputDataError(path, f"not a readable model file, truncated or corrupted ({first_line})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise InputDataError(path, f"not a jaxdc model file (its {META_KEY} does not say format {FORMAT!r})")
    if meta.get("version") != FORMAT_VERSION:
        raise InputDataError(path, f"model file format version {meta.get('version')!r}; this jaxdc reads version "
                                   f"{FORMAT_VERSION}")
    return meta, arrays


def load_model_file(path: str | os.PathLike) -> tuple[nnx.Module, Config, dict]:
    """(network in eval mode, its Config, its provenance) from a model file (module docstring)."""
    path = os.fspath(path)
    meta, arrays = _read(path)
    try:
        config = config_from_dict(meta["config"])
    except Exception as error:  # noqa: BLE001 - any config this jaxdc cannot build is a bad file
        raise InputDataError(path, f"its config cannot be used by this jaxdc ({error})") from None
    graphdef, abstract = split_model(nnx.eval_shape(lambda: build_model(config)))
    leaves, treedef = jax.tree_util.tree_flatten_with_path(abstract)
    names = [_variable_name(p) for p, _ in leaves]
    missing, unknown = sorted(set(names) - set(arrays)), sorted(set(arrays) - set(names))
    if missing or unknown:
        raise InputDataError(path, "its variables do not fit the network of its config ("
                             + "; ".join(f"{what}: {', '.join(found[:3])}" for what, found in
                                         (("missing", missing), ("unknown", unknown)) if found) + ")")
    values = []
    for name, (_, leaf) in zip(names, leaves):
        value = arrays[name]
        if value.shape != leaf.shape or value.dtype != leaf.dtype:
            raise InputDataError(path, f"variable {name} is {value.dtype}{list(value.shape)}, the network of its "
                                       f"config needs {leaf.dtype}{list(leaf.shape)}")
        values.append(jnp.asarray(value))
    variables = jax.tree_util.tree_unflatten(treedef, values)
    bad = non_finite_leaves(variables)
    if bad:
        raise InputDataError(path, f"the model holds non-finite values ({', '.join(bad[:3])})")
    if state_digest(variables) != meta.get("sha256"):
        raise InputDataError(path, "the variables do not match the checksum written with them (corrupted file)")
    model = nnx.merge(graphdef, variables["params"], variables["rest"])
    model.eval()
    return model, config, dict(meta.get("provenance") or {})


def git_commit() -> str | None:
    """The commit of the source tree this jaxdc runs from; None when it is not a git checkout of jaxdc (an
    install in site-packages, even one inside some other repository)."""
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        result = subprocess.run(["git", "rev-parse", "--show-toplevel", "HEAD"], cwd=package, capture_output=True,
                                text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    lines = result.stdout.split()
    if result.returncode != 0 or len(lines) != 2 or os.path.join(os.path.realpath(lines[0]), "jaxdc") != \
            os.path.realpath(package):
        return None
    return lines[1]


def export_checkpoint(checkpoint: str | os.PathLike, out: str | os.PathLike, overwrite: bool = False,
                      command: str | None = None, training_command: str | None = None) -> tuple[str, dict]:
    """The network of a training checkpoint (a workdir: its newest good step; or a step folder) -> model file.

    command: the command line that exports (default: this process's); training_command: the command that
    trained the checkpoint, when known (recorded for the model card). Returns (path, provenance).
    """
    _refuse_existing(out, overwrite)  # before the checkpoint is read
    model, config, step = load_checkpoint(checkpoint)
    provenance = {
        "command": command if command is not None else shlex.join(["jaxdc", *sys.argv[1:]]),
        "training_command": training_command,
        "config": config.name, "seed": config.seed, "steps": step,
        "checkpoint": os.fspath(checkpoint),  # as given: the file may travel to other machines
        "git_commit": git_commit(),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    return save_model_file(out, model, config, provenance, overwrite=overwrite), provenance


def describe(provenance: dict) -> str:
    """A phrase for messages: '<config> config, seed S, N steps, exported <date>'."""
    return (f"{provenance.get('config')} config, seed {provenance.get('seed')}, {provenance.get('steps')} steps"
            + (f", exported {provenance['date']}" if provenance.get("date") else ""))
