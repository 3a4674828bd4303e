"""Markdown and JSON writers of benchmark results: case tables with their bounds, and ratios that name what they
compare."""

from __future__ import annotations

import json
import math
import os

from jaxdc.bench.programs import SHAPE_KEYS

BASE = ("jax", "factored")
# (impl, form) -> (row name, what its ratio to JAX factored measures)
ROWS = {
    ("jax", "factored"): ("JAX factored", "the baseline of every ratio"),
    ("torch", "factored"): ("torch factored", "implementation: the same algorithm and FLOPs in torch"),
    ("torch", "per_edge"): ("torch per-edge", "algorithm + implementation: the literal per-edge MLPs in torch"),
    ("jax", "per_edge"): ("JAX per-edge", "algorithm: the literal per-edge MLPs in JAX"),
    ("graphcspn", None): ("GraphCSPN Graph_Prop", "another method: GraphCSPN's released propagation module"),
}


def row_name(result: dict) -> str:
    return ROWS[(result["impl"], result.get("form"))][0]


def shape_text(result: dict) -> str:
    """The case's config and propagation shape, e.g. "nyu (k=8 C=32 h=64 L=3 r=4 T=6)", and a JAX row's block size
    when the case names one (the per-edge form has no blocks), e.g. "nyu (k=8 C=32 h=64 L=3 r=4 T=6, blocks <= 1024 px)"."""
    if result["impl"] == "graphcspn":
        return "GraphCSPN (its own: 81-channel guidance, 3x3-pixel nodes, k=16, 3 layers)"
    names = {"k": "k", "channels": "C", "hidden": "h", "layers": "L", "radius": "r", "steps": "T"}
    shape = " ".join(f"{names[key]}={result[key]}" for key in SHAPE_KEYS)
    if (result["impl"], result.get("form")) == BASE and result.get("block_pixels"):
        shape += f", blocks <= {result['block_pixels']} px"
    return f"{result.get('config', '-')} ({shape})"


def number(value, fmt: str) -> str:
    """value formatted with fmt, or "-" when absent (a field older results files or other rows lack)."""
    return "-" if value is None else format(value, fmt)


def case_markdown(results: list[dict], bounds: dict) -> str:
    """One row per case and mode: time, compile, memory, FLOPs against the matmul peak, and the bytes the
    algorithm must move against the memory bandwidth (`bounds`: {"peak_gflops", "peak_gbps"})."""
    head = ("| row | config | H x W | mode | median s/img | compile s | peak RSS +MB | XLA temp MB | GFLOP | GFLOP/s "
            "| % matmul peak | GB moved (model) | GB/s | % bandwidth |\n|" + " --- |" * 14)
    rows = [head]
    for r in results:
        lead = f"| {row_name(r)} | {shape_text(r)} | {r['height']}x{r['width']}"
        if "error" in r:
            rows.append(f"{lead} | - | failed: {r['error']} |" + " |" * 9)
            continue
        for mode, m in r["modes"].items():
            remat = " (remat)" if r.get("remat") else ""
            gbps = m.get("gbps_achieved")
            rows.append(
                f"{lead} | {mode}{remat} | {m['median_s']:.3f} | {number(m['compile_s'], '.1f')} "
                f"| {m['peak_rss_increase_mb']:.0f} | {number(m['xla_temp_mb'], '.0f')} | {m['gflop']:.3g} "
                f"| {m['gflops_achieved']:.1f} | {100 * m['gflops_achieved'] / bounds['peak_gflops']:.1f} "
                f"| {number(m.get('model_gb'), '.3g')} | {number(gbps, '.1f')} "
                f"| {number(None if gbps is None else 100 * gbps / bounds['peak_gbps'], '.1f')} |")
        for mode, why in r.get("skipped_modes", {}).items():
            rows.append(f"{lead} | {mode} | skipped: {why} |" + " |" * 9)
    return "\n".join(rows)


def comparisons(results: list[dict], anchor_config: str | None = None) -> list[dict]:
    """Ratios of median times, each naming what it compares, for every (config, size, mode) measured by JAX
    factored and another row: other / JAX factored (> 1: JAX factored is faster), plus torch per-edge / torch
    factored (the algorithm's gain inside torch). GraphCSPN rows are compared with JAX factored of
    `anchor_config` (default: the first config measured) at the same size. FLOPs of both sides come along."""
    ok = [r for r in results if "error" not in r]
    anchor_config = anchor_config or next((r.get("config") for r in ok if r["impl"] != "graphcspn"), None)

    def find(config, impl, form, r):
        return next((c for c in ok if c.get("config") == config and c["impl"] == impl and c.get("form") == form
                     and (c["height"], c["width"]) == (r["height"], r["width"])), None)

    out = []
    for r in ok:
        config = anchor_config if r["impl"] == "graphcspn" else r.get("config")
        pairs = []
        if (r["impl"], r.get("form")) != BASE:
            pairs.append((find(config, *BASE, r), ROWS[(r["impl"], r.get("form"))][1]))
        if (r["impl"], r.get("form")) == ("torch", "per_edge"):
            pairs.append((find(config, "torch", "factored", r), "algorithm: per-edge vs factored, both in torch"))
        for base, what in pairs:
            if base is None:
                continue
            for mode, m in r["modes"].items():
                if mode not in base["modes"]:
                    continue
                b = base["modes"][mode]
                out.append({"config": config, "height": r["height"], "width": r["width"], "mode": mode,
                            "row": row_name(r), "base": row_name(base), "compares": what,
                            "ratio": m["median_s"] / b["median_s"], "gflop": m["gflop"], "base_gflop": b["gflop"]})
    return out


def comparison_markdown(rows: list[dict]) -> str:
    lines = ["| config | H x W | mode | time ratio | = | GFLOP (ratio of FLOPs) | what it compares |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        flop_ratio = r["gflop"] / r["base_gflop"] if r["base_gflop"] else math.nan
        lines.append(f"| {r['config']} | {r['height']}x{r['width']} | {r['mode']} | {r['ratio']:.2f}x "
                     f"| {r['row']} / {r['base']} | {r['gflop']:.3g} / {r['base_gflop']:.3g} "
                     f"({flop_ratio:.2f}x) | {r['compares']} |")
    return "\n".join(lines)


def _load(machine: dict):
    load = machine.get("load_average_at_start")
    return None if load is None else tuple(round(v, 1) for v in load)


def machine_markdown(machine: dict, peak: dict, bandwidth: dict | None = None) -> str:
    """Machine, versions, date and load, and the bounds measured in the same run."""
    torch_peak = f", torch {peak['torch_gflops']:.0f}" if "torch_gflops" in peak else ""
    text = (f"Machine: {machine['cpu']}, {machine['cores']} cores, backend {machine['jax_backend']}; "
            f"jax {machine['jax']}, flax {machine['flax']}, torch {machine['torch']}, numpy {machine['numpy']}, "
            f"Python {machine['python']}; {machine['date']}; load average at start {_load(machine)}; "
            f"GLIBC_TUNABLES {machine.get('glibc_tunables') or 'unset'}, transparent hugepages "
            f"{machine.get('transparent_hugepages') or '-'}.\n"
            f"Float32 matmul peak ({peak['size']}^2): JAX {peak['jax_gflops']:.0f}{torch_peak} GFLOP/s "
            f"(the % matmul peak column uses {peak['peak_gflops']:.0f}).")
    if bandwidth:
        torch_bw = f", torch {bandwidth['torch_gbps']:.1f}" if "torch_gbps" in bandwidth else ""
        fresh = ("" if "jax_fresh_output_gbps" not in bandwidth else
                 f"; JAX into a fresh output {bandwidth['jax_fresh_output_gbps']:.1f} GB/s, "
                 f"{bandwidth['fresh_output_faults_per_call']:.0f} page faults per call")
        text += (f"\nMemory bandwidth (y = x + 1 over {bandwidth['megabytes']} MB, into memory already held): JAX "
                 f"{bandwidth['jax_gbps']:.1f}{torch_bw} GB/s (the % bandwidth column uses "
                 f"{bandwidth['peak_gbps']:.1f}){fresh}.")
    return text


def parity_markdown(rows) -> str:
    """Markdown of `jaxdc.reference.parity.run_parity` rows (rows without a tolerance are shown as info)."""
    lines = ["| check | measure | error | tolerance | ok |", "| --- | --- | --- | --- | --- |"]
    for r in rows:
        verdict = ("yes" if r.ok else "NO") if math.isfinite(r.tolerance) else "(info)"
        tolerance = f"{r.tolerance:.0e}" if math.isfinite(r.tolerance) else "-"
        lines.append(f"| {r.name} | {r.kind} | {r.error:.2e} | {tolerance} | {verdict} |")
    return "\n".join(lines)


def save_results(report: dict, markdown: str, out: str, name: str) -> tuple[str, str]:
    """Writes <out>/<name>.json and <out>/<name>.md; returns both paths."""
    os.makedirs(out, exist_ok=True)
    json_path, md_path = os.path.join(out, f"{name}.json"), os.path.join(out, f"{name}.md")
    with open(json_path, "w") as f:
        json.dump(report, f, indent=2)
    with open(md_path, "w") as f:
        f.write(markdown + "\n")
    return json_path, md_path
