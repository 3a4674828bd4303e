"""The JAX propagation's row-block size (`ModelConfig.propagation_block_pixels`) at the shipped configs.

    python benchmarks/bench_block_size.py [--out benchmarks/results] [--configs nyu,synthetic] [--size 228x304]
        [--blocks 1024,2048,4096,8192,0] [--rounds 3] [--graphcspn PATH] [--name block_size] [--quick]

The factored form (the model's), batch 1, forward and forward+backward, with the per-edge work in row blocks of
at most N pixels (0: one block, the whole image). Each config's block sizes are measured in alternated rounds
(every size once per round, each call in its own process: `jaxdc.bench.worker`), so a change in the machine's
load falls on all of them alike; each row pools its rounds' timed calls (median). Every block size computes the
same values with the same FLOPs; only the memory traffic and the temporaries differ (XLA temp MB column).
--graphcspn PATH: GraphCSPN's Graph_Prop (see `jaxdc.bench.graphcspn`) in the same alternated rounds, after the
block sizes of every round, and its time over each block size's; at 228x304 only (its node grid's size).
--quick: 48x64, one round, two block sizes (a smoke run; its times say nothing).
Writes NAME.{json,md} (--name, default block_size) to --out.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from jaxdc.bench import graphcspn, measure, programs
from jaxdc.bench.report import machine_markdown, save_results
from jaxdc.bench.worker import pool_rounds, run_case_subprocess
from jaxdc.model.propagation import row_blocks


def parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    parser.add_argument("--configs", default="nyu,synthetic", help="comma-separated configs of configs/")
    parser.add_argument("--size", default="228x304", help="HxW")
    parser.add_argument("--blocks", default="1024,2048,4096,8192,0", help="pixels per block; 0 = one block")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--graphcspn", metavar="PATH", default=None,
                        help="a checkout of GraphCSPN's code: its Graph_Prop in the same rounds")
    parser.add_argument("--name", default="block_size", help="results file name (without extension)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    try:
        args.size = tuple(int(v) for v in ("48x64" if args.quick else args.size).lower().split("x"))
        args.blocks = [int(b) for b in args.blocks.split(",") if b]
    except ValueError:
        parser.error("--size is HxW and --blocks integers, e.g. --size 228x304 --blocks 2048,4096")
    graphcspn.check_argument(parser, args.graphcspn)
    if args.graphcspn and args.size != graphcspn.SIZE:
        parser.error(f"--graphcspn runs at {graphcspn.SIZE[0]}x{graphcspn.SIZE[1]} only (its node grid's size)")
    if args.quick:
        args.blocks, args.rounds = args.blocks[:2], 1
    return args


def measure_config(config: str, size: tuple[int, int], blocks: list[int], rounds: int, repeats: int,
                   graphcspn_path: str | None = None) -> tuple[list[dict], dict | None]:
    """Pooled results of `rounds` alternated rounds: one per block size (in `blocks` order), and GraphCSPN's (None
    without `graphcspn_path`), which runs last in every round."""
    height, width = size
    common = dict(height=height, width=width, repeats=repeats, modes=list(programs.MODES))
    cases = [dict(programs.config_propagation(config), **common, impl="jax", form="factored",
                  block_pixels=b or height * width) for b in blocks]
    if graphcspn_path:
        cases.append(dict(common, impl="graphcspn", steps=1, config="graphcspn", path=os.path.abspath(graphcspn_path)))
    measured = [[] for _ in cases]
    for round_index in range(rounds):
        for case, results in zip(cases, measured):
            label = "GraphCSPN" if case["impl"] == "graphcspn" else f"block {case['block_pixels']}"
            print(f"[{time.strftime('%H:%M:%S')}] {config} {height}x{width} {label} "
                  f"round {round_index + 1}/{rounds}", file=sys.stderr, flush=True)
            result = run_case_subprocess(case)
            if "error" in result:
                raise RuntimeError(f"{config} {label}: {result['error']}")
            results.append(result)
    pooled = [pool_rounds(results) for results in measured]
    anchor = pooled.pop() if graphcspn_path else None
    return [dict(p, blocks_requested=b) for p, b in zip(pooled, blocks)], anchor


def render(data: dict) -> str:
    lines = ["# Row-block size of the JAX propagation (factored form, batch 1)", "",
             machine_markdown(data["machine"], data["matmul_peak"]), "",
             f"{data['rounds']} alternated rounds of every block size per config; each row pools its rounds' "
             f"timed calls. The same values and FLOPs at every block size.", ""]
    anchors = data.get("graphcspn", {})
    for config, rows in data["results"].items():
        first, anchor = rows[0], anchors.get(config)
        header = ("| pixels per block | blocks | forward s | forward+backward s | fwd+bwd vs the config's | "
                  "compile s (fwd+bwd) | XLA temp MB (fwd+bwd) |")
        rule = "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
        if anchor:
            header += " GraphCSPN / this, forward | GraphCSPN / this, fwd+bwd |"
            rule += " ---: | ---: |"
        lines += [f"## {config} (k={first['k']} C={first['channels']} h={first['hidden']} L={first['layers']} "
                  f"r={first['radius']} T={first['steps']}), {first['height']}x{first['width']}", "", header, rule]
        pixels = first["height"] * first["width"]
        default = next((r for r in rows if r["blocks_requested"] == data["config_block_pixels"][config]), None)
        for r in rows:
            fb, fwd = r["modes"]["forward_backward"], r["modes"]["forward"]
            blocks = row_blocks(1, r["height"], r["width"], r["block_pixels"])
            ratio = "" if default is None else f"{default['modes']['forward_backward']['median_s'] / fb['median_s']:.2f}x"
            label = "one block" if r["block_pixels"] >= pixels else str(r["block_pixels"])
            line = (f"| {label} | {blocks} | {fwd['median_s']:.3f} | {fb['median_s']:.3f} | {ratio} | "
                    f"{fb['compile_s']:.1f} | {fb['xla_temp_mb']:.0f} |")
            if anchor:
                line += "".join(f" {anchor['modes'][m]['median_s'] / r['modes'][m]['median_s']:.2f}x |"
                                for m in ("forward", "forward_backward"))
            lines.append(line)
        if anchor:
            seconds = {mode: anchor["modes"][mode]["median_s"] for mode in ("forward", "forward_backward")}
            lines += ["", "GraphCSPN's Graph_Prop in the same rounds (another method at its own settings: 81-channel "
                      f"guidance, 3x3-pixel nodes, k=16, 3 layers): forward {seconds['forward']:.3f} s, "
                      f"forward+backward {seconds['forward_backward']:.3f} s."]
        lines.append("")
    lines.append("fwd+bwd vs the config's: the median time at the config's own block size "
                 "(`model.propagation_block_pixels`) over this row's (> 1: this row is faster).")
    if anchors:
        lines.append("GraphCSPN / this: GraphCSPN's median time over this row's (> 1: ours is faster).")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    started = time.time()
    data = {"machine": measure.machine_info(), "matmul_peak": measure.matmul_peak(), "rounds": args.rounds,
            "config_block_pixels": {}, "results": {}, "graphcspn": {}}
    for config in (c for c in args.configs.split(",") if c):
        data["config_block_pixels"][config] = programs.config_propagation(config)["block_pixels"]
        data["results"][config], anchor = measure_config(config, args.size, args.blocks, args.rounds,
                                                         2 if args.quick else 3, args.graphcspn)
        if anchor:
            data["graphcspn"][config] = anchor
    data.update(wall_s=time.time() - started, load_average_at_end=os.getloadavg())
    markdown = render(data)
    paths = save_results(data, markdown, args.out, args.name)
    print(markdown)
    print("written:", *paths, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
