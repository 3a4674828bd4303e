"""Propagation throughput at the configs users train, every implementation side by side in one run.

    python benchmarks/bench_propagation.py [--out benchmarks/results] [--quick] [--configs nyu,synthetic]
        [--rows jax-factored,torch-factored,torch-per-edge,jax-per-edge] [--graphcspn PATH] [--rounds N]
        [--sizes HxW,...] [--no-sweeps] [--no-breakdown] [--no-train-step] [--train-batch 1]
        [--mem-budget-mb 8000] [--torch-device cpu|cuda] [--block-pixels N] [--name NAME] [--render JSON]
    python benchmarks/bench_propagation.py --counts-only [--out benchmarks/results]

Rows (batch 1, forward and forward+backward; see jaxdc.bench.programs): JAX factored (the model), torch factored
(the same algorithm: the implementation's gain), torch per-edge (the literal form a paper's code would run),
JAX per-edge; with --graphcspn PATH also GraphCSPN's released propagation module from that checkout (228x304
only; nothing of it is in this repository). Every row states its config and FLOPs, the % of a matmul peak and
the bytes the algorithm must move against a memory bandwidth, both bounds measured in the same run.
Sections, in order:
  1. the nyu config's propagation (configs/nyu.py; configs/void.py has the same) at 120x160, 228x304 (the NYU
     crop: 3 alternated rounds, GraphCSPN in the same rounds) and 480x640;
  2. the synthetic config's propagation (configs/synthetic.py) at 96x128 (its training size) and 228x304;
  3. the whole train step at the nyu config (images/s; batch --train-batch, per-step remat, both stated);
  4. sweeps of k, C and T around the nyu config at 60x80 (JAX factored and torch factored: like for like);
  5. one step at 228x304 split into neighbour search, gathers and the rest.
Every case and mode runs in its own process (jaxdc.bench.worker). A case whose memory, extrapolated linearly
in pixels from the smallest size of the same row, exceeds --mem-budget-mb is skipped and says so; JAX factored
then runs with per-step rematerialisation (ModelConfig.remat), the switch the model provides for that size.
Repeats: 5 timed calls after a warm-up at 120x160 and 228x304, 1 without warm-up at 480x640, 3 after a warm-up
elsewhere, 2 in the sweeps. --quick: one round at 48x64 of both configs and a 48x64 train step (a smoke run of
the whole pipeline; its times say nothing about the shipped sizes; no GraphCSPN row, which needs 228x304).

Writes <name>.json (everything measured) and <name>.md (tables) to --out. --counts-only times nothing: it
writes propagation_counts.{json,md}, the FLOPs, modelled bytes and XLA temporaries of both forms at every
config and size (compilation only; the counts do not depend on the machine's load).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from jaxdc.bench import breakdown, graphcspn, measure, programs, report, train_step
from jaxdc.bench.worker import run_case_subprocess, pool_rounds

ROW_NAMES = {"jax-factored": ("jax", "factored"), "torch-factored": ("torch", "factored"),
             "torch-per-edge": ("torch", "per_edge"), "jax-per-edge": ("jax", "per_edge")}
SIZES = {"nyu": ((120, 160), (228, 304), (480, 640)), "synthetic": ((96, 128), (228, 304))}
QUICK_SIZE = (48, 64)
REPEATS = {(120, 160): 5, (228, 304): 5, (480, 640): 1}  # timed calls per size (3 elsewhere)
WARMUP = {(480, 640): 0}  # untimed calls first (1 elsewhere): the 480x640 calls are the longest of the run
ROUNDS = {(228, 304): 3}  # alternated measurements per row (1 elsewhere)
SWEEPS = {"k": (4, 8, 16), "channels": (16, 32, 64), "steps": (2, 6, 12)}
SWEEP_ROWS = (("jax", "factored"), ("torch", "factored"))


def _log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def _size(text: str) -> tuple[int, int]:
    height, width = text.lower().split("x")
    return int(height), int(width)


def parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    parser.add_argument("--quick", action="store_true", help="a smoke run at 48x64 (see above)")
    parser.add_argument("--configs", default="nyu,synthetic", help="comma-separated configs of configs/")
    parser.add_argument("--rows", default=",".join(ROW_NAMES), help="comma-separated, of " + ", ".join(ROW_NAMES))
    parser.add_argument("--graphcspn", metavar="PATH", default=None,
                        help="a checkout of GraphCSPN's code: time its Graph_Prop beside ours at 228x304")
    parser.add_argument("--sizes", default=None, help="comma-separated HxW for every config (default: per config)")
    parser.add_argument("--rounds", type=int, default=None, help="alternated rounds at every size (default 3 at "
                        "228x304, else 1)")
    parser.add_argument("--no-sweeps", action="store_true")
    parser.add_argument("--no-breakdown", action="store_true")
    parser.add_argument("--no-train-step", action="store_true")
    parser.add_argument("--train-batch", type=int, default=1, help="batch of the nyu train step (paper: 12)")
    parser.add_argument("--mem-budget-mb", type=float, default=8000.0)
    parser.add_argument("--torch-device", default="cpu", help="device of the torch rows (cpu or cuda)")
    parser.add_argument("--block-pixels", type=int, default=None,
                        help="JAX: ModelConfig.propagation_block_pixels (default: the model's; >= H*W: one block)")
    parser.add_argument("--name", default="propagation", help="results file name (without extension)")
    parser.add_argument("--counts-only", action="store_true",
                        help="count FLOPs, bytes and XLA temporaries of every point, time nothing")
    parser.add_argument("--render", metavar="JSON", default=None,
                        help="only rewrite the Markdown of a saved results file (next to it) and print it")
    args = parser.parse_args(argv)
    unknown = [row for row in args.rows.split(",") if row and row not in ROW_NAMES]
    if unknown:
        parser.error(f"--rows: unknown {', '.join(unknown)} (of {', '.join(ROW_NAMES)})")
    graphcspn.check_argument(parser, args.graphcspn)
    try:
        args.sizes = None if args.sizes is None else [_size(s) for s in args.sizes.split(",") if s]
    except ValueError:
        parser.error(f"--sizes {args.sizes}: expected HxW[,HxW...], e.g. 228x304")
    return args


def plan(args: argparse.Namespace) -> list[dict]:
    """The measurement points of sections 1-2: {"cases" (one per row, measured alternately), "rounds"}."""
    rows = [ROW_NAMES[row] for row in args.rows.split(",") if row]
    points = []
    for index, config in enumerate(c for c in args.configs.split(",") if c):
        shape = programs.config_propagation(config)
        sizes = [QUICK_SIZE] if args.quick else (args.sizes or SIZES.get(config, ((228, 304),)))
        for size in sizes:
            common = dict(height=size[0], width=size[1], repeats=2 if args.quick else REPEATS.get(size, 3),
                          warmup=WARMUP.get(size, 1), modes=list(programs.MODES))
            jax_shape = dict(shape, **({"block_pixels": args.block_pixels} if args.block_pixels else {}))
            torch_shape = {key: value for key, value in shape.items() if key != "block_pixels"}
            cases = [dict(jax_shape if impl == "jax" else torch_shape, **common, impl=impl, form=form,
                          torch_device=args.torch_device) for impl, form in rows]
            if args.graphcspn and index == 0 and size == graphcspn.SIZE:  # beside the first config, in its rounds
                cases.append(dict(common, impl="graphcspn", path=os.path.abspath(args.graphcspn), steps=1,
                                  config="graphcspn"))
            points.append({"cases": cases, "rounds": 1 if args.quick else (args.rounds or ROUNDS.get(size, 1))})
    return points


def _predicted_mb(case: dict, reference: dict | None, mode: str) -> float | None:
    """The case's memory in a mode, scaled linearly in pixels from the same row's `reference` result."""
    if reference is None or "error" in reference or mode not in reference["modes"]:
        return None
    measured = reference["modes"][mode]
    scale = case["height"] * case["width"] / (reference["height"] * reference["width"])
    return max(measured["peak_rss_increase_mb"], measured["xla_temp_mb"] or 0.0) * scale


def _row_key(case: dict) -> tuple:
    return case.get("config"), case["impl"], case.get("form")


def _measure(case: dict, modes: list[str]) -> dict:
    """One measurement of `case`: each mode in its own process, merged into one result."""
    label = f"{report.row_name(case)} {report.shape_text(case)} {case['height']}x{case['width']}"
    _log(f"{label} {modes}{' remat' if case.get('remat') else ''} ...")
    per_mode = {mode: run_case_subprocess(dict(case, modes=[mode])) for mode in modes}
    measured = {mode: r for mode, r in per_mode.items() if "error" not in r}
    if not measured:
        return dict(case, error="; ".join(r["error"] for r in per_mode.values()))
    result = dict(next(iter(measured.values())), modes={m: r["modes"][m] for m, r in measured.items()})
    result["failed_modes"] = {mode: f"failed: {r['error']}" for mode, r in per_mode.items() if "error" in r}
    result["load_average_after"] = os.getloadavg()
    _log(label + ": " + ", ".join(f"{m} {r['median_s']:.3f} s" for m, r in result["modes"].items()))
    return result


def run_point(cases: list[dict], rounds: int, budget_mb: float, references: dict) -> list[dict]:
    """Measures the cases of one point `rounds` times, alternating them, and pools each case's rounds: drifts
    of a shared machine then weigh on every row alike. `references` (row -> its smallest-size result) grows."""
    plans = []
    for case in cases:
        skipped = {}
        for mode in case["modes"]:
            predicted = _predicted_mb(case, references.get(_row_key(case)), mode)
            if predicted is not None and predicted > budget_mb:
                skipped[mode] = f"needs ~{predicted / 1024:.0f} GB (linear in pixels) > budget {budget_mb / 1024:.0f} GB"
        if skipped and (case["impl"], case.get("form")) == report.BASE:
            case, skipped = dict(case, remat=True), {}  # the model's answer to the memory of large images
        plans.append((case, [m for m in case["modes"] if m not in skipped], skipped))
    measured = [[] for _ in plans]
    for _ in range(rounds):
        for done, (case, modes, _) in zip(measured, plans):
            if modes:
                done.append(_measure(case, modes))
    results = []
    for done, (case, modes, skipped) in zip(measured, plans):
        failed = [r for r in done if "error" in r]
        result = dict(case, modes={}) if not modes else failed[0] if failed else pool_rounds(done)
        for r in done:
            skipped.update(r.get("failed_modes", {}))
        result["skipped_modes"] = skipped
        references.setdefault(_row_key(case), result)
        results.append(result)
    return results


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    if args.render:
        with open(args.render) as f:
            text = render(json.load(f))
        with open(os.path.splitext(args.render)[0] + ".md", "w") as f:
            f.write(text + "\n")
        print(text)
        return 0
    if args.counts_only:
        return counts_only(args)
    started = time.time()
    report_data = {"machine": measure.machine_info(), "matmul_peak": measure.matmul_peak(),
                   "bandwidth": measure.memory_bandwidth(), "argv": sys.argv[1:] if argv is None else argv}
    _log(f"bounds: {report_data['matmul_peak']['peak_gflops']:.0f} GFLOP/s, "
         f"{report_data['bandwidth']['peak_gbps']:.1f} GB/s")
    references, sizes = {}, []
    for point in plan(args):
        sizes += run_point(point["cases"], point["rounds"], args.mem_budget_mb, references)
    report_data["sizes"] = sizes
    report_data["train_step"] = None
    if not args.no_train_step:
        overrides = [f"train.batch_size={args.train_batch}", "model.remat=True"]
        if args.quick:
            overrides += [f"data.height={QUICK_SIZE[0]}", f"data.width={QUICK_SIZE[1]}"]
        _log(f"train step nyu {overrides} ...")
        report_data["train_step"] = train_step.run_config_subprocess(
            {"config": "nyu", "overrides": overrides, "steps": 2 if args.quick else 3})
    nyu = programs.config_propagation("nyu")
    report_data["sweeps"] = []
    if not (args.quick or args.no_sweeps):
        done = set()
        for name, values in SWEEPS.items():
            for value in values:
                shape = dict(nyu, **{name: value})
                if tuple(shape[k] for k in SWEEPS) in done:  # the base point is in every sweep: measure it once
                    continue
                done.add(tuple(shape[k] for k in SWEEPS))
                cases = [dict(shape, impl=impl, form=form, height=60, width=80, repeats=2,
                              modes=["forward_backward"], config=f"nyu, {name}={value}") for impl, form in SWEEP_ROWS]
                report_data["sweeps"] += run_point(cases, 1, args.mem_budget_mb, {})
    report_data["breakdown_228x304"] = None
    if not (args.quick or args.no_breakdown):
        _log("breakdown 228x304 ...")
        report_data["breakdown_228x304"] = breakdown.breakdown(nyu, 228, 304, repeats=2)
    report_data.update(breakdown_shape=nyu, wall_s=time.time() - started, load_average_at_end=os.getloadavg())
    text = render(report_data)
    print(text)
    print("saved:", *report.save_results(report_data, text, args.out, args.name))
    return 0


def counts_only(args: argparse.Namespace) -> int:
    """Writes propagation_counts.{json,md}: per point and form, FLOPs (XLA's count), modelled bytes and XLA's
    temporary buffers of the compiled JAX program: numbers that do not depend on the machine's load."""
    from jaxdc.bench import roofline

    rows = []
    for point in plan(args):
        case = point["cases"][0]
        data = programs.inputs(case["height"], case["width"], case["channels"], case["steps"])
        for form in programs.FORMS:
            form_case = dict(case, form=form)
            flops = programs.program_flops(form_case, data)
            temp_mb = {}
            for mode, (fn, fn_args) in programs.jax_programs(form_case, data).items():
                memory = fn.lower(*fn_args).compile().memory_analysis()
                temp_mb[mode] = memory.temp_size_in_bytes / 2 ** 20 if memory else None
            rows.append(dict(form_case, gflop={m: flops[m] / 1e9 for m in programs.MODES}, xla_temp_mb=temp_mb,
                             model_gb={m: roofline.propagation_bytes(form_case, m) / 1e9 for m in programs.MODES}))
            _log(f"{case['config']} {case['height']}x{case['width']} {form}: {rows[-1]['gflop']}, {temp_mb} MB")
    lines = ["# FLOPs, bytes and XLA temporaries of the propagation, per image (batch 1)", "",
             "FLOPs: XLA's cost analysis of the JAX program of each form, extrapolated over the T steps "
             "(`jaxdc.bench.programs.program_flops`); both implementations of a form run the same maths. Bytes: "
             "the model of `jaxdc.bench.roofline`. XLA temp: the temporary buffers of the compiled JAX program "
             "(the config's row blocks, `model.propagation_block_pixels`; no remat; CPU). Nothing here is timed, so "
             "the machine's load does not enter. "
             "Regenerate: `python benchmarks/bench_propagation.py --counts-only`.", "",
             "| config | H x W | form | GFLOP forward | GFLOP fwd+bwd | GB moved forward | GB moved fwd+bwd "
             "| XLA temp MB forward | XLA temp MB fwd+bwd |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        temp = r["xla_temp_mb"]
        lines.append(f"| {report.shape_text(r)} | {r['height']}x{r['width']} | {r['form']} "
                     f"| {r['gflop']['forward']:.3g} | {r['gflop']['forward_backward']:.3g} "
                     f"| {r['model_gb']['forward']:.3g} | {r['model_gb']['forward_backward']:.3g} "
                     f"| {temp['forward']:.0f} | {temp['forward_backward']:.0f} |")
    text = "\n".join(lines)
    print(text)
    print("saved:", *report.save_results({"machine": measure.machine_info(), "rows": rows}, text, args.out,
                                         "propagation_counts"))
    return 0


def memory_markdown(results: list[dict]) -> str:
    """Memory per pixel across the size rows: constant per-pixel cost = linear growth (no N^2 tensor)."""
    lines = ["| row | config | mode | H x W | peak RSS +MB | KB/pixel | XLA temp MB | KB/pixel (XLA) "
             "| page faults / call |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in results:
        for mode, m in r.get("modes", {}).items():
            pixels, temp = r["height"] * r["width"], m["xla_temp_mb"]
            lines.append(f"| {report.row_name(r)} | {r.get('config')} | {mode}{' (remat)' if r.get('remat') else ''} "
                         f"| {r['height']}x{r['width']} | {m['peak_rss_increase_mb']:.0f} "
                         f"| {1024 * m['peak_rss_increase_mb'] / pixels:.1f} "
                         f"| {'-' if temp is None else f'{temp:.0f}'} "
                         f"| {'-' if temp is None else f'{1024 * temp / pixels:.1f}'} "
                         f"| {report.number(m.get('page_faults_per_call'), '.0f')} |")
    return "\n".join(lines)


def _rounds_note(results: list[dict]) -> str:
    pooled = sorted({(r["height"], r["width"], r["rounds"]) for r in results if r.get("rounds", 1) > 1})
    return " ".join(f"At {h}x{w} each row was measured in {n} alternated rounds (JAX factored, torch factored, "
                    "...); the rows pool their timed calls." for h, w, n in pooled)


def render(data: dict) -> str:
    """The Markdown of a results report (also `--render results.json` to redo it from a saved run)."""
    sizes, sweeps, parts = data["sizes"], data["sweeps"], data["breakdown_228x304"]
    bounds = {"peak_gflops": data["matmul_peak"]["peak_gflops"], "peak_gbps": data["bandwidth"]["peak_gbps"]}
    configs = list(dict.fromkeys(r["config"] for r in sizes if r["impl"] != "graphcspn"))
    sections = ["# Propagation throughput: the shipped configs, every implementation side by side",
                report.machine_markdown(data["machine"], data["matmul_peak"], data["bandwidth"])
                + f" Load average at the end {tuple(round(v, 1) for v in data['load_average_at_end'])}; "
                  f"total wall {data['wall_s'] / 60:.1f} min."]
    for config in configs:
        rows = [r for r in sizes if r["config"] == config or (r["impl"] == "graphcspn" and config == configs[0])]
        sections += [f"## The {config} config's propagation", report.case_markdown(rows, bounds), _rounds_note(rows),
                     f"### Ratios ({config})", report.comparison_markdown(report.comparisons(rows, config))]
    sections += ["## Memory per pixel (linear growth = constant KB/pixel)", memory_markdown(sizes)]
    if data.get("train_step"):
        sections += ["## The whole train step at the nyu config", train_step.train_step_markdown([data["train_step"]])]
    if sweeps:
        sections += ["## Sweeps around the nyu config at 60x80, forward+backward", report.case_markdown(sweeps, bounds),
                     report.comparison_markdown(report.comparisons(sweeps))]
    if parts:
        sections += ["## Where the time goes", breakdown.breakdown_markdown(parts, data["breakdown_shape"], 228, 304)]
    return "\n\n".join(s for s in sections if s)


if __name__ == "__main__":
    sys.exit(main())
