"""Neighbour reach: the best depth one propagation step could write, given its neighbour set.

A propagation step writes d_i' = beta_ii d_i + sum_j beta_ij d_j over i and its neighbours N(i), with weights
beta >= 0 that sum to 1 (a softmax, `jaxdc.model.propagation`): a convex combination. So whatever the attention
learns, d_i' lies in [lo_i, hi_i], the smallest and largest depth among i and its valid neighbours, and the
closest to the true depth g_i it can write is

    best_i = clip(g_i, lo_i, hi_i)   (metres).

Scored like a prediction, best_i gives the error of an ideal attention: a lower bound on the error of any
step from that depth with that neighbour set (T steps reach further, each from the last one's depth; this
bounds one step). Comparing the bound between neighbour sets on the same input depth says whether the
neighbour rule or the attention limits what propagation can repair.

Neighbour sets (`neighbour_sets`), all chosen from the same (2r+1)^2 - 1 window candidates of the model:
  "3-D k=<k>"   the propagation's rule: the k candidates nearest in 3-D to the back-projected depth;
  "2-D k=<k>"   the ablation's rule: the k candidates nearest in the image (a fixed pattern);
  "window"      every candidate (the union both choose from).
"""

from __future__ import annotations

import functools
from typing import Any, Iterable

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxdc.eval.metrics import EdgeBand, MetricAccumulator, Protocol
from jaxdc.geometry import backproject, gather_neighbours, topk_neighbours_2d, topk_neighbours_3d
from jaxdc.model.diagnostics import propagation_input

INPUT_LABEL = "propagation input (D0, sparse re-inserted)"
TRAINED_STEP_LABEL = "trained step 1"
WINDOW_LABEL = "window"
REACH_METRICS = ("rmse", "mae", "edge_rmse", "edge_mae", "rest_rmse", "rest_mae")  # the table's columns


def set_label(perception_3d: bool, k: int) -> str:
    """The label of the k nearest in 3-D (the propagation's rule) or in the image (the ablation's)."""
    return f"{'3-D' if perception_3d else '2-D'} k={k}"


def best_step_depth(depth: jax.Array, gt: jax.Array, index: jax.Array, valid: jax.Array) -> jax.Array:
    """The depth (N, H, W, 1) in metres closest to gt that one convex step can write (module docstring).

    Args:
      depth: (N, H, W, 1) the step's input depth, metres.
      gt: (N, H, W, 1) true depth, metres (0 = none: the result there is lo, and is not scored).
      index: (N or 1, H, W, k) int flat neighbour indices; valid: (N or 1, H, W, k) bool.
    """
    values = gather_neighbours(depth, index)[..., 0]  # (N, H, W, k)
    valid = jnp.broadcast_to(valid, values.shape)
    lo = jnp.minimum(depth[..., 0], jnp.min(jnp.where(valid, values, jnp.inf), axis=-1))
    hi = jnp.maximum(depth[..., 0], jnp.max(jnp.where(valid, values, -jnp.inf), axis=-1))
    return jnp.clip(gt[..., 0], lo, hi)[..., None]


def neighbour_sets(depth: jax.Array, K: jax.Array, ks: Iterable[int], radius: int, dilation: int = 1
                   ) -> dict[str, tuple[jax.Array, jax.Array]]:
    """{label: (index, valid)} of every set in the module docstring on depth (N, H, W, 1) metres, K (N, 3, 3):
    3-D and 2-D k nearest for each k in ks, then the whole window."""
    height, width = depth.shape[1:3]
    points, has_depth = backproject(depth, K), depth > 0
    sets = {}
    for k in ks:
        nbrs = topk_neighbours_3d(points, has_depth, k, radius, dilation)
        sets[set_label(True, k)] = (nbrs.index, nbrs.valid)
    for k in ks:
        nbrs = topk_neighbours_2d(height, width, k, radius, dilation)
        sets[set_label(False, k)] = (nbrs.index, nbrs.valid)
    window = topk_neighbours_2d(height, width, (2 * radius + 1) ** 2 - 1, radius, dilation)
    sets[WINDOW_LABEL] = (window.index, window.valid)
    return sets


@functools.partial(jax.jit, static_argnums=(0, 6))
def _reach_depths(graphdef, state, rgb, sparse, K, gt, ks):
    model = nnx.merge(graphdef, state)
    x, depth = propagation_input(model, rgb, sparse)
    propagation = model.propagation
    _, trained = propagation.step(x, depth, sparse, K)
    depths = {INPUT_LABEL: depth, TRAINED_STEP_LABEL: trained}
    for label, (index, valid) in neighbour_sets(depth, K, ks, propagation.radius, propagation.dilation).items():
        depths[best_label(label)] = best_step_depth(depth, gt, index, valid)
    return depths


def best_label(neighbour_set: str) -> str:
    """The row label of a neighbour set's best step."""
    return f"best step 1, {neighbour_set}"


def row_labels(ks: tuple[int, ...]) -> list[str]:
    """The rows of `reach_scores`, in table order: input, trained step, then the sets of `neighbour_sets`."""
    sets = [set_label(True, k) for k in ks] + [set_label(False, k) for k in ks] + [WINDOW_LABEL]
    return [INPUT_LABEL, TRAINED_STEP_LABEL] + [best_label(label) for label in sets]


def reach_scores(model: nnx.Module, batches: Iterable[dict[str, np.ndarray]], protocol: Protocol,
                 band: EdgeBand, ks: tuple[int, ...]) -> dict[str, MetricAccumulator]:
    """Scores of the propagation input, the trained first step and each set's best step over the batches.

    model: a `DepthCompletionNet`; batches as `jaxdc.data.pipeline.make_eval_batches` yields them (rows with
    index -1 are padding and not scored); ks: the k of the 3-D and 2-D sets. Returns {row label: accumulator}.
    """
    graphdef, state = nnx.split(model)
    scores = {label: MetricAccumulator(protocol, band) for label in row_labels(tuple(ks))}
    for batch in batches:
        n = int(np.sum(np.asarray(batch["index"]) >= 0))
        inputs = (jnp.asarray(batch[key], jnp.float32) for key in ("rgb", "sparse", "K", "gt"))
        depths = _reach_depths(graphdef, state, *inputs, tuple(ks))
        for label, acc in scores.items():
            acc.add_batch(np.asarray(depths[label])[:n], batch["gt"][:n])
    return scores


def reach_markdown(record: dict[str, Any]) -> str:
    """The rows of a reach record (`jaxdc.workflows.neighbour_reach`) as a Markdown table, with its caption."""
    unit = record["protocol"]["depth_unit"]
    header = ["Depth"] + [f"{name.replace('_', ' ')} [{unit}]" for name in REACH_METRICS]
    lines = [f"### Neighbour reach: {record['network']} on {record['data']} ({record['split']})", "",
             f"{record['num_images']} images, {record['sparsity']} sparse points; {record['edge_band']}. "
             "'best step 1' rows: the best depth any attention could write in one step with that neighbour "
             "set (jaxdc/eval/reach.py); lower than the input = room for propagation to repair. The network "
             f"propagates over the {record['own_set']} set.", "",
             "| " + " | ".join(header) + " |", "|" + " --- |" + " ---: |" * len(REACH_METRICS)]
    for row in record["rows"]:  # metrics are in the protocol's units already (`jaxdc.eval.metrics`)
        cells = [f"{row['metrics'][name]:.4f}" if name in row["metrics"] else "–" for name in REACH_METRICS]
        lines.append("| " + " | ".join([row["depth"]] + cells) + " |")
    return "\n".join(lines) + "\n"
