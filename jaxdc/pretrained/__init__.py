"""The network shipped with the package, `synthetic.npz`: what `jaxdc complete` and `jaxdc eval` use without
`--checkpoint`, and a start for `jaxdc train --init`.

It is a model file (`jaxdc.train.model_file`: the variables, the Config, a checksum and the provenance:
the commands that trained and exported it). What it saw, how accurate it is and its limits:
docs/pretrained.md.
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from flax import nnx

    from jaxdc.config import Config

SHIPPED_MODEL = os.path.join(os.path.dirname(os.path.abspath(__file__)), "synthetic.npz")
SHIPPED_LABEL = "Ours (shipped model)"  # its row label in evaluation tables


def load_shipped_model() -> tuple[nnx.Module, Config, dict]:
    """(network in eval mode, its Config, its provenance) of the shipped model file."""
    # Imported here, not at the top: `python -m jaxdc.pretrained` only prints the path, without loading jax.
    from jaxdc.train.model_file import load_model_file
    return load_model_file(SHIPPED_MODEL)


def default_checkpoint(command: str) -> str:
    """The shipped model's path, for a command run without `--checkpoint`; says so on stderr."""
    from jaxdc.train.model_file import describe
    _, _, provenance = load_shipped_model()  # also checks the file before the command's work starts
    print(f"jaxdc {command}: no --checkpoint given: using the shipped model {SHIPPED_MODEL} "
          f"({describe(provenance)})", file=sys.stderr)
    return SHIPPED_MODEL
