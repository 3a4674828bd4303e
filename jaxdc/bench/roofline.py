"""The bytes one propagation step must move: the memory side of the roofline.

A model, not a measurement: per pixel and step, the float32 tensors an implementation that materialises each
of them once has to write and read, from the shapes alone (C channels, hidden width h, L MLP layers, k
neighbours, window radius r). It ignores caches (a block of edge tensors that stays in cache moves less than
this to DRAM) and recomputation (a checkpointed block moves its forward twice), so it is the traffic of the
algorithm, the same for every implementation of one form. Against the measured streaming bandwidth it says
how far a timed implementation is from the bound of moving its data once.

Counted per pixel (elements; 4 bytes each):
- search: the window's (2r+1)^2 - 1 candidates' 3-D points read and their distances written and read (5 per
  candidate), in both modes (neighbour indices carry no gradient);
- gathers: the k neighbours' rows of each gathered table read (forward), and in the backward pass the
  scatter-add of their gradients, which reads and writes the table rows again (3 reads/writes in all);
- edge tensors (k per pixel) and pixel tensors: each written once and read once in the forward pass (2 passes);
  forward+backward adds its gradient written and read, and one more read of the value for the weight gradient
  or the ReLU mask (5 passes).
Factored form: gathered tables [W_b^phi x (h), W_b^psi x (h), depth and point (4)]; per edge the position e (3),
psi's first and middle pre-activations ((L - 1) h) and logit (1), phi's ((L - 1) h); per pixel x, the tables,
the own projections (2h per MLP), the self edges' hidden layers ((L - 2) h per MLP), the mixed hidden (h), the
weights (1 + k) and the outputs. Per-edge form: gathered [x, depth, point] (C + 4); per edge e (3), the
concatenated inputs (2C + 3 per MLP), the hidden layers ((L - 1) h per MLP) and the outputs (1; C); per pixel
the same for the self edge. The last step computes no feature update (phi), in both forms.
"""

from __future__ import annotations

BYTES_PER_ELEMENT = 4
PASSES = {"forward": 2, "forward_backward": 5}  # writes + reads of every materialised tensor
TABLE_PASSES = {"forward": 1, "forward_backward": 3}  # gathered table rows: read, then scatter-add (read + write)


def step_elements(form: str, channels: int, hidden: int, layers: int, k: int, radius: int,
                  attention: bool = True, features: bool = True) -> dict:
    """Elements per pixel of one step: {"candidates", "gathered" (edge tensor of the gathered rows, k * width),
    "edge" (other per-edge tensors), "pixel"} (see the module docstring)."""
    c, h, deep = channels, hidden, (layers - 2) * hidden
    if form == "factored":
        width = 4 + h * (attention + features)
        edge = 3 + attention * ((layers - 1) * h + 1) + features * (layers - 1) * h
        pixel = (c + width + attention * (2 * h + deep + 1) + features * (2 * h + deep + h + c)
                 + (1 + k) + 1)
    elif form == "per_edge":
        width = c + 4
        edge = 3 + attention * ((2 * c + 3) + (layers - 1) * h + 1) + features * ((2 * c + 3) + (layers - 1) * h + c)
        pixel = (c + width + attention * ((2 * c + 3) + (layers - 1) * h + 1)
                 + features * ((2 * c + 3) + (layers - 1) * h + c) + (1 + k) + 1)
    else:
        raise ValueError(f"unknown propagation form {form!r} (factored or per_edge)")
    return {"candidates": (2 * radius + 1) ** 2 - 1, "gathered": k * width, "edge": k * edge, "pixel": pixel}


def step_bytes(elements: dict, mode: str) -> dict:
    """Bytes per pixel of one step by part ({"search", "gathers", "tensors", "total"}) in a mode (see PASSES)."""
    parts = {"search": 5 * elements["candidates"],
             "gathers": TABLE_PASSES[mode] * elements["gathered"],
             "tensors": PASSES[mode] * (elements["gathered"] + elements["edge"] + elements["pixel"])}
    parts = {name: BYTES_PER_ELEMENT * value for name, value in parts.items()}
    parts["total"] = sum(parts.values())
    return parts


def propagation_bytes(case: dict, mode: str) -> float:
    """Bytes the case's T steps must move on its image (T - 1 steps with the feature update, the last without)."""
    shape = dict(form=case["form"], channels=case["channels"], hidden=case["hidden"], layers=case["layers"],
                 k=case["k"], radius=case["radius"], attention=case.get("attention", True))
    full = step_bytes(step_elements(**shape, features=True), mode)["total"]
    last = step_bytes(step_elements(**shape, features=False), mode)["total"]
    return float(case["height"] * case["width"] * ((case["steps"] - 1) * full + last))
