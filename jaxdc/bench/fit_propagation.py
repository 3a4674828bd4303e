"""A propagation trained alone on the true depth: the training loop of the learnability controls (`benchmarks/`).

Only the propagation's parameters (psi, phi) are trained, on the mean squared error of its last step's depth over
the valid true-depth pixels, with Adam; its inputs (guidance, input depth, sparse points, intrinsics) stay fixed.
So a control asks only whether the propagation's parameterisation can fit a repair from what it is given.
Inputs are dicts {"guidance": (N, H, W, C), "depth": (N, H, W, 1) metres, "sparse": (N, H, W, 1) metres (0 = none),
"K": (N, 3, 3)}, the arguments of `Propagation.__call__`.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import optax
from flax import nnx

from jaxdc.model.propagation import Propagation

INPUT_KEYS = ("guidance", "depth", "sparse", "K")  # the arguments of Propagation.__call__, in order


@functools.partial(jax.jit, static_argnums=0)
def _final(graphdef, params, inputs: dict) -> jax.Array:
    return nnx.merge(graphdef, params)(*(inputs[key] for key in INPUT_KEYS))[-1]


def final_depth(propagation: Propagation, inputs: dict) -> jax.Array:
    """The last step's depth (N, H, W, 1) metres of `propagation` on `inputs` (module docstring), jitted."""
    return _final(*nnx.split(propagation), inputs)


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _adam_step(graphdef, learning_rate: float, count: int, params, opt_state, inputs: dict, gt: jax.Array,
               valid: jax.Array):
    """One Adam step on the masked MSE (sum over `count` valid pixels) of the last step's depth. Module-level,
    keyed on the graphdef, the learning rate and the count, so that every fit of a propagation of the same
    structure and shapes shares one compiled program (a control fits a dozen variants)."""

    def loss_of(params):
        depth = _final(graphdef, params, inputs)
        return jnp.sum(jnp.where(valid, (depth - gt) ** 2, 0.0)) / count

    loss, grads = jax.value_and_grad(loss_of)(params)
    updates, opt_state = optax.adam(learning_rate).update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state, loss


def fit_to_truth(propagation: Propagation, inputs: dict, gt: jax.Array, valid: jax.Array, steps: int,
                 learning_rate: float) -> tuple[Propagation, list[float]]:
    """Adam on the masked MSE of the last step (module docstring), `steps` full-batch steps.

    propagation: the starting parameters (left as they are); gt: (N, H, W, 1) true depth, metres; valid:
    (N, H, W, 1) bool, the pixels the loss counts. Returns (the trained propagation, the loss before each step).
    """
    graphdef, params = nnx.split(propagation)
    count = max(int(jnp.sum(valid)), 1)
    opt_state, losses = optax.adam(learning_rate).init(params), []
    for _ in range(steps):
        params, opt_state, loss = _adam_step(graphdef, learning_rate, count, params, opt_state, inputs, gt, valid)
        losses.append(float(loss))
    return nnx.merge(graphdef, params), losses
