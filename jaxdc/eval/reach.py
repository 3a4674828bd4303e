"""Neighbour reach: the best depth one propagation step could write, given its neighbour set.

A propagation step writes d_i' = beta_ii d_i + sum_j beta_ij d_j over i and its neighbours N(i), with weights
beta >= 0 that sum to 1 (a softmax, `jaxdc.model.propagation`): a convex combination. So whatever the attention
learns, d_i' lies in [lo_i, hi_i], the smallest and largest depth among i and its valid neighbours, and the
closest to the true depth g_i it can write is

    best_i = clip(g_i, lo_i, hi_i)   (metres).

Scored like a prediction, best_i gives the error of an ideal attention: a lower bound on the error of any
step from that depth with that neighbour set. Comparing the bound between neighbour sets on the same input
depth says whether the neighbour rule or the attention limits what propagation can repair.

T steps reach further, each from the last one's depth. `greedy_steps_depth` repeats the best step T times, each
from the previous one's output (the 3-D sets re-chosen on it, as the network does, and the sparse points
re-inserted when the model does): a sequence of convex steps, so some attention can make it (up to a softmax's
strictly positive weights), and its error is one that T ideal steps reach. Unlike the one-step row it is not a
lower bound: a step that leaves a pixel off its own best value can open a better range to a pixel downstream.
Per pixel it is never worse than the previous step (a pixel's own depth is always in its range).

Neighbour sets (`neighbour_sets`), all chosen from the same (2r+1)^2 - 1 window candidates of the model:
  "3-D k=<k>"   the propagation's rule: the k candidates nearest in 3-D to the back-projected depth;
  "3-D k=<k>, <m> fixed"  for a model with `model.fixed_neighbours` = m: its rule, the m candidates nearest in the
                image and the k - m others nearest in 3-D;
  "2-D k=<k>"   the ablation's rule: the k candidates nearest in the image (a fixed pattern);
  "window"      every candidate (the union both choose from).
"""

from __future__ import annotations

import functools
from typing import Any, Callable, Iterable

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxdc.eval.edge_errors import ErrorKinds
from jaxdc.eval.metrics import EdgeBand, MetricAccumulator, Protocol
from jaxdc.geometry import backproject, gather_neighbours, topk_neighbours_2d, topk_neighbours_3d
from jaxdc.model.diagnostics import propagation_input

INPUT_LABEL = "propagation input (D0, sparse re-inserted)"
TRAINED_STEP_LABEL = "trained step 1"
WINDOW_LABEL = "window"
REACH_METRICS = ("rmse", "mae", "edge_rmse", "edge_mae", "rest_rmse", "rest_mae")  # the table's columns


def set_label(perception_3d: bool, k: int, fixed: int = 0) -> str:
    """The label of the k nearest in 3-D (the propagation's rule) or in the image (the ablation's); fixed > 0: the
    3-D set with that many image-nearest slots fixed (`model.fixed_neighbours`)."""
    return f"{'3-D' if perception_3d else '2-D'} k={k}" + (f", {fixed} fixed" if perception_3d and fixed else "")


def best_step_depth(depth: jax.Array, gt: jax.Array, index: jax.Array, valid: jax.Array) -> jax.Array:
    """The depth (N, H, W, 1) in metres closest to gt that one convex step can write (module docstring).

    Args:
      depth: (N, H, W, 1) the step's input depth, metres.
      gt: (N, H, W, 1) true depth, metres (0 = none: the input depth is kept there, and is not scored).
      index: (N or 1, H, W, k) int flat neighbour indices; valid: (N or 1, H, W, k) bool.
    """
    values = gather_neighbours(depth, index)[..., 0]  # (N, H, W, k)
    valid = jnp.broadcast_to(valid, values.shape)
    lo = jnp.minimum(depth[..., 0], jnp.min(jnp.where(valid, values, jnp.inf), axis=-1))
    hi = jnp.maximum(depth[..., 0], jnp.max(jnp.where(valid, values, -jnp.inf), axis=-1))
    return jnp.where(gt > 0, jnp.clip(gt[..., 0], lo, hi)[..., None], depth)


def greedy_steps_depth(depth: jax.Array, gt: jax.Array, steps: int, choose: Callable[[jax.Array], tuple],
                       insert_sparse: Callable[[jax.Array], jax.Array] = lambda d: d) -> jax.Array:
    """The best step repeated `steps` times, each from the previous output (module docstring), metres.

    depth, gt: (N, H, W, 1) as in `best_step_depth`; choose: depth -> (index, valid) of the neighbour set on that
    depth (re-chosen every step); insert_sparse: what the model does to each step's output (default: nothing).
    """
    for _ in range(steps):
        depth = insert_sparse(best_step_depth(depth, gt, *choose(depth)))
    return depth


def neighbour_sets(depth: jax.Array, K: jax.Array, ks: Iterable[int], radius: int, dilation: int = 1,
                   fixed: int = 0) -> dict[str, tuple[jax.Array, jax.Array]]:
    """{label: (index, valid)} of every set in the module docstring on depth (N, H, W, 1) metres, K (N, 3, 3):
    3-D k nearest for each k in ks (and, when fixed > 0, the same with `fixed` image-nearest slots fixed, as a
    model with `model.fixed_neighbours` chooses them), 2-D k nearest for each k, then the whole window."""
    height, width = depth.shape[1:3]
    points, has_depth = backproject(depth, K), depth > 0
    sets = {}
    for k in ks:
        nbrs = topk_neighbours_3d(points, has_depth, k, radius, dilation)
        sets[set_label(True, k)] = (nbrs.index, nbrs.valid)
    for k in ks if fixed else ():
        nbrs = topk_neighbours_3d(points, has_depth, k, radius, dilation, min(fixed, k))
        sets[set_label(True, k, fixed)] = (nbrs.index, nbrs.valid)
    for k in ks:
        nbrs = topk_neighbours_2d(height, width, k, radius, dilation)
        sets[set_label(False, k)] = (nbrs.index, nbrs.valid)
    window = topk_neighbours_2d(height, width, (2 * radius + 1) ** 2 - 1, radius, dilation)
    sets[WINDOW_LABEL] = (window.index, window.valid)
    return sets


@functools.partial(jax.jit, static_argnums=(0, 6, 7))
def _reach_depths(graphdef, state, rgb, sparse, K, gt, ks, fixed):
    model = nnx.merge(graphdef, state)
    x, depth = propagation_input(model, rgb, sparse)
    propagation = model.propagation
    steps = propagation.steps
    trained = propagation(x, depth, sparse, K)
    depths = {INPUT_LABEL: depth, TRAINED_STEP_LABEL: trained[0]}
    if steps > 1:
        depths[trained_label(steps)] = trained[-1]

    sets = functools.partial(neighbour_sets, K=K, ks=ks, radius=propagation.radius, dilation=propagation.dilation,
                             fixed=fixed)
    on_input = sets(depth)
    for label, (index, valid) in on_input.items():
        depths[best_label(label)] = best_step_depth(depth, gt, index, valid)
    if steps > 1:  # each step re-chooses every set; XLA drops the ones a label does not use
        insert = lambda d: propagation.insert_sparse(d, sparse)  # noqa: E731
        for label in on_input:
            choose = lambda d, label=label: sets(d)[label]  # noqa: E731
            depths[greedy_label(label, steps)] = greedy_steps_depth(depth, gt, steps, choose, insert)
    return depths


def best_label(neighbour_set: str) -> str:
    """The row label of a neighbour set's best step."""
    return f"best step 1, {neighbour_set}"


def trained_label(steps: int) -> str:
    """The row label of the network's prediction, its last of `steps` steps."""
    return f"trained, all {steps} steps (the prediction)"


def greedy_label(neighbour_set: str, steps: int) -> str:
    """The row label of a neighbour set's best step repeated `steps` times (`greedy_steps_depth`)."""
    return f"greedy ideal {steps} steps, {neighbour_set}"


def set_labels(ks: Iterable[int], fixed: int = 0) -> list[str]:
    """The labels of the sets of `neighbour_sets`, in its order: 3-D k nearest for each k, (with fixed > 0 the same
    with fixed slots,) 2-D k nearest for each k, the window."""
    ks = tuple(ks)
    hybrid = [set_label(True, k, fixed) for k in ks] if fixed else []
    return [set_label(True, k) for k in ks] + hybrid + [set_label(False, k) for k in ks] + [WINDOW_LABEL]


def row_labels(ks: tuple[int, ...], steps: int = 1, fixed: int = 0) -> list[str]:
    """The rows of `reach_scores`, in table order: input, trained step 1, (the prediction,) the best step 1 of each
    set of `neighbour_sets`, then (when steps > 1) the greedy `steps` steps of each set."""
    sets = set_labels(ks, fixed)
    rows = [INPUT_LABEL, TRAINED_STEP_LABEL] + ([trained_label(steps)] if steps > 1 else [])
    rows += [best_label(label) for label in sets]
    return rows + ([greedy_label(label, steps) for label in sets] if steps > 1 else [])


def kind_labels(own_set: str, counterpart_set: str, steps: int) -> list[str]:
    """The rows scored per kind of error: the input (the kinds are judged on it), the network's prediction, and
    what T ideal steps reach over its own set, over the same k in the other dimension and over the window (one
    best step when T = 1)."""
    reached = (lambda label: greedy_label(label, steps)) if steps > 1 else best_label
    prediction = trained_label(steps) if steps > 1 else TRAINED_STEP_LABEL
    return [INPUT_LABEL, prediction] + [reached(label) for label in (own_set, counterpart_set, WINDOW_LABEL)]


def model_fixed_neighbours(propagation) -> int:
    """The fixed image-nearest slots of a propagation's 3-D set (`model.fixed_neighbours`; 0 for the 2-D set)."""
    return propagation.fixed if propagation.perception_3d else 0


def reach_scores(model: nnx.Module, batches: Iterable[dict[str, np.ndarray]], protocol: Protocol,
                 band: EdgeBand, ks: tuple[int, ...], kinds: ErrorKinds | None = None
                 ) -> dict[str, MetricAccumulator]:
    """Scores of the rows of `row_labels` (the model's T steps) over the batches.

    model: a `DepthCompletionNet`; batches as `jaxdc.data.pipeline.make_eval_batches` yields them (rows with
    index -1 are padding and not scored); ks: the k of the 3-D and 2-D sets; kinds: when given, also fed the
    rows it names (`jaxdc.eval.edge_errors`). Returns {row label: accumulator}.
    """
    graphdef, state = nnx.split(model)
    fixed = model_fixed_neighbours(model.propagation)
    labels = row_labels(tuple(ks), model.propagation.steps, fixed)
    scores = {label: MetricAccumulator(protocol, band) for label in labels}
    for batch in batches:
        n = int(np.sum(np.asarray(batch["index"]) >= 0))
        inputs = (jnp.asarray(batch[key], jnp.float32) for key in ("rgb", "sparse", "K", "gt"))
        depths = _reach_depths(graphdef, state, *inputs, tuple(ks), fixed)
        for label, acc in scores.items():
            acc.add_batch(np.asarray(depths[label])[:n], batch["gt"][:n])
        if kinds is not None:
            kinds.add_batch({label: np.asarray(depths[label])[:n] for label in kinds.labels}, batch["gt"][:n])
    return scores


def reach_markdown(record: dict[str, Any]) -> str:
    """The rows of a reach record (`jaxdc.workflows.neighbour_reach`) as a Markdown table, with its caption."""
    unit = record["protocol"]["depth_unit"]
    header = ["Depth"] + [f"{name.replace('_', ' ')} [{unit}]" for name in REACH_METRICS]
    lines = [f"### Neighbour reach: {record['network']} on {record['data']} ({record['split']})", "",
             f"{record['num_images']} images, {record['sparsity']} sparse points; {record['edge_band']}. "
             "'best step 1' rows: the best depth any attention could write in one step with that neighbour "
             "set (jaxdc/eval/reach.py); lower than the input = room for propagation to repair. 'greedy ideal' "
             "rows: that best step repeated, each from the last one's output (reached by some attention, not "
             f"a bound). The network propagates over the {record['own_set']} set in {record['steps']} steps.", "",
             "| " + " | ".join(header) + " |", "|" + " --- |" + " ---: |" * len(REACH_METRICS)]
    for row in record["rows"]:  # metrics are in the protocol's units already (`jaxdc.eval.metrics`)
        cells = [f"{row['metrics'][name]:.4f}" if name in row["metrics"] else "–" for name in REACH_METRICS]
        lines.append("| " + " | ".join([row["depth"]] + cells) + " |")
    return "\n".join(lines) + "\n"
