"""`jaxdc reach`: how much of a trained network's D0 error propagation could repair, per neighbour set.

For one checkpoint and one split it scores, over the split's images (the eval batches of `jaxdc eval`, same
sparse draws): the propagation's input (D0 with the sparse points re-inserted), the trained first step, the
network's prediction (its last of T steps), and for each neighbour set of `jaxdc.eval.reach` the best depth any
attention could write in one step from that input, and that best step repeated T times (greedy, each from the
last one's output: what T ideal steps reach). A second table sorts the input's error, in the edge band and in the
rest, into kinds judged against the true depths of each pixel's window (`jaxdc.eval.edge_errors`: right surface,
other surface, between, beyond) and gives the share and the RMSE of each kind before and after the network's
steps and T ideal steps over its own set, the same k in the other dimension and the window.
Writes `<out>/reach.json` (settings, every row's metrics, the kinds) and `<out>/reach.md` (both tables); refuses
an `--out` that holds them unless `--overwrite`.
"""

from __future__ import annotations

import dataclasses
import json
import os

from jaxdc.errors import ConfigError, refuse_existing
from jaxdc.eval.evaluate import data_setting, json_safe
from jaxdc.eval.metrics import EdgeBand
from jaxdc.eval.edge_errors import ErrorKinds, error_kinds_markdown
from jaxdc.eval.reach import kind_labels, reach_markdown, reach_scores, set_label
from jaxdc.workflows.evaluate_checkpoints import load_networks


def reach_paths(out: str | os.PathLike) -> tuple[str, str]:
    """The two files `run_reach` writes into `out`: (reach.json, reach.md)."""
    return os.path.join(out, "reach.json"), os.path.join(out, "reach.md")


def run_reach(checkpoint: str, data: str, out: str, ks: tuple[int, ...] | None = None, sparsity: int | None = None,
              split: str | None = None, tolerance: float | None = None, overwrite: bool = False
              ) -> tuple[str, str]:
    """The study of the module docstring; returns the paths written.

    ks: the k of the 3-D and 2-D sets (default: the model's k and twice it, at most the window's candidates; the
      model's k is added when missing, so that its own set is a row);
    sparsity: sparse points per image (default: the checkpoint's first eval sparsity); split: default the
    checkpoint's eval split.
    """
    from jaxdc.data.pipeline import make_eval_batches

    paths = reach_paths(out)
    if not overwrite:
        refuse_existing(paths)
    net = load_networks([checkpoint])[0]
    model_config = net.config.model
    candidates = (2 * model_config.window_radius + 1) ** 2 - 1
    k = model_config.num_neighbours
    ks = tuple(ks) if ks else tuple(dict.fromkeys((k, min(2 * k, candidates))))
    ks = ks if k in ks else (k,) + ks  # the network's own set is always a row
    if not all(1 <= value <= candidates for value in ks):
        raise ConfigError(f"--k {','.join(map(str, ks))}: each must be 1 .. {candidates} (the window's candidates)")
    config, protocol = data_setting(net.config, data)
    split = split or config.eval.split
    sparsity = sparsity or config.eval.sparsity[0]
    band = EdgeBand(config.eval.edge_threshold, config.eval.edge_band_px)
    tolerance = band.threshold / 2 if tolerance is None else tolerance
    if not 0 < tolerance < 1:
        raise ConfigError(f"--tolerance {tolerance:g}: must lie strictly between 0 and 1 (relative to the true depth)")
    own_set = set_label(model_config.perception_3d, k, model_config.fixed_neighbours)
    kinds = ErrorKinds(protocol, band, model_config.window_radius, model_config.window_dilation, tolerance,
                       kind_labels(own_set, set_label(not model_config.perception_3d, k),
                                   model_config.propagation_steps))
    batches = make_eval_batches(config, data, split, sparsity)
    scores = reach_scores(net.model, batches, protocol, band, ks, kinds)
    record = {
        "network": net.label, "checkpoint": net.checkpoint, "data": os.fspath(data),
        "dataset": config.data.dataset, "split": split, "sparsity": sparsity, "ks": list(ks),
        "own_set": own_set,  # the one the network propagates over
        "steps": model_config.propagation_steps,
        "window_radius": model_config.window_radius, "window_dilation": model_config.window_dilation,
        "protocol": dataclasses.asdict(protocol), "edge_band": band.describe(),
        "num_images": next(iter(scores.values())).count,
        "rows": [{"depth": label, "metrics": acc.mean()} for label, acc in scores.items()],
        "error_kinds": kinds.record(),
    }
    os.makedirs(out, exist_ok=True)
    with open(paths[0], "w") as f:
        json.dump(json_safe(record), f, indent=2, sort_keys=True, allow_nan=False)
    with open(paths[1], "w") as f:
        f.write(reach_markdown(record) + "\n" + error_kinds_markdown(record["error_kinds"], protocol.depth_unit))
    return paths
