"""`jaxdc eval`: trained checkpoints and the classical baselines on one split -> results and tables.

Loading a checkpoint needs the training layer (`jaxdc.train.checkpoint.load_model`), which the
evaluation library (`jaxdc.eval`) must not import; this module joins the two. What is evaluated and
how is `jaxdc.eval.evaluate`'s.
"""

from __future__ import annotations

import os

from jaxdc.config import Config
from jaxdc.errors import refuse_existing
from jaxdc.eval.evaluate import Network, evaluate_networks, network_label, result_paths, write_results
from jaxdc.pretrained import recorded_path, shipped_label, shipped_name


def _labels(paths: list[str], configs: list[Config]) -> list[str]:
    """Row labels: `shipped_label` for a shipped model; of the others, "Ours" for one checkpoint, else the
    config names, or the folder names if those repeat."""
    shipped = [shipped_name(p) for p in paths]
    others = [(p, c) for p, c, name in zip(paths, configs, shipped) if name is None]
    names = [c.name for _, c in others]
    if len(others) == 1:
        names = ["Ours"]
    elif len(set(names)) != len(names):
        names = [os.path.basename(os.path.normpath(p)) for p, _ in others]
    named = iter(names)
    return [next(named) if name is None else shipped_label(name) for name in shipped]


def load_networks(checkpoints: list[str]) -> list[Network]:
    """Loads each checkpoint (a training checkpoint or a model file) with `jaxdc.train.checkpoint.load_model`."""
    from jaxdc.train.checkpoint import load_model

    loaded = [load_model(path) for path in checkpoints]
    labels = _labels(list(checkpoints), [config for _, config in loaded])
    return [Network(network_label(label, config), config, model, recorded_path(path))
            for label, (model, config), path in zip(labels, loaded, checkpoints)]


def run_eval_command(checkpoints: list[str], data: str, protocol: str | None = None,
                     sparsity: tuple[int, ...] | None = None, split: str | None = None, out: str = "eval",
                     dataset: str | None = None, variant: str | None = None, overwrite: bool = False) -> int:
    """The `jaxdc eval` command: evaluate, write results.json + tables.md, print the tables.

    dataset: the data's kind (None = detected from `data`); variant: VOID-layout sparse lists to evaluate;
    overwrite: replace results of an earlier evaluation in `out` (else an InputDataError naming the first
    file, raised before any work).
    """
    if not overwrite:
        refuse_existing(result_paths(out))
    record = evaluate_networks(load_networks(checkpoints), data, protocol, sparsity, split, dataset=dataset,
                               variant=variant)
    json_path, md_path = write_results(record, out)
    with open(md_path) as f:
        print(f.read())
    print(f"results: {json_path}\ntables: {md_path}")
    return 0
