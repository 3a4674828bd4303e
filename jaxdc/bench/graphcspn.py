"""An external anchor: the propagation module of GraphCSPN (Liu et al., ECCV 2022), timed from a user's checkout.

Nothing of GraphCSPN is in this repository. `--graphcspn PATH` names a checkout of its released code (or its
`model/graphcspn.py` itself); the file is imported from there and its `Graph_Prop` module is timed on the
same kind of inputs as our propagation: guidance (1, 81, H, W) (its guidance width), the initial depth and the
sparse depth (1, 1, H, W), NCHW as it expects. Its node grid is built for the NYU crop (76 x 102 nodes of 3 x 3
pixels), so the real module runs at 228 x 304 only. That file also imports torchvision (for its encoder, which
`Graph_Prop` does not use); where torchvision is not installed, an empty placeholder module stands in while
the file is imported.

Its FLOPs are counted by torch's `FlopCounterMode` (matrix products and convolutions only), not by XLA.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import types

SOURCE = os.path.join("model", "graphcspn.py")
MODULE_CLASS = "Graph_Prop"
GUIDANCE_CHANNELS = 81
SIZE = (228, 304)  # the image size its node grid is built for


def source_file(path: str) -> str:
    """The module file of a checkout (PATH/model/graphcspn.py, or PATH itself when it is a file).

    Raises ValueError with a one-line message when there is none.
    """
    candidate = path if os.path.isfile(path) else os.path.join(path, SOURCE)
    if not os.path.isfile(candidate):
        raise ValueError(f"--graphcspn {path}: no {SOURCE} there (expected a checkout of GraphCSPN's code)")
    return candidate


def check_argument(parser, path: str | None) -> None:
    """A script's `--graphcspn PATH` checked at parse time: argparse's error (exit 2) when PATH has no module."""
    if path is not None:
        try:
            source_file(path)
        except ValueError as e:
            parser.error(str(e))


def load_module(path: str):
    """A `Graph_Prop()` instance from the checkout at `path` (see `source_file`); ValueError when it has none."""
    file = source_file(path)
    spec = importlib.util.spec_from_file_location("graphcspn_checkout", file)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ModuleNotFoundError as e:
        if e.name != "torchvision":
            raise
        sys.modules["torchvision"] = types.ModuleType("torchvision")  # placeholder, removed again below
        try:
            spec.loader.exec_module(module)
        finally:
            del sys.modules["torchvision"]
    if not hasattr(module, MODULE_CLASS):
        raise ValueError(f"--graphcspn: {file} defines no {MODULE_CLASS}")
    return getattr(module, MODULE_CLASS)()


def runners(case: dict, data: dict) -> tuple[dict, dict]:
    """(mode -> call, mode -> FLOPs) for Graph_Prop on the case's image; data from `programs.inputs`."""
    import numpy as np
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    torch.set_num_threads(os.cpu_count())
    module = load_module(case["path"])
    height, width = case["height"], case["width"]
    rng = np.random.default_rng(0)
    guidance = torch.tensor(rng.normal(size=(1, GUIDANCE_CHANNELS, height, width)).astype(np.float32))
    depth, sparse = (torch.tensor(data[key]).permute(0, 3, 1, 2).contiguous() for key in ("depth", "sparse"))
    w = torch.tensor(rng.normal(size=(1, 1, height, width)).astype(np.float32))

    def forward():
        with torch.no_grad():
            module(guidance, depth, sparse)

    def forward_backward():
        module.zero_grad(set_to_none=True)
        g, d = guidance.clone().requires_grad_(), depth.clone().requires_grad_()
        (module(g, d, sparse) * w).sum().backward()

    calls = {"forward": forward, "forward_backward": forward_backward}
    flops = {}
    for mode in case["modes"]:
        with FlopCounterMode(display=False) as counter:
            calls[mode]()
        flops[mode] = float(counter.get_total_flops())
    return {mode: calls[mode] for mode in case["modes"]}, flops
