"""Evaluation of trained networks, their initial depth D0 and the classical baselines on one test split.

The data is read with the reader of its own kind (detected from the root's files, or named), not the
one the networks were trained on. For each test sparsity every method sees the same batches from
`jaxdc.data.pipeline.make_eval_batches` (built from the first checkpoint's config), whose sparse draws
are seeded per image (`EvalConfig.seed`, image index) or fixed by the dataset's files, so two evaluations give identical
numbers. The network runs jitted with one fixed batch shape (`data.eval_batch_size`): the pipeline
pads the last batch with rows of index -1, which are not scored.

Rows of every table: the classical baselines (nearest, linear, morphological, and the scaffold
interpolation the network is fed when `model.scaffold` is on), then for each checkpoint its D0 (the encoder-decoder's depth before propagation) and its final prediction.
Output: `<out>/results.json` (every number, plus the tables as records) and `<out>/tables.md`:
one comparison table (paper Table 1/2) per sparsity; with several checkpoints an ablation table
(Table 3/4) per sparsity (unless `ablation` is off); with several sparsities a sparsity table (Table 5/6). With `eval.diagnostics`
(default on) also each network's propagation diagnostics per sparsity (`jaxdc.model.diagnostics`: per
step the mean depth change, self weight and attention entropy), one more pass over the batches.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import re
from typing import Any, Callable, Iterable

import jax
import numpy as np
from flax import nnx

from jaxdc.config import Config, ConfigError, config_to_dict
from jaxdc.errors import InputDataError
from jaxdc.eval.baselines import BASELINE_LABELS, BASELINES
from jaxdc.eval.metrics import EdgeBand, MetricAccumulator, Protocol, get_protocol
from jaxdc.eval.tables import Table, ablation_table, comparison_table, propagation_table, sparsity_table, \
    tables_markdown
from jaxdc.model import diagnostics, scaffold_depth

D0_SUFFIX = " D0 (no propagation)"
# Protocol of a dataset kind that has none of its own name: TUM RGB-D is indoor RGB-D like VOID.
KIND_PROTOCOLS = {"tum": "void"}
# Rows of a network trained with the supervised ceiling (loss.supervision = "gt_ceiling"): a diagnostic.
CEILING_SUFFIX = " [diagnostic: GT-supervised ceiling]"
CEILING_TYPE = "GT (diagnostic)"


@dataclasses.dataclass
class Network:
    """A trained network under evaluation: a row label, its config and the model."""

    label: str
    config: Config
    model: nnx.Module
    checkpoint: str | None = None

    @functools.cached_property
    def forward(self) -> Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """`make_forward(model)` of this network, split once and reused by every evaluation."""
        return make_forward(self.model)

    @property
    def is_ceiling(self) -> bool:
        """Trained on ground truth (the supervised-ceiling diagnostic), not self-supervised."""
        return self.config.loss.supervision == "gt_ceiling"

    def flags(self) -> dict[str, bool]:
        """The ablation switches of paper Table 3 for this network."""
        loss = self.config.loss
        return {"attention": self.config.model.attention, "perception_3d": self.config.model.perception_3d,
                # gamma_1 = 0 switches the photometric (geometry consistency) term off as well
                "geometry_consistency": loss.geometry_consistency and loss.gamma_photometric > 0}


@functools.partial(jax.jit, static_argnums=0)
def _forward(graphdef, state, rgb, sparse, K):
    # Module-level and keyed on the (hashable) graphdef: every model of one architecture shares the
    # compiled function for a given input shape (e.g. `jaxdc eval` after training, `complete`).
    outputs = nnx.merge(graphdef, state)(rgb, sparse, K)
    return outputs["d0"], outputs["depths"][-1]


def make_forward(model: nnx.Module) -> Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Jitted inference: (rgb (B,H,W,3), sparse (B,H,W,1), K (B,3,3)) -> (d0, final) numpy (B,H,W,1) metres."""
    graphdef, state = nnx.split(model)

    def run(rgb, sparse, K):
        d0, final = _forward(graphdef, state, rgb, sparse, K)
        return np.asarray(d0), np.asarray(final)

    return run


SCAFFOLD_LABEL = "Scaffold (the network's input interpolation)"


@jax.jit
def _scaffold(sparse):
    return scaffold_depth(sparse)


def scaffold_fill(sparse, rgb=None) -> np.ndarray:
    """The model's own classical interpolation (`jaxdc.model.scaffold_depth`) as a baseline: (H,W) -> (H,W) m."""
    return np.asarray(_scaffold(np.asarray(sparse, np.float32)[None, ..., None]))[0, ..., 0]


def classical_rows(networks: list[Network]) -> dict[str, Callable]:
    """Row label -> fill function of the classical methods: nearest, linear, morphological, and the
    scaffold when a network uses one (so a reader sees what the network adds on top of its input)."""
    rows = {BASELINE_LABELS[name]: fill for name, fill in BASELINES.items()}
    if any(net.config.model.scaffold for net in networks):
        rows[SCAFFOLD_LABEL] = scaffold_fill
    return rows


def evaluate_batches(batches: Iterable[dict[str, np.ndarray]], networks: list[Network], protocol: Protocol,
                     baselines: dict[str, Callable] | None = None, band: EdgeBand | None = None
                     ) -> dict[str, MetricAccumulator]:
    """Scores every method on every batch.

    Args:
      batches: dicts with rgb (B,H,W,3), sparse (B,H,W,1), gt (B,H,W,1) metres, K (B,3,3), index (B,)
        (-1 marks padding rows at the end of the last batch), as `make_eval_batches` gives.
      networks: the trained networks (each gives a D0 row and a final row).
      protocol: valid range and units.
      baselines: row label -> fill function (sparse (H,W), rgb) -> (H,W); default: `classical_rows(networks)`.
      band: the ground-truth edge band of the edge metrics (default `EdgeBand()`).
    Returns:
      {row label: accumulator}, in table order: baselines, then per network D0 and final.
    """
    baselines = classical_rows(networks) if baselines is None else baselines
    band = EdgeBand() if band is None else band
    labels = list(baselines) + [label for net in networks for label in (net.label + D0_SUFFIX, net.label)]
    scores = {label: MetricAccumulator(protocol, band) for label in labels}
    for batch in batches:
        # Padded rows (index -1) only fill the last batch up to the fixed jit shape: not scored.
        n = int(np.sum(np.asarray(batch["index"]) >= 0))
        for label, fill in baselines.items():
            for i in range(n):
                scores[label].add(fill(batch["sparse"][i, ..., 0], batch["rgb"][i]), batch["gt"][i])
        for net in networks:
            d0, final = net.forward(batch["rgb"], batch["sparse"], batch["K"])
            scores[net.label + D0_SUFFIX].add_batch(d0[:n], batch["gt"][:n])
            scores[net.label].add_batch(final[:n], batch["gt"][:n])
    return scores


def diagnose_batches(batches: Iterable[dict[str, np.ndarray]], networks: list[Network]) -> dict[str, dict]:
    """Each network's propagation diagnostics on the batches of `evaluate_batches` (padding rows left out).

    Returns {network label: {"num_images": n, name: [mean over images of step t, for t = 1 .. T]}} for every
    name in `diagnostics.DIAGNOSTIC_NAMES` (change_m in metres).
    """
    per_image = {net.label: {name: [] for name in diagnostics.DIAGNOSTIC_NAMES} for net in networks}
    for batch in batches:
        n = int(np.sum(np.asarray(batch["index"]) >= 0))
        for net in networks:
            values = diagnostics.diagnose(net.model, batch["rgb"], batch["sparse"], batch["K"])
            for name, rows in per_image[net.label].items():
                rows.append(values[name][:n])
    summary = {}
    for label, values in per_image.items():
        stacked = {name: np.concatenate(rows) for name, rows in values.items()}
        summary[label] = {"num_images": len(stacked["change_m"]),
                          **{name: [float(v) for v in rows.mean(axis=0)] for name, rows in stacked.items()}}
    return summary


def data_setting(config: Config, data: str, dataset: str | None = None, protocol: str | None = None
                 ) -> tuple[Config, Protocol]:
    """(config reading `data` with the reader of its kind, protocol) for a network trained with `config`.

    dataset: the kind of the data, None = detected from its files. protocol: None = the config's own on data
    of the kind it trained on, else the data kind's (`KIND_PROTOCOLS`).
    """
    from jaxdc.data.readers import DATASET_KINDS, detect_dataset

    kind = dataset or detect_dataset(data)
    if kind not in DATASET_KINDS:
        raise ConfigError(f"dataset {kind!r}: expected one of {DATASET_KINDS}")
    reading = dataclasses.replace(config, data=dataclasses.replace(config.data, dataset=kind))
    return reading, get_protocol(protocol or (config.eval.protocol if kind == config.data.dataset
                                              else KIND_PROTOCOLS.get(kind, kind)))


def evaluate_networks(networks: list[Network], data: str, protocol: str | None = None,
                      sparsity: tuple[int, ...] | None = None, split: str | None = None,
                      dataset: str | None = None, variant: str | None = None,
                      ablation: bool = True, per_image: bool = False) -> dict[str, Any]:
    """Evaluates networks and baselines on `data` at each sparsity; returns the results record.

    dataset: the kind of the data ("synthetic", "void", "nyu", "tum"), read with its reader whatever the networks
    were trained on; None = detected from the files at `data` (`jaxdc.data.readers.detect_dataset`).
    protocol: None = the first network's `config.eval.protocol` on data of its training kind, else the
    dataset kind's own (`KIND_PROTOCOLS`). sparsity and split default to the first network's
    `config.eval`; a VOID root that is not a void_<N> density folder is evaluated on its own sparse
    points unless a sparsity is given. variant (VOID layout only): evaluate the lists of that sparse
    variant instead of a number of points. ablation: whether several networks also get the ablation
    tables (off where they are not variants of one recipe, e.g. the demo's trained and shipped models).
    per_image: also keep each entry's metrics of every scored image, in the data's order (`per_image`: a list of
    dicts), for statistics over the images (e.g. benchmarks/real_frame.py's intervals over draws of the sparse
    points). An image without a valid ground-truth pixel is skipped by every method alike (it depends on the
    ground truth only), so the lists of all methods stay paired image by image.
    The record (JSON-ready) holds the settings, one entry per
    (sparsity, method) with its metrics and image count, and the tables.
    """
    if not networks:
        raise InputDataError("checkpoints", "nothing to evaluate: no checkpoint given")
    from jaxdc.data.pipeline import make_eval_batches
    from jaxdc.data.readers import VOID_LAYOUT_KINDS, check_sparse_variant

    first = networks[0].config
    config, protocol_ = data_setting(first, data, dataset, protocol)
    kind = config.data.dataset
    split = split or first.eval.split
    if variant is not None:
        if sparsity:
            raise ConfigError("give a sparsity or a sparse variant, not both")
        if kind not in VOID_LAYOUT_KINDS:
            raise ConfigError(f"a sparse variant ({variant!r}) names VOID-layout lists; {kind} draws its points: "
                              "give a sparsity instead")
        check_sparse_variant(data, split, variant)
        sparsities = (variant,)
    elif sparsity:
        sparsities = tuple(sparsity)
    elif kind == "void" and not _is_void_density_folder(data):
        sparsities = ("",)  # the root's own sparse lists: a VOID-layout folder of the user's, not the release's
    else:
        sparsities = tuple(first.eval.sparsity)
    band = EdgeBand(first.eval.edge_threshold, first.eval.edge_band_px)
    # Every sparsity's files are opened before any is evaluated: a missing one fails in seconds, not
    # after the others have run (and nothing is written then).
    batches_of = {points: make_eval_batches(config, data, split, points) for points in sparsities}
    entries, diagnosed = [], []
    for points, batches in batches_of.items():
        if first.eval.diagnostics:
            checkpoints = {net.label: net.checkpoint for net in networks}
            diagnosed += [{"method": label, "sparsity": points, "checkpoint": checkpoints[label], **values}
                          for label, values in diagnose_batches(batches, networks).items()]
        for label, acc in evaluate_batches(batches, networks, protocol_, band=band).items():
            net = next((n for n in networks if label in (n.label, n.label + D0_SUFFIX)), None)
            entries.append({
                "method": label, "sparsity": points, "num_images": acc.count, "skipped_images": acc.skipped,
                "kind": "classical" if net is None else ("d0" if label.endswith(D0_SUFFIX) else "network"),
                "type": "classical" if net is None else (CEILING_TYPE if net.is_ceiling else "U"),
                "checkpoint": None if net is None else net.checkpoint,
                "flags": None if net is None else net.flags(),
                "metrics": acc.mean(),
                **({"per_image": acc.per_image} if per_image else {}),
            })
    record = {
        "data": os.fspath(data), "dataset": kind, "split": split, "protocol": dataclasses.asdict(protocol_),
        "sparsities": list(sparsities), "edge_band": dataclasses.asdict(band),
        "networks": [{"label": n.label, "checkpoint": n.checkpoint, "flags": n.flags(),
                      "config": config_to_dict(n.config)} for n in networks],
        "results": entries, "diagnostics": diagnosed, "ablation": ablation,
    }
    record["tables"] = [t.to_dict() for t in build_tables(record)]
    return record


def _is_void_density_folder(root: str) -> bool:
    return re.fullmatch(r"void_\d+", os.path.basename(os.path.normpath(os.path.abspath(root)))) is not None


def build_tables(record: dict[str, Any], dataset: str | None = None) -> list[Table]:
    """The paper-style tables of a results record (see the module docstring for which)."""
    protocol = Protocol(**record["protocol"])
    dataset = dataset or _dataset_label(record)
    entries = record["results"]
    sparsities = record["sparsities"]
    num_images = max(e["num_images"] for e in entries)
    tables = []
    for points in sparsities:
        rows = [e for e in entries if e["sparsity"] == points]
        tables.append(comparison_table(rows, protocol, num_images, points, dataset))
    if len(record["networks"]) > 1 and record.get("ablation", True):
        for points in sparsities:
            rows = [dict(e, **(e["flags"] or {})) for e in entries
                    if e["sparsity"] == points and e["kind"] != "d0"]
            tables.append(ablation_table(rows, protocol, num_images, points, dataset))
    if len(sparsities) > 1:
        tables.append(sparsity_table(entries, protocol, num_images, dataset))
    if "edge_band" in record:
        note = EdgeBand(**record["edge_band"]).describe()
        for table in tables:
            table.caption = f"{table.caption} {note[0].upper()}{note[1:]}."
    return tables


def _dataset_label(record: dict[str, Any]) -> str:
    return f"{os.path.basename(os.path.normpath(record['data']))} ({record['split']} split)"


def diagnostics_markdown(record: dict[str, Any]) -> str:
    """The propagation-diagnostics tables of a results record ("" when it has none)."""
    protocol = Protocol(**record["protocol"])
    return "\n".join(propagation_table(entry, protocol, _dataset_label(record))
                     for entry in record.get("diagnostics", []))


def json_safe(value: Any) -> Any:
    """`value` with every non-finite float replaced by None, so that it is strict JSON (bare NaN is not)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    return value


def result_paths(out: str | os.PathLike) -> tuple[str, str]:
    """The two files `write_results` writes into `out`: (results.json, tables.md)."""
    return os.path.join(out, "results.json"), os.path.join(out, "tables.md")


def write_results(record: dict[str, Any], out: str | os.PathLike, heading: str = "Evaluation") -> tuple[str, str]:
    """Writes `<out>/results.json` (non-finite values as null) and `<out>/tables.md` (tables, then the
    diagnostics); returns both paths."""
    os.makedirs(out, exist_ok=True)
    json_path, md_path = result_paths(out)
    with open(json_path, "w") as f:
        json.dump(json_safe(record), f, indent=2, sort_keys=True, allow_nan=False)
    with open(md_path, "w") as f:
        f.write("\n".join(part for part in (tables_markdown(build_tables(record), heading=heading),
                                            diagnostics_markdown(record)) if part))
    return json_path, md_path


def network_label(label: str, config: Config) -> str:
    """A network's row label: `label`, marked as a diagnostic when it was trained with the supervised ceiling."""
    return label + CEILING_SUFFIX if config.loss.supervision == "gt_ceiling" else label
