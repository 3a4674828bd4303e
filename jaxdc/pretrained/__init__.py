"""The networks shipped with the package: what `jaxdc complete` and `jaxdc eval` use without `--checkpoint`,
and starts for `jaxdc train --init`.

    furnished.npz   trained on the `furnished` scenes (furniture, clutter, a Kinect-like sensor's noisy sparse
                    points, hand-held camera): the default, the closer of the two to real indoor frames
    rooms.npz       trained on the `rooms` scenes (large planes, exact sparse points): the demo's data

Both are `configs/synthetic.py`'s network, seed 0, trained at 96x128 on scenes of 8 frames of their style: rooms
on 25 scenes, as written (1200 steps, results/synthetic_recipe); furnished on 100 scenes for 6000 steps with the
photometric weight 1 and the smoothness weight 0.01 (results/furnished_recipe, its run
scenes100_long6000_photometric10_smoothness001). Each is a model file (`jaxdc.train.model_file`: the variables, the
Config, a checksum and the provenance: the commands that trained and exported it). What they saw, how accurate they
are and their limits: docs/pretrained.md.
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from flax import nnx

    from jaxdc.config import Config

_HERE = os.path.dirname(os.path.abspath(__file__))
SHIPPED_MODELS = {name: os.path.join(_HERE, f"{name}.npz") for name in ("furnished", "rooms")}
DEFAULT_SHIPPED = "furnished"  # chosen on validation scenes of the furnished style (docs/pretrained.md)
SHIPPED_MODEL = SHIPPED_MODELS[DEFAULT_SHIPPED]


def shipped_label(name: str) -> str:
    """The row label of shipped model `name` in evaluation tables."""
    return f"Ours (shipped {name} model)"


def shipped_name(path: str | os.PathLike) -> str | None:
    """The name of the shipped model at `path`, None for any other path."""
    absolute = os.path.abspath(path)
    return next((name for name, shipped in SHIPPED_MODELS.items() if shipped == absolute), None)


def recorded_path(path: str | os.PathLike) -> str:
    """How results files record a checkpoint path: a shipped model by its place in the package,
    `jaxdc/pretrained/<name>.npz` (the same on every machine), any other path as given."""
    name = shipped_name(path)
    return os.fspath(path) if name is None else f"jaxdc/pretrained/{name}.npz"


def init_path(given: str) -> str:
    """What `jaxdc train --init GIVEN` records as train.init_checkpoint: a shipped model (its name, e.g.
    `furnished`, where no file or folder of that name exists, or its file) as `jaxdc/pretrained/<name>.npz`,
    the same on every machine; any other path made absolute, so that `--resume` finds it from any directory."""
    if given in SHIPPED_MODELS and not os.path.exists(given):
        return recorded_path(SHIPPED_MODELS[given])
    if shipped_name(given) is not None:
        return recorded_path(given)
    return os.path.abspath(given)


def shipped_model_path(name: str) -> str:
    """The file of shipped model `name`; ValueError naming the shipped ones for any other name."""
    if name not in SHIPPED_MODELS:
        raise ValueError(f"no shipped model {name!r}; shipped: {', '.join(SHIPPED_MODELS)}")
    return SHIPPED_MODELS[name]


def load_shipped_model(name: str = DEFAULT_SHIPPED) -> tuple[nnx.Module, Config, dict]:
    """(network in eval mode, its Config, its provenance) of a shipped model file."""
    # Imported here, not at the top: `python -m jaxdc.pretrained` only prints a path, without loading jax.
    from jaxdc.train.model_file import load_model_file
    return load_model_file(shipped_model_path(name))


def default_checkpoint(command: str) -> str:
    """The default shipped model's path, for a command run without `--checkpoint`; says so on stderr."""
    from jaxdc.train.model_file import describe
    _, _, provenance = load_shipped_model()  # also checks the file before the command's work starts
    print(f"jaxdc {command}: no --checkpoint given: using the shipped model {SHIPPED_MODEL} "
          f"({describe(provenance)})", file=sys.stderr)
    return SHIPPED_MODEL
