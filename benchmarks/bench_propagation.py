"""Propagation throughput: JAX (efficient form) vs the per-edge PyTorch reference, side by side in one run.

    python benchmarks/bench_propagation.py [--out benchmarks/results] [--quick] [--impls jax,torch]
        [--sweep-size 60x80] [--no-sweeps] [--no-breakdown] [--mem-budget-mb 8000] [--rounds N]
        [--torch-device cpu|cuda] [--block-pixels N] [--sizes HxW,...] [--name NAME] [--render JSON]

Cases (batch 1; k = 8, C = 32, T = 6 unless a sweep changes one of them):
  sizes : 120x160, 228x304 (NYU crop), 480x640; forward and forward+backward; both implementations;
  sweeps: k in {4, 8, 16}, C in {16, 32, 64}, T in {2, 6, 12} at --sweep-size (default 60x80, to keep the
          run short on 2 cores: per-pixel costs are what the sweeps show), forward+backward;
  parts : one step at 228x304 split into neighbour search, gathers and the rest (MLPs, softmax, sums).
Every case and mode runs in its own process (see jaxdc.bench), so that neither one mode's allocator state
nor its memory high-water mark carries into the other's numbers. A case whose peak memory, extrapolated linearly in
pixels from the 120x160 row of the same implementation and mode, exceeds --mem-budget-mb is skipped and
says so (the per-edge torch backward at 480x640 needs tens of GB); JAX forward+backward at 480x640 runs
with per-step rematerialisation (ModelConfig.remat), the switch the model provides for that size.
Repeats: 5 timed calls after a warm-up call at 120x160 and 228x304 (the target size), 1 without warm-up at
480x640, 2 after a warm-up in the sweeps. At 228x304 each implementation is measured three times, alternating
(JAX, torch, JAX, ...), and the 15 calls pooled: the torch calls there vary by +-15 % on 2 shared cores
(--quick: sizes 120x160 and 228x304 only, no sweeps).

Writes propagation.json (everything measured) and propagation.md (tables) to --out.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from jaxdc import bench

SIZES = ((120, 160), (228, 304), (480, 640))
REPEATS = {(120, 160): 5, (228, 304): 5, (480, 640): 1}  # timed calls per size
WARMUP = {(120, 160): 1, (228, 304): 1, (480, 640): 0}  # untimed calls first (a 480x640 call takes minutes)
ROUNDS = {(120, 160): 1, (228, 304): 3, (480, 640): 1}  # measurements per implementation, alternated
SWEEPS = {"k": (4, 8, 16), "channels": (16, 32, 64), "steps": (2, 6, 12)}


def _log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def _modes_within_budget(case: dict, reference: dict, budget_mb: float) -> tuple[list[str], dict]:
    """Modes of `case` whose memory, scaled by pixels from the same impl's `reference` result, fits the budget."""
    if reference is None or "error" in reference:
        return list(case["modes"]), {}
    scale = case["height"] * case["width"] / (reference["height"] * reference["width"])
    keep, skipped = [], {}
    for mode in case["modes"]:
        measured = reference["modes"].get(mode)
        predicted = None if measured is None else max(measured["peak_rss_increase_mb"],
                                                      measured["xla_temp_mb"] or 0.0) * scale
        if predicted is not None and predicted > budget_mb:
            skipped[mode] = f"needs ~{predicted / 1024:.0f} GB (linear in pixels) > budget {budget_mb / 1024:.0f} GB"
        else:
            keep.append(mode)
    return keep, skipped


def _measure_modes(case: dict, modes: list[str], label: str) -> dict:
    """One measurement of `case`: each mode in its own process, merged into one result."""
    _log(f"{label} {modes}{' remat' if case.get('remat') else ''} ...")
    per_mode = {mode: bench.run_case_subprocess(dict(case, modes=[mode])) for mode in modes}
    measured = {mode: r for mode, r in per_mode.items() if "error" not in r}
    if not measured:
        result = dict(per_mode[modes[0]], error="; ".join(r["error"] for r in per_mode.values()))
        _log(f"{label}: {result['error']}")
        return result
    result = dict(next(iter(measured.values())), modes={m: r["modes"][m] for m, r in measured.items()})
    result["failed_modes"] = {mode: f"failed: {r['error']}" for mode, r in per_mode.items() if "error" in r}
    result["load_average_after"] = os.getloadavg()
    _log(label + ": " + ", ".join(f"{m} {r['median_s']:.3f} s" for m, r in result["modes"].items()))
    return result


def run_cases(cases: list[dict], budget_mb: float, references: dict, rounds: int = 1) -> list[dict]:
    """Measures `cases` (the implementations of one point) `rounds` times, alternating them, and pools each
    case's rounds: drifts of a shared machine then weigh on every implementation alike."""
    plans = []
    for case in cases:
        modes, skipped = _modes_within_budget(case, references.get(case["impl"]), budget_mb)
        if case["impl"] == "jax" and skipped:
            # The model's answer to the memory of large images: rematerialise each step in the backward pass.
            case, modes, skipped = dict(case, remat=True), list(case["modes"]), {}
        label = f"{case['impl']} {case['height']}x{case['width']} k={case['k']} C={case['channels']} T={case['steps']}"
        if not modes:
            _log(f"{label}: skipped ({skipped})")
        plans.append((case, modes, skipped, label))
    measured = [[] for _ in plans]
    for _ in range(rounds):
        for done, (case, modes, _, label) in zip(measured, plans):
            if modes:
                done.append(_measure_modes(case, modes, label))
    results = []
    for done, (case, modes, skipped, _) in zip(measured, plans):
        failed = [r for r in done if "error" in r]
        if not modes:
            result = dict(case, modes={})
        elif failed:
            result = failed[0]
        else:
            result = bench.pool_rounds(done)
            for r in done:
                skipped.update(r["failed_modes"])
        result["skipped_modes"] = skipped
        results.append(result)
    return results


def memory_markdown(results: list[dict]) -> str:
    """Memory per pixel across the size rows: constant per-pixel cost = linear growth (no N^2 tensor)."""
    lines = ["| impl | mode | H x W | pixels | peak RSS +MB | KB/pixel | XLA temp MB | KB/pixel (XLA) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in results:
        for mode, m in r.get("modes", {}).items():
            pixels = r["height"] * r["width"]
            temp = m["xla_temp_mb"]
            note = " (remat)" if r.get("remat") else ""
            lines.append(f"| {r['impl']} | {mode}{note} | {r['height']}x{r['width']} | {pixels} "
                         f"| {m['peak_rss_increase_mb']:.0f} | {1024 * m['peak_rss_increase_mb'] / pixels:.1f} "
                         f"| {'-' if temp is None else f'{temp:.0f}'} "
                         f"| {'-' if temp is None else f'{1024 * temp / pixels:.1f}'} |")
    return "\n".join(lines)


def breakdown_markdown(parts: dict, height: int, width: int) -> str:
    lines = [f"One propagation step at {height}x{width} (k=8, C=32), median ms:", "",
             "| impl | part | forward ms | forward+backward ms |", "| --- | --- | --- | --- |"]
    for impl, entries in parts.items():
        for name, entry in entries.items():
            fb = entry.get("forward_backward_ms")
            lines.append(f"| {impl} | {name} | {entry['forward_ms']:.1f} | {'-' if fb is None else f'{fb:.1f}'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    parser.add_argument("--quick", action="store_true", help="sizes 120x160 and 228x304 only, no sweeps")
    parser.add_argument("--sizes", default=",".join(f"{h}x{w}" for h, w in SIZES),
                        help="comma-separated HxW of the size rows (of " + ", ".join(f"{h}x{w}" for h, w in SIZES)
                        + "); the first is the memory reference of the others")
    parser.add_argument("--name", default="propagation", help="results file name (without extension)")
    parser.add_argument("--no-sweeps", action="store_true", help="sizes only")
    parser.add_argument("--sweep-size", default="60x80", help="HxW of the k, C and T sweeps")
    parser.add_argument("--mem-budget-mb", type=float, default=8000.0,
                        help="skip cases predicted to need more memory than this (MB)")
    parser.add_argument("--impls", default="jax,torch", help="comma-separated: jax, torch")
    parser.add_argument("--rounds", type=int, default=None,
                        help="alternated measurements per implementation at every size (default: 3 at 228x304, else 1)")
    parser.add_argument("--no-breakdown", action="store_true", help="skip the per-part timing of one step")
    parser.add_argument("--torch-device", default="cpu", help="device of the torch reference (cpu or cuda)")
    parser.add_argument("--block-pixels", type=int, default=None,
                        help="JAX: ModelConfig.propagation_block_pixels (default: the model's; >= H*W: one block)")
    parser.add_argument("--render", metavar="JSON", default=None,
                        help="only rewrite the Markdown of a saved results file (next to it) and print it")
    args = parser.parse_args(argv)
    if args.render:
        with open(args.render) as f:
            text = render(json.load(f))
        with open(os.path.splitext(args.render)[0] + ".md", "w") as f:
            f.write(text + "\n")
        print(text)
        return 0
    impls = [i for i in args.impls.split(",") if i]
    started = time.time()
    machine = bench.machine_info()
    peak = bench.matmul_peak()
    _log(f"matmul peak: {peak}")
    sizes = [tuple(int(v) for v in size.lower().split("x")) for size in args.sizes.split(",") if size]
    sizes = [size for size in sizes if size in SIZES[:2]] if args.quick else sizes
    if any(size not in REPEATS for size in sizes):
        parser.error(f"--sizes: each size must be one of {SIZES}")
    base = dict(bench.PAPER_DEFAULTS, modes=list(bench.MODES), torch_device=args.torch_device)
    if args.block_pixels:
        base["block_pixels"] = args.block_pixels
    results, references = [], {}
    for height, width in sizes:
        cases = [dict(base, impl=impl, height=height, width=width, repeats=REPEATS[(height, width)],
                      warmup=WARMUP[(height, width)]) for impl in impls]
        rounds = args.rounds or ROUNDS[(height, width)]
        measured = run_cases(cases, args.mem_budget_mb, references, rounds=rounds)
        for r in measured:
            references.setdefault(r["impl"], r)  # the smallest size is every later size's memory reference
        results += measured
    sweep_results = []
    if not (args.quick or args.no_sweeps):
        sweep_height, sweep_width = (int(v) for v in args.sweep_size.lower().split("x"))
        done = set()
        for name, values in SWEEPS.items():
            for value in values:
                case = dict(base, height=sweep_height, width=sweep_width, repeats=2, modes=["forward_backward"],
                            **{name: value})
                key = (case["k"], case["channels"], case["steps"])
                if key in done:  # the base point (k=8, C=32, T=6) is in every sweep: measure it once
                    continue
                done.add(key)
                sweep_results += run_cases([dict(case, impl=impl) for impl in impls], args.mem_budget_mb, {})
    parts = None
    if not args.no_breakdown:
        _log("breakdown 228x304 ...")
        parts = bench.breakdown(228, 304, repeats=2)
    report = {"machine": machine, "matmul_peak": peak, "sizes": results, "sweeps": sweep_results,
              "sweep_size": args.sweep_size, "breakdown_228x304": parts, "wall_s": time.time() - started,
              "load_average_at_end": os.getloadavg()}
    text = render(report)
    print(text)
    print("saved:", *bench.save_results(report, text, args.out, args.name))
    return 0


def _rounds_note(results: list[dict]) -> str:
    """Which rows pool several alternated measurements (empty when none do)."""
    pooled = sorted({(r["height"], r["width"], r["rounds"]) for r in results if r.get("rounds", 1) > 1})
    return "".join(f"At {h}x{w} each implementation was measured in {n} alternated rounds (JAX, torch, ...); "
                   "the rows pool their timed calls. " for h, w, n in pooled).strip()


def _block_note(results: list[dict]) -> str:
    """The JAX row-block size when the run set one (--block-pixels, the same for every case; empty otherwise)."""
    size = next((r["block_pixels"] for r in results if "block_pixels" in r), None)
    return f"JAX edge work in row blocks of at most {size} pixels (--block-pixels)." if size else ""


def render(report: dict) -> str:
    """The Markdown of a results report (also `--render results.json` to redo it from a saved run)."""
    results, sweeps, parts = report["sizes"], report["sweeps"], report["breakdown_228x304"]
    peak = report["matmul_peak"]
    return "\n\n".join(filter(None, [
        "# Propagation throughput: JAX vs PyTorch reference",
        bench.machine_markdown(report["machine"], peak) + f" Load average at the end "
        f"{tuple(round(v, 1) for v in report['load_average_at_end'])}; total wall {report['wall_s'] / 60:.1f} min.",
        "## Sizes (k=8, C=32, T=6)", bench.case_markdown(results, peak["peak_gflops"]), _rounds_note(results),
        _block_note(results),
        "## Speed-up (torch median / JAX median, same run)", bench.speedup_markdown(bench.speedups(results + sweeps)),
        "## Memory per pixel (linear growth = constant KB/pixel)", memory_markdown(results),
        sweeps and f"## Sweeps at {report.get('sweep_size', '60x80')}, forward+backward",
        sweeps and bench.case_markdown(sweeps, peak["peak_gflops"]),
        parts and "## Where the time goes", parts and breakdown_markdown(parts, 228, 304),
    ]))


if __name__ == "__main__":
    sys.exit(main())
