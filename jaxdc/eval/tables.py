"""Result tables laid out like the paper's, as Markdown and as JSON-ready dicts.

Three layouts, each with the metrics of `jaxdc.eval.metrics` as its last columns (the paper's eight, then
MAE / RMSE in the ground-truth edge band and off it; a value a method lacks prints as "–"):

- comparison (paper Tables 1/2): Method | Type | metrics; one row per method.
- ablation (Tables 3/4): Method | Attention | 3-D perception | Geometry consistency | metrics; a tick
  marks a component that is switched on. Classical baselines are rows with blank ticks.
- sparsity (Tables 5/6): Sparsity | Method | metrics; one block of rows per number of sparse points.

Every table states its protocol (valid range and units), the number of images and the sparsity.
The best value of each metric column among the rows is set in bold, as in the paper.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from jaxdc.eval.metrics import DEPTH_UNIT_METRICS, LOWER_IS_BETTER, METRIC_LABELS, TABLE_METRIC_NAMES, Protocol

TICK = "✓"
MISSING = "–"  # a metric a row has no value for (e.g. no test image had an edge-band pixel)


@dataclasses.dataclass
class Table:
    """One result table: key columns (strings) followed by the metric columns (floats)."""

    kind: str  # "comparison", "ablation" or "sparsity"
    title: str
    caption: str  # protocol, number of images, sparse points
    key_headers: tuple[str, ...]
    rows: list[tuple[tuple[str, ...], dict[str, float]]]  # (key cells, {metric name: value})
    protocol: Protocol
    num_images: int

    def metric_headers(self) -> list[str]:
        """Metric column headers with units, e.g. 'RMSE [mm]'."""
        units = {"imae": self.protocol.inverse_unit, "irmse": self.protocol.inverse_unit}
        units.update({name: self.protocol.depth_unit for name in DEPTH_UNIT_METRICS})
        return [f"{METRIC_LABELS[m]} [{units[m]}]" if m in units else METRIC_LABELS[m] for m in TABLE_METRIC_NAMES]

    def _format(self, name: str, value: float) -> str:
        if name.startswith("delta"):
            return f"{value:.3f}"
        scale = self.protocol.depth_scale if name in DEPTH_UNIT_METRICS else self.protocol.inverse_scale
        # Four decimals in m and 1/m (the paper's precision); two in mm and 1/km.
        return f"{value:.4f}" if name == "absrel" or scale == 1.0 else f"{value:.2f}"

    def markdown(self) -> str:
        """The table as Markdown: a heading, the caption and a pipe table with the best values bold."""
        best = {}
        for name in TABLE_METRIC_NAMES:
            values = [metrics[name] for _, metrics in self.rows if name in metrics]
            if values:
                best[name] = min(values) if name in LOWER_IS_BETTER else max(values)
        header = list(self.key_headers) + self.metric_headers()
        lines = [f"### {self.title}", "", self.caption, "",
                 "| " + " | ".join(header) + " |",
                 "|" + "|".join([" --- "] * len(self.key_headers) + [" ---: "] * len(TABLE_METRIC_NAMES)) + "|"]
        for keys, metrics in self.rows:
            cells = list(keys)
            for name in TABLE_METRIC_NAMES:
                if name not in metrics:
                    cells.append(MISSING)
                    continue
                text = self._format(name, metrics[name])
                # Compare formatted values so that ties at the printed precision are all bold.
                cells.append(f"**{text}**" if text == self._format(name, best[name]) else text)
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: layout, protocol, image count and one record per row (keys and raw metrics)."""
        return {
            "kind": self.kind, "title": self.title, "caption": self.caption,
            "protocol": dataclasses.asdict(self.protocol), "num_images": self.num_images,
            "rows": [dict(zip(self.key_headers, keys), metrics=dict(metrics)) for keys, metrics in self.rows],
        }


def _caption(protocol: Protocol, num_images: int, detail: str) -> str:
    return f"{num_images} test images; {detail}; {protocol.describe()}."


def comparison_table(entries: list[dict], protocol: Protocol, num_images: int, sparsity: int,
                     dataset: str) -> Table:
    """Paper Table 1/2 layout.

    Args:
      entries: dicts with `method` (row label), `type` (e.g. "U" self-supervised, "classical") and
        `metrics` ({name: value} for names of TABLE_METRIC_NAMES).
      protocol, num_images, sparsity (sparse points per test image), dataset: stated in the caption.
    """
    rows = [((e["method"], e["type"]), e["metrics"]) for e in entries]
    return Table("comparison", f"Comparison on {dataset}, {sparsity} sparse points",
                 _caption(protocol, num_images, f"{sparsity} sparse points per image"),
                 ("Method", "Type"), rows, protocol, num_images)


def ablation_table(entries: list[dict], protocol: Protocol, num_images: int, sparsity: int,
                   dataset: str) -> Table:
    """Paper Table 3/4 layout.

    Args:
      entries: dicts with `method`, `metrics` and, for network variants, the booleans `attention`,
        `perception_3d` and `geometry_consistency` (absent or None for a classical baseline: blank).
    """
    def tick(e, key):
        return TICK if e.get(key) else ("" if e.get(key) is not None else "—")

    rows = [((e["method"], tick(e, "attention"), tick(e, "perception_3d"), tick(e, "geometry_consistency")),
             e["metrics"]) for e in entries]
    return Table("ablation", f"Ablation on {dataset}, {sparsity} sparse points",
                 _caption(protocol, num_images, f"{sparsity} sparse points per image; {TICK} = component on"),
                 ("Method", "Attention", "3-D perception", "Geometry consistency"), rows, protocol, num_images)


def sparsity_table(entries: list[dict], protocol: Protocol, num_images: int, dataset: str,
                   detail: str = "sparse points per test image") -> Table:
    """Paper Table 5/6 layout.

    Args:
      entries: dicts with `sparsity` (int), `method` and `metrics`, in the order to print.
      detail: what the Sparsity column counts (test points, or train = test points for ablations).
    """
    rows = [((str(e["sparsity"]), e["method"]), e["metrics"]) for e in entries]
    return Table("sparsity", f"Sparsity study on {dataset}",
                 _caption(protocol, num_images, f"Sparsity = {detail}"),
                 ("Sparsity", "Method"), rows, protocol, num_images)


def tables_markdown(tables: list[Table], heading: str | None = None) -> str:
    """Several tables as one Markdown document."""
    parts = [f"# {heading}\n"] if heading else []
    parts += [t.markdown() for t in tables]
    return "\n".join(parts)


def propagation_table(entry: dict, protocol: Protocol, dataset: str) -> str:
    """Markdown of one network's propagation diagnostics (`jaxdc.model.diagnostics`), one row per step.

    entry: `method`, `sparsity`, `num_images` and per-step lists `change_m` (metres), `self_weight`, `entropy`
    (nats), as `jaxdc.eval.evaluate` records them.
    """
    scale = protocol.depth_scale
    digits = 4 if scale == 1.0 else 2
    lines = [f"### Propagation diagnostics of {entry['method']} on {dataset}, {entry['sparsity']} sparse points", "",
             f"{entry['num_images']} images; per image the mean over pixels, then the mean over images. d_0 is D0 "
             "with the sparse points re-inserted (the propagation's input); the entropy of the weights over the self "
             "slot and the valid neighbours is in nats (uniform weights over k + 1 slots give log(k + 1)).", "",
             f"| Step | mean abs(d_t − d_t−1) [{protocol.depth_unit}] | mean self weight β_ii | mean attention entropy |",
             "| ---: | ---: | ---: | ---: |"]
    for t, (change, weight, entropy) in enumerate(zip(entry["change_m"], entry["self_weight"], entry["entropy"])):
        lines.append(f"| {t + 1} | {change * scale:.{digits}f} | {weight:.3f} | {entropy:.3f} |")
    return "\n".join(lines) + "\n"
