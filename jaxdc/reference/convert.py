"""Load Flax NNX parameters into the PyTorch reference modules.

An `nnx.state(module, nnx.Param)` leaf at path ('psi', 'middle', 0, 'kernel') becomes the torch parameter
'psi.middle.0.weight'. Flax `Linear` kernels are (in, out) and act as x @ W; torch `Linear` weights are
(out, in) and act as x @ W.T, so kernels are transposed. Flax `Conv` kernels are (kh, kw, in, out), torch
`Conv2d` weights (out, in, kh, kw). A GroupNorm's `scale` is torch's `weight`; biases are copied as they are.
"""

from __future__ import annotations

import numpy as np
import torch
from flax import nnx


def torch_state_dict(state: nnx.State) -> dict[str, torch.Tensor]:
    """Torch state_dict of the dense layers in an NNX parameter state (kernels transposed)."""
    out = {}
    for path, leaf in nnx.to_flat_state(state):
        *module_path, name = (str(p) for p in path)
        value = np.asarray(leaf[...])
        if name == "kernel":
            if value.ndim not in (2, 4):
                raise ValueError(f"{'/'.join(map(str, path))}: only dense (2-D) and 2-D conv (4-D) kernels "
                                 f"convert, got {value.shape}")
            layout = (1, 0) if value.ndim == 2 else (3, 2, 0, 1)
            out[".".join(module_path + ["weight"])] = torch.tensor(value.transpose(layout).copy())
        elif name == "scale":
            out[".".join(module_path + ["weight"])] = torch.tensor(value.copy())
        elif name == "bias":
            out[".".join(module_path + ["bias"])] = torch.tensor(value.copy())
        else:
            raise ValueError(f"{'/'.join(map(str, path))}: no torch counterpart for parameter {name!r}")
    return out


def load_parameters(torch_module: torch.nn.Module, nnx_module: nnx.Module) -> torch.nn.Module:
    """Copies the parameters of a jaxdc module into its torch reference (strict: every name must match).

    Pairs: `jaxdc.model.propagation.Propagation` -> `jaxdc.reference.propagation.Propagation`,
    `jaxdc.model.encoder_decoder.EncoderDecoder` -> `jaxdc.reference.encoder_decoder.EncoderDecoder`.
    """
    torch_module.load_state_dict(torch_state_dict(nnx.state(nnx_module, nnx.Param)), strict=True)
    return torch_module
