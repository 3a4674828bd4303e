"""Propagation diagnostics: how much each step changes the depth, and how the attention is spread.

For a trained network and a batch, per image and per propagation step t = 1 .. T:

    change_m     mean over pixels of |d_t - d_{t-1}| (metres), d_0 = the propagation's input: D0 with the
                 sparse measurements re-inserted when `model.replace_sparse` (what step 1 starts from);
    self_weight  mean over pixels of the self weight beta_ii;
    entropy      mean over pixels of -sum_j beta_ij log beta_ij over the self slot and the valid neighbour
                 slots (nats). Uniform weights over s slots give log s (log 9 = 2.197 for k = 8), one-hot 0.

The steps are re-run outside the network's forward pass: the encoder-decoder once, then each step with
`Propagation.step(..., per_edge=True)` (the literal per-edge form, equal to the efficient one) and
`Propagation.attention_weights` on the same (features, depth). So the diagnostics see the model's own
intermediate depths (they equal its `depths` output) while the jitted train step is unchanged and pays
nothing for them; they cost one extra per-edge forward pass where they are called (training log steps,
`jaxdc eval`). The network sees the sparse input as given (no training hold-out).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx
from jax.scipy.special import xlogy

from jaxdc.model.network import DepthCompletionNet, check_inputs

DIAGNOSTIC_NAMES = ("change_m", "self_weight", "entropy")  # per-step quantities (module docstring)


def attention_entropy(beta: jax.Array, mask: jax.Array) -> jax.Array:
    """-sum_j beta_j log beta_j over the slots where `mask` is true, in nats: beta, mask (..., S) -> (...).

    A weight of exactly 0 counts 0 (the limit of b log b), whether its slot is masked or a valid slot whose
    softmax weight underflowed: a trained attention does push some weights below float32's range.
    """
    return -jnp.sum(jnp.where(mask, xlogy(beta, beta), 0.0), axis=-1)


def propagation_input(model: DepthCompletionNet, rgb: jax.Array, sparse: jax.Array) -> tuple[jax.Array, jax.Array]:
    """What the first propagation step starts from: (guidance x (N,H,W,C), C + 4 with image_guidance; depth
    (N,H,W,1) metres), the depth being D0 with the sparse measurements re-inserted when `model.replace_sparse`."""
    d0, x = model.initial_depth_and_guidance(rgb, sparse)
    return x, model.propagation.insert_sparse(d0, sparse)


def propagation_diagnostics(model: DepthCompletionNet, rgb: jax.Array, sparse: jax.Array, K: jax.Array
                            ) -> dict[str, jax.Array]:
    """The diagnostics of one batch (module docstring).

    Args:
      model: the network; rgb (N,H,W,3) in [0,1], sparse (N,H,W,1) metres (0 = none), K (N,3,3).
    Returns:
      {name: (N, T) float32} for every name in DIAGNOSTIC_NAMES, and depths (T, N, H, W, 1) metres: the
      re-run steps' depths.
    """
    check_inputs(rgb, sparse, K)
    x, depth = propagation_input(model, rgb, sparse)
    propagation = model.propagation
    per_step = {name: [] for name in DIAGNOSTIC_NAMES}
    depths = []
    for _ in range(propagation.steps):
        beta, mask = propagation.attention_weights(x, depth, K)
        x, new_depth = propagation.step(x, depth, sparse, K, per_edge=True)
        entropy = attention_entropy(beta, mask)
        per_step["change_m"].append(jnp.mean(jnp.abs(new_depth - depth), axis=(1, 2, 3)))
        per_step["self_weight"].append(jnp.mean(beta[..., 0], axis=(1, 2)))
        per_step["entropy"].append(jnp.mean(entropy, axis=(1, 2)))
        depths.append(new_depth)
        depth = new_depth
    result = {name: jnp.stack(values, axis=1) for name, values in per_step.items()}
    result["depths"] = jnp.stack(depths)
    return result


@functools.partial(jax.jit, static_argnums=0)
def _diagnose(graphdef, state, rgb, sparse, K):
    # Keyed on the graphdef like `jaxdc.eval.evaluate._forward`: one compilation per architecture and shape.
    values = propagation_diagnostics(nnx.merge(graphdef, state), rgb, sparse, K)
    values.pop("depths")  # not needed by callers of `diagnose`: never copied to the host
    return values


def diagnose(model: DepthCompletionNet, rgb, sparse, K) -> dict[str, np.ndarray]:
    """`propagation_diagnostics` jitted, without the depths: {name: (N, T) numpy float32}."""
    graphdef, state = nnx.split(model)
    values = _diagnose(graphdef, state, jnp.asarray(rgb, jnp.float32), jnp.asarray(sparse, jnp.float32),
                       jnp.asarray(K, jnp.float32))
    return {name: np.asarray(value) for name, value in values.items()}


def log_record(values: dict[str, np.ndarray]) -> dict[str, float]:
    """Flat metrics-line fields from `diagnose`'s output: `prop<t>_<name>` (t from 1), the mean over images."""
    return {f"prop{t + 1}_{name}": float(np.mean(values[name][:, t]))
            for name in DIAGNOSTIC_NAMES for t in range(values[name].shape[1])}
