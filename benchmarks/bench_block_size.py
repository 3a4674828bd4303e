"""The JAX propagation's row-block size (`ModelConfig.propagation_block_pixels`) at the shipped configs.

    python benchmarks/bench_block_size.py [--out benchmarks/results] [--configs nyu,synthetic] [--size 228x304]
        [--blocks 1024,2048,4096,8192,0] [--rounds 3] [--name block_size] [--quick]

The factored form (the model's), batch 1, forward and forward+backward, with the per-edge work in row blocks of
at most N pixels (0: one block, the whole image). Each config's block sizes are measured in alternated rounds
(every size once per round, each call in its own process: `jaxdc.bench.worker`), so a change in the machine's
load falls on all of them alike; each row pools its rounds' timed calls (median). Every block size computes the
same values with the same FLOPs; only the memory traffic and the temporaries differ (XLA temp MB column).
--quick: 48x64, one round, two block sizes (a smoke run; its times say nothing).
Writes NAME.{json,md} (--name, default block_size) to --out.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from jaxdc.bench import measure, programs
from jaxdc.bench.report import machine_markdown, save_results
from jaxdc.bench.worker import pool_rounds, run_case_subprocess
from jaxdc.model.config import ModelConfig
from jaxdc.model.propagation import row_blocks


def parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    parser.add_argument("--configs", default="nyu,synthetic", help="comma-separated configs of configs/")
    parser.add_argument("--size", default="228x304", help="HxW")
    parser.add_argument("--blocks", default="1024,2048,4096,8192,0", help="pixels per block; 0 = one block")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--name", default="block_size", help="results file name (without extension)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    try:
        args.size = tuple(int(v) for v in ("48x64" if args.quick else args.size).lower().split("x"))
        args.blocks = [int(b) for b in args.blocks.split(",") if b]
    except ValueError:
        parser.error("--size is HxW and --blocks integers, e.g. --size 228x304 --blocks 2048,4096")
    if args.quick:
        args.blocks, args.rounds = args.blocks[:2], 1
    return args


def measure_config(config: str, size: tuple[int, int], blocks: list[int], rounds: int, repeats: int) -> list[dict]:
    """Pooled results, one per block size (in `blocks` order), of `rounds` alternated rounds."""
    height, width = size
    shape = programs.config_propagation(config)
    cases = [dict(shape, height=height, width=width, repeats=repeats, modes=list(programs.MODES), impl="jax",
                  form="factored", block_pixels=b or height * width) for b in blocks]
    measured = [[] for _ in cases]
    for round_index in range(rounds):
        for case, results in zip(cases, measured):
            print(f"[{time.strftime('%H:%M:%S')}] {config} {height}x{width} block {case['block_pixels']} "
                  f"round {round_index + 1}/{rounds}", file=sys.stderr, flush=True)
            result = run_case_subprocess(case)
            if "error" in result:
                raise RuntimeError(f"{config} block {case['block_pixels']}: {result['error']}")
            results.append(result)
    return [dict(pool_rounds(results), blocks_requested=b) for results, b in zip(measured, blocks)]


def render(data: dict) -> str:
    lines = ["# Row-block size of the JAX propagation (factored form, batch 1)", "",
             machine_markdown(data["machine"], data["matmul_peak"]), "",
             f"{data['rounds']} alternated rounds of every block size per config; each row pools its rounds' "
             f"timed calls. The same values and FLOPs at every block size.", ""]
    for config, rows in data["results"].items():
        first = rows[0]
        lines += [f"## {config} (k={first['k']} C={first['channels']} h={first['hidden']} L={first['layers']} "
                  f"r={first['radius']} T={first['steps']}), {first['height']}x{first['width']}", "",
                  "| pixels per block | blocks | forward s | forward+backward s | fwd+bwd vs default | "
                  "compile s (fwd+bwd) | XLA temp MB (fwd+bwd) |", "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        pixels = first["height"] * first["width"]
        default = next((r for r in rows if r["blocks_requested"] == data["default_block_pixels"]), None)
        for r in rows:
            fb, fwd = r["modes"]["forward_backward"], r["modes"]["forward"]
            blocks = row_blocks(1, r["height"], r["width"], r["block_pixels"])
            ratio = "" if default is None else f"{default['modes']['forward_backward']['median_s'] / fb['median_s']:.2f}x"
            label = "one block" if r["block_pixels"] >= pixels else str(r["block_pixels"])
            lines.append(f"| {label} | {blocks} | {fwd['median_s']:.3f} | {fb['median_s']:.3f} | {ratio} | "
                         f"{fb['compile_s']:.1f} | {fb['xla_temp_mb']:.0f} |")
        lines.append("")
    lines.append("fwd+bwd vs default: the default block size's median time over this row's (> 1: this row is faster).")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    started = time.time()
    data = {"machine": measure.machine_info(), "matmul_peak": measure.matmul_peak(), "rounds": args.rounds,
            "default_block_pixels": ModelConfig().propagation_block_pixels, "results": {}}
    for config in (c for c in args.configs.split(",") if c):
        data["results"][config] = measure_config(config, args.size, args.blocks, args.rounds,
                                                 repeats=2 if args.quick else 3)
    data.update(wall_s=time.time() - started, load_average_at_end=os.getloadavg())
    markdown = render(data)
    paths = save_results(data, markdown, args.out, args.name)
    print(markdown)
    print("written:", *paths, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
