"""Where one propagation step's time goes, per implementation: neighbour search, gathers, the rest (MLPs)."""

from __future__ import annotations

import os

import numpy as np

from jaxdc.bench import programs
from jaxdc.bench.measure import timed

WHOLE_STEP = "whole step"
REST = "rest (MLPs, softmax, weighted sums)"


def breakdown(shape: dict, height: int, width: int, repeats: int = 3) -> dict:
    """{"jax": parts, "torch": parts} (torch left out when not installed), parts = name -> {"forward_ms",
    ["forward_backward_ms"]}, for one step of the propagation `shape` (`programs.SHAPE_KEYS`) at H x W.

    Each part is timed as its own program on the same inputs: JAX's factored step (jitted, forward and
    forward+backward; the neighbour search has no backward: its indices carry no gradient) and torch's per-edge
    step; the remainder step - neighbours - gather is the MLPs, softmax and weighted sums. Times in ms.
    """
    import jax
    import jax.numpy as jnp
    from flax import nnx

    from jaxdc.geometry import gather_neighbours
    from jaxdc.model.propagation import Propagation

    case = dict(shape, steps=1, form="factored")
    data = programs.inputs(height, width, case["channels"], 1)
    module = Propagation(programs.model_config(case), rngs=nnx.Rngs(0))
    graphdef, params = nnx.split(module)
    x, d, s, K = (jnp.asarray(data[key]) for key in ("guidance", "depth", "sparse", "K"))
    index = module.neighbours(d, K)[0]
    # The factored step gathers 2 * hidden + 4 channels per edge, from three tables (W_b x of phi, of psi,
    # and [depth, position]); timed here as one table of that width.
    table = jnp.asarray(np.random.default_rng(0).normal(size=(1, height, width, 2 * case["hidden"] + 4)), jnp.float32)

    def step(p, x, d):
        return nnx.merge(graphdef, p).step(x, d, s, K)

    def step_objective(p, x, d):
        x_new, d_new = step(p, x, d)
        return jnp.sum(x_new) + jnp.sum(d_new)

    parts = {
        "neighbours (backproject + window top-k)": (jax.jit(lambda d: module.neighbours(d, K)[:2]), (d,), None),
        # value_and_grad: with grad alone XLA would drop the forward gather (the cotangent does not need it).
        "gather (factored-form tables)": (jax.jit(gather_neighbours), (table, index), jax.jit(jax.value_and_grad(
            lambda t, i: jnp.sum(gather_neighbours(t, i))))),
        WHOLE_STEP: (jax.jit(step), (params, x, d), jax.jit(jax.value_and_grad(step_objective, argnums=(0, 1, 2)))),
    }
    out = {"jax": {}}
    for name, (fwd, args, fwd_bwd) in parts.items():
        entry = {"forward_ms": 1e3 * float(np.median(timed(lambda: jax.block_until_ready(fwd(*args)), repeats)))}
        if fwd_bwd is not None:
            entry["forward_backward_ms"] = 1e3 * float(np.median(
                timed(lambda: jax.block_until_ready(fwd_bwd(*args)), repeats)))
        out["jax"][name] = entry
    try:
        out["torch"] = _torch_breakdown(data, case, repeats)
    except ImportError:
        pass
    for impl in out.values():
        rest = {}
        for mode in ("forward_ms", "forward_backward_ms"):
            used = sum(part.get(mode, part["forward_ms"]) for name, part in impl.items() if name != WHOLE_STEP)
            rest[mode] = impl[WHOLE_STEP][mode] - used
        impl[REST] = rest
    return out


def _torch_breakdown(data: dict, case: dict, repeats: int) -> dict:
    import torch

    from jaxdc.reference.geometry import backproject, gather_neighbours, window_topk_neighbours

    torch.set_num_threads(os.cpu_count())
    module = programs.torch_propagation(dict(case, form="per_edge"))
    x, d, s, K = (torch.tensor(data[key]) for key in ("guidance", "depth", "sparse", "K"))

    def neighbours():
        with torch.no_grad():
            return window_topk_neighbours(backproject(d, K), d > 0, case["k"], case["radius"]).index

    index = neighbours()
    # The per-edge step gathers [x, depth, position]: C + 4 channels.
    table = torch.randn(1, x.shape[1], x.shape[2], case["channels"] + 4)

    def gather(grad: bool):
        values = table.clone().requires_grad_(grad)
        out = gather_neighbours(values, index)
        if grad:
            out.sum().backward()

    def step(grad: bool):
        module.zero_grad(set_to_none=True)
        xs, ds = x.clone().requires_grad_(grad), d.clone().requires_grad_(grad)
        with torch.set_grad_enabled(grad):
            x_new, d_new = module.step(xs, ds, s, K)
            if grad:
                (x_new.sum() + d_new.sum()).backward()

    def ms(fn):
        return 1e3 * float(np.median(timed(fn, repeats)))

    return {"neighbours (backproject + window top-k)": {"forward_ms": ms(neighbours)},
            "gather (per-edge table)": {"forward_ms": ms(lambda: gather(False)),
                                        "forward_backward_ms": ms(lambda: gather(True))},
            WHOLE_STEP: {"forward_ms": ms(lambda: step(False)), "forward_backward_ms": ms(lambda: step(True))}}


def breakdown_markdown(parts: dict, shape: dict, height: int, width: int) -> str:
    shape_text = ", ".join(f"{key}={shape[key]}" for key in programs.SHAPE_KEYS if key != "steps")
    lines = [f"One propagation step at {height}x{width} ({shape_text}; JAX factored, torch per-edge), median ms:",
             "", "| impl | part | forward ms | forward+backward ms |", "| --- | --- | --- | --- |"]
    for impl, entries in parts.items():
        for name, entry in entries.items():
            fb = entry.get("forward_backward_ms")
            lines.append(f"| {impl} | {name} | {entry['forward_ms']:.1f} | {'-' if fb is None else f'{fb:.1f}'} |")
    return "\n".join(lines)
