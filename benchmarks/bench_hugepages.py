"""What page faults cost the CPU programs, and the glibc setting that removes most of them.

    python benchmarks/bench_hugepages.py [--out benchmarks/results] [--graphcspn PATH] [--rounds 2]
        [--name hugepages] [--quick]

Each call of a compiled XLA:CPU program allocates its temporaries afresh (454 MB for the nyu propagation's
forward+backward at 228x304). Blocks that large are mapped from the kernel, and each 4 KiB page takes a page
fault when it is first touched: the kernel zeroes it and maps it, which costs more under a hypervisor.
`GLIBC_TUNABLES=glibc.malloc.hugetlb=1` (glibc >= 2.35) makes malloc ask for transparent huge pages on such
mappings (the kernel's mode "madvise" or "always"), 2 MiB per fault. The values computed are the same.
Measured with and without the setting, each program in its own process, the settings alternated per round:
  - JAX factored propagation at the nyu config (its row blocks), 228x304, forward and forward+backward;
  - GraphCSPN's Graph_Prop (--graphcspn PATH, as in bench_propagation.py), same modes; torch allocates through
    malloc too, so it runs under the same setting as ours in each comparison;
  - the train step of the synthetic config (batch 4, 96x128), what `jaxdc train` runs on CPU.
--quick: 48x64 propagation and train step, one round, no GraphCSPN (a smoke run; its times say nothing).
Writes NAME.{json,md} (--name, default hugepages) to --out.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from jaxdc.bench import graphcspn, measure, programs
from jaxdc.bench.report import machine_markdown, save_results
from jaxdc.bench.train_step import run_config_subprocess
from jaxdc.bench.worker import pool_rounds, run_case_subprocess

SETTINGS = {"default": {"GLIBC_TUNABLES": None}, "hugetlb": {"GLIBC_TUNABLES": "glibc.malloc.hugetlb=1"}}
TRAIN_CONFIG = "synthetic"
JAX_ROW, GRAPHCSPN_ROW = "jax factored, nyu", "GraphCSPN Graph_Prop"  # program names, as in the tables


def parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    parser.add_argument("--graphcspn", metavar="PATH", default=None,
                        help="a checkout of GraphCSPN's code: its Graph_Prop under both settings too")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--name", default="hugepages", help="results file name (without extension)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    graphcspn.check_argument(parser, args.graphcspn)
    if args.quick:
        args.rounds, args.graphcspn = 1, None
    return args


def programs_measured(args: argparse.Namespace) -> dict[str, tuple[str, dict]]:
    """name -> (kind "case" or "train", spec) of every program, in the order of each round."""
    height, width = (48, 64) if args.quick else graphcspn.SIZE
    common = dict(height=height, width=width, repeats=2 if args.quick else 3, warmup=1, modes=list(programs.MODES))
    measured = {JAX_ROW: ("case", dict(programs.config_propagation("nyu"), **common, impl="jax",
                                       form="factored"))}
    if args.graphcspn:
        measured[GRAPHCSPN_ROW] = ("case", dict(common, impl="graphcspn", steps=1, config="graphcspn",
                                                path=os.path.abspath(args.graphcspn)))
    overrides = ["data.height=48", "data.width=64"] if args.quick else []
    measured[f"train step, {TRAIN_CONFIG}"] = ("train", {"config": TRAIN_CONFIG, "overrides": overrides,
                                                         "steps": 2 if args.quick else 4})
    return measured


def _run(kind: str, spec: dict, env: dict) -> dict:
    result = (run_case_subprocess if kind == "case" else run_config_subprocess)(spec, env=env)
    if "error" in result:
        raise RuntimeError(f"{kind} {spec.get('config')}: {result['error']}")
    return result


def _pool_train(results: list[dict]) -> dict:
    """Train-step results of several rounds as one: the timed steps pooled, median and images/s recomputed."""
    import numpy as np

    times = [t for r in results for t in r["times_s"]]
    median = float(np.median(times))
    return dict(results[0], times_s=times, median_step_s=median, images_per_s=results[0]["batch_size"] / median,
                page_faults_per_step=float(np.median([r["page_faults_per_step"] for r in results])),
                rounds=len(results))


def measure_all(measured: dict[str, tuple[str, dict]], rounds: int) -> dict[str, dict[str, dict]]:
    """setting -> program name -> pooled result; per round every program under every setting, alternated."""
    done = {setting: {name: [] for name in measured} for setting in SETTINGS}
    for round_index in range(rounds):
        for name, (kind, spec) in measured.items():
            for setting, env in SETTINGS.items():
                print(f"[{time.strftime('%H:%M:%S')}] {name}, {setting}, round {round_index + 1}/{rounds}",
                      file=sys.stderr, flush=True)
                done[setting][name].append(_run(kind, spec, env))
    return {setting: {name: (pool_rounds(results) if measured[name][0] == "case" else _pool_train(results))
                      for name, results in per_program.items()} for setting, per_program in done.items()}


def _rows(results: dict[str, dict[str, dict]]) -> list[tuple[str, str, dict, dict]]:
    """(program, mode, default entry, hugetlb entry) with "median_s" and "faults" in each entry."""
    rows = []
    for name, default in results["default"].items():
        huge = results["hugetlb"][name]
        if "modes" in default:
            for mode in default["modes"]:
                rows.append((name, mode, *({"median_s": r["modes"][mode]["median_s"],
                                            "faults": r["modes"][mode]["page_faults_per_call"]} for r in (default, huge))))
        else:
            rows.append((name, f"one step, batch {default['batch_size']}, {default['height']}x{default['width']}",
                         *({"median_s": r["median_step_s"], "faults": r["page_faults_per_step"]} for r in (default, huge))))
    return rows


def render(data: dict) -> str:
    results = data["results"]
    lines = ["# Page faults, and glibc's hugepage setting (CPU)", "", machine_markdown(data["machine"],
             data["matmul_peak"], data["bandwidth"]), "",
             f"{data['rounds']} alternated rounds; each program ran in its own process under each setting, and each "
             f"row pools its rounds' timed calls (median). \"hugetlb\": `GLIBC_TUNABLES={SETTINGS['hugetlb']['GLIBC_TUNABLES']}` "
             "in the process's environment; \"default\": unset. The computed values are the same under both.", "",
             "| program | mode | default s | hugetlb s | default / hugetlb | page faults per call: default | hugetlb |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: |"]
    for name, mode, default, huge in _rows(results):
        lines.append(f"| {name} | {mode} | {default['median_s']:.3f} | {huge['median_s']:.3f} "
                     f"| {default['median_s'] / huge['median_s']:.2f}x | {default['faults']:.0f} | {huge['faults']:.0f} |")
    if GRAPHCSPN_ROW in results["default"]:
        lines += ["", "GraphCSPN / JAX factored (nyu config), under the same setting on both sides (> 1: ours is "
                  "faster; another method at its own settings, FLOPs in propagation_graphcspn.md):", "",
                  "| mode | default | hugetlb |", "| --- | ---: | ---: |"]
        for mode in programs.MODES:
            ratios = [results[s][GRAPHCSPN_ROW]["modes"][mode]["median_s"]
                      / results[s][JAX_ROW]["modes"][mode]["median_s"] for s in SETTINGS]
            lines.append(f"| {mode} | {ratios[0]:.2f}x | {ratios[1]:.2f}x |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    started = time.time()
    data = {"machine": measure.machine_info(), "matmul_peak": measure.matmul_peak(size=256 if args.quick else 1024),
            "bandwidth": measure.memory_bandwidth(megabytes=16 if args.quick else 256), "rounds": args.rounds,
            "settings": SETTINGS}
    data["results"] = measure_all(programs_measured(args), args.rounds)
    data.update(wall_s=time.time() - started, load_average_at_end=os.getloadavg())
    markdown = render(data)
    paths = save_results(data, markdown, args.out, args.name)
    print(markdown)
    print("written:", *paths, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
