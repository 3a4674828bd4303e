"""The propagation programs a benchmark case times, their inputs and their FLOP counts.

A case is a JSON-able dict (it travels to a worker process, see `jaxdc.bench.worker`) naming one implementation
of the T-step propagation on one image (batch 1):
  impl "jax" (`jaxdc.model.propagation.Propagation`) or "torch" (`jaxdc.reference`), form "factored" (the JAX
  module's efficient form; in torch the twin `jaxdc.reference.propagation_factored`) or "per_edge" (the literal
  MLPs on every edge; JAX `per_edge=True`, torch `jaxdc.reference.propagation`);
  height, width; the propagation's shape: k, channels (C), hidden (MLP width), layers (MLP layers), radius
  (window), steps (T); optional block_pixels and remat (JAX `ModelConfig` fields); config (a label).
Two modes: "forward" (depths (T, 1, H, W, 1) out; torch under no_grad) and "forward_backward" (the gradient of
sum(w * depths), fixed random w, w.r.t. every parameter, the guidance and D0: what a training step asks).
"""

from __future__ import annotations

import numpy as np

from jaxdc.reference.scene import make_scene

MODES = ("forward", "forward_backward")
FORMS = ("factored", "per_edge")
SHAPE_KEYS = ("k", "channels", "hidden", "layers", "radius", "steps")


def propagation_shape(model) -> dict:
    """The propagation shape (SHAPE_KEYS) of a `ModelConfig`."""
    return {"k": model.num_neighbours, "channels": model.guidance_channels, "hidden": model.mlp_hidden,
            "layers": model.mlp_layers, "radius": model.window_radius, "steps": model.propagation_steps}


def config_propagation(config_name: str) -> dict:
    """The propagation shape (SHAPE_KEYS) of a config of configs/ (e.g. "nyu"), with its name as `config` and its
    JAX row-block size as `block_pixels` (what the JAX rows run; the torch rows have no blocks)."""
    from jaxdc.config import load_config

    model = load_config(config_name).model
    return {"config": config_name, **propagation_shape(model), "block_pixels": model.propagation_block_pixels}


def model_config(case: dict):
    """The `ModelConfig` of a case (fields the case leaves out keep their defaults)."""
    from jaxdc.model.config import ModelConfig

    extra = {"propagation_block_pixels": case["block_pixels"]} if "block_pixels" in case else {}
    return ModelConfig(guidance_channels=case["channels"], mlp_hidden=case["hidden"], mlp_layers=case["layers"],
                       propagation_steps=case["steps"], num_neighbours=case["k"], window_radius=case["radius"],
                       remat=case.get("remat", False), **extra)


def inputs(height: int, width: int, channels: int, steps: int) -> dict:
    """Batch-1 propagation inputs (numpy float32) from the parity scene generator, and the objective weights:
    guidance (1, H, W, C), depth, sparse (1, H, W, 1) metres, K (1, 3, 3), w (T, 1, H, W, 1)."""
    rng = np.random.default_rng(0)
    scene = make_scene(0, 1, height, width, adjacent=1)
    return {"guidance": rng.normal(size=(1, height, width, channels)).astype(np.float32),
            "depth": scene["depth"], "sparse": scene["sparse"], "K": scene["K"],
            "w": rng.normal(size=(steps, 1, height, width, 1)).astype(np.float32)}


def jax_programs(case: dict, data: dict) -> dict:
    """mode -> (jitted function, args) of the JAX module in the case's form."""
    import jax
    import jax.numpy as jnp
    from flax import nnx

    from jaxdc.model.propagation import Propagation

    graphdef, params = nnx.split(Propagation(model_config(case), rngs=nnx.Rngs(0)))
    per_edge = case["form"] == "per_edge"

    def forward(params, guidance, depth, sparse, K):
        return nnx.merge(graphdef, params)(guidance, depth, sparse, K, per_edge=per_edge)

    def objective(params, guidance, depth, sparse, K, w):
        return jnp.sum(forward(params, guidance, depth, sparse, K) * w)

    args = tuple(jnp.asarray(data[key]) for key in ("guidance", "depth", "sparse", "K"))
    return {"forward": (jax.jit(forward), (params,) + args),
            "forward_backward": (jax.jit(jax.grad(objective, argnums=(0, 1, 2))),
                                 (params,) + args + (jnp.asarray(data["w"]),))}


def cost_flops(lowered) -> float:
    """The FLOPs XLA's cost analysis counts in a lowered (or compiled) program."""
    cost = lowered.cost_analysis()
    if isinstance(cost, (list, tuple)):  # older JAX returned one dict per device program
        cost = cost[0]
    return float(cost.get("flops", 0.0)) if cost else 0.0


def program_flops(case: dict, data: dict) -> dict:
    """mode -> FLOPs of the case's algorithm (its form) over case["steps"] steps, counted by XLA in the JAX program.

    The torch implementation of a form runs the same maths, so the same count is its FLOPs: the factored and the
    per-edge forms differ in FLOPs, the implementations of one form do not. Both forms skip the last step's
    feature update, which nothing uses (JAX: dead code XLA drops; torch: skipped explicitly).
    XLA's cost analysis counts the body of a loop once. The propagation runs T - 1 steps in a lax.scan and the
    last step on its own, so this lowers the one- and two-step programs in one row block (no lax.map over
    blocks; the same maths), which have no loop over steps, and extrapolates:
    flops(T) = flops(2) + (T - 2) * (flops(2) - flops(1)).
    XLA counts dots and elementwise arithmetic; gathers, scatters and top-k move data and count (almost) nothing.
    """
    def count(steps: int) -> dict:
        programs = jax_programs(dict(case, steps=steps, block_pixels=case["height"] * case["width"]),
                                dict(data, w=data["w"][:steps]))
        return {mode: cost_flops(fn.lower(*args)) for mode, (fn, args) in programs.items()}

    one = count(1)
    if case["steps"] == 1:
        return one
    two = count(2)
    return {mode: two[mode] + (case["steps"] - 2) * (two[mode] - one[mode]) for mode in one}


def torch_propagation(case: dict):
    """The torch module of the case's form (factored twin or per-edge reference), torch's default initialisation."""
    from jaxdc.reference.propagation import Propagation
    from jaxdc.reference.propagation_factored import FactoredPropagation

    return (FactoredPropagation if case["form"] == "factored" else Propagation).from_config(model_config(case))
