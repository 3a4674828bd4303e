"""Whether one compiled program takes the same time at every call: the nyu propagation, called again and again in
a few fresh processes, each call followed by two matrix-product probes.

    python benchmarks/bench_call_stability.py [--out benchmarks/results] [--processes 3] [--seconds 60]
        [--mode forward|forward_backward] [--name call_stability] [--quick]

Why: the JAX factored propagation's forward at the nyu config, 228x304, has had medians from 0.75 to 1.47 s per
image in runs of bench_propagation.py on the same kind of VM, which moves its ratio to GraphCSPN's forward from
2.8x to 5.2x (benchmarks/README.md). Two explanations predict different things: if the machine is slower for a
while, the probes run slower beside the slow calls; if only the program is, they keep their rate. The probes are
the propagation's middle per-edge layer as one product (554,000 x 64 by 64 x 64, streamed from memory: the edges
of one 228x304 step) and a 2048 x 2048 product (mostly in cache), each timed once right after every call.
Each worker process compiles the propagation (`jaxdc.bench.programs`, batch 1), makes one untimed call, then calls
it until --seconds have passed, recording per call its wall time, its CPU time (all threads), its minor page
faults and the probes' GFLOP/s. A call is "slow" when it takes more than SLOW_FACTOR times the median of the
process's fastest tenth of calls.
--quick: 48x64, one process of 2 s (proves that it runs; its times mean nothing).
Writes NAME.{json,md} (--name, default call_stability) to --out.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from jaxdc.bench import measure, programs
from jaxdc.bench.report import machine_markdown, save_results
from jaxdc.bench.worker import run_worker_subprocess

SLOW_FACTOR = 1.3  # a call slower than this times the fastest tenth's median counts as slow
STREAM_ROWS, STREAM_WIDTH = 554_000, 64  # the middle layer's edges at 228x304, k = 8, and its width
SQUARE = 2048


def worker(spec: dict) -> dict:
    """One process: the propagation called until spec["seconds"] have passed, each call followed by the probes.

    spec: mode ("forward" or "forward_backward"), height, width (pixels), seconds. Returns spec with `calls`, one dict
    per timed call: wall_s (s), cores_busy (CPU seconds of all threads per wall second), page_faults (minor faults
    during the call), stream_gflops and square_gflops (the probes' rates right after it, GFLOP/s).
    """
    import jax
    import jax.numpy as jnp

    case = dict(programs.config_propagation("nyu"), impl="jax", form="factored", height=spec["height"],
                width=spec["width"])
    data = programs.inputs(spec["height"], spec["width"], case["channels"], case["steps"])
    fn, args = programs.jax_programs(case, data)[spec["mode"]]
    rows = STREAM_ROWS * spec["height"] * spec["width"] // (228 * 304)
    stream = (jnp.ones((rows, STREAM_WIDTH), jnp.float32), jnp.ones((STREAM_WIDTH, STREAM_WIDTH), jnp.float32))
    square = jnp.ones((SQUARE, SQUARE), jnp.float32)
    probes = {"stream": (jax.jit(lambda x, w: jnp.sum(jax.nn.relu(x @ w))), stream, 2 * rows * STREAM_WIDTH ** 2),
              "square": (jax.jit(lambda a: jnp.sum(a @ a)), (square,), 2 * SQUARE ** 3)}
    jax.block_until_ready(fn(*args))
    for probe, probe_args, _ in probes.values():
        jax.block_until_ready(probe(*probe_args))
    calls = []
    end = time.perf_counter() + spec["seconds"]
    while time.perf_counter() < end or len(calls) < 2:
        faults, cpu, start = measure.minor_page_faults(), time.process_time(), time.perf_counter()
        jax.block_until_ready(fn(*args))
        wall = time.perf_counter() - start
        call = {"wall_s": wall, "cores_busy": (time.process_time() - cpu) / wall,
                "page_faults": measure.minor_page_faults() - faults}
        for name, (probe, probe_args, flops) in probes.items():
            start = time.perf_counter()
            jax.block_until_ready(probe(*probe_args))
            call[f"{name}_gflops"] = flops / (time.perf_counter() - start) / 1e9
        calls.append(call)
    return dict(spec, calls=calls)


def summary(calls: list[dict]) -> dict:
    """Of `worker`'s calls: wall-time median and 10th / 90th percentiles (s), the share of slow calls (SLOW_FACTOR)
    and the median time of slow and other calls (s; None when there are none), the median cores busy and page
    faults per call, and the probes' median GFLOP/s after slow and after other calls."""
    wall = np.array([c["wall_s"] for c in calls])
    fastest = np.sort(wall)[:max(1, len(wall) // 10)]
    slow = wall > SLOW_FACTOR * np.median(fastest)
    out = {"calls": len(wall), "median_s": float(np.median(wall)), "p10_s": float(np.percentile(wall, 10)),
           "p90_s": float(np.percentile(wall, 90)), "slow_share": float(slow.mean()),
           "median_cores_busy": float(np.median([c["cores_busy"] for c in calls])),
           "median_page_faults": float(np.median([c["page_faults"] for c in calls]))}
    for kind, chosen in (("slow", slow), ("other", ~slow)):
        picked = [c for c, s in zip(calls, chosen) if s]
        out[f"{kind}_median_s"] = float(np.median([c["wall_s"] for c in picked])) if picked else None
        for probe in ("stream", "square"):
            out[f"{probe}_gflops_{kind}"] = float(np.median([c[f"{probe}_gflops"] for c in picked])) if picked else None
    return out


def render(report: dict) -> str:
    """The report as Markdown: machine, settings, one table row per process."""
    s = report["settings"]
    lines = [f"# Call-to-call stability of the nyu propagation ({s['mode']}, {s['height']}x{s['width']})", "",
             f"`{report['command']}`", "", machine_markdown(report["machine"], report["peak"]), "",
             f"{s['processes']} fresh processes in turn, each calling the program for {s['seconds']} s after one "
             f"untimed call. Slow: a call over {SLOW_FACTOR} x the median of its process's fastest tenth. Probes, "
             f"timed right after each call: the middle layer's product ({STREAM_ROWS:,} x {STREAM_WIDTH} by "
             f"{STREAM_WIDTH} x {STREAM_WIDTH} at 228x304) and a {SQUARE}^2 product, GFLOP/s.", "",
             "| process | calls | median s | p10 / p90 s | slow share | slow / other median s | cores busy | "
             "page faults / call | stream probe, slow / other | square probe, slow / other |",
             "| --- |" + " ---: |" * 9]

    def pair(a, b, fmt):
        return " / ".join("-" if v is None else format(v, fmt) for v in (a, b))
    for index, process in enumerate(report["processes"]):
        if "error" in process:
            lines.append(f"| {index} | error: {process['error']} |" + " |" * 8)
            continue
        m = process["summary"]
        lines.append(f"| {index} | {m['calls']} | {m['median_s']:.3f} | {m['p10_s']:.3f} / {m['p90_s']:.3f} | "
                     f"{m['slow_share']:.0%} | {pair(m['slow_median_s'], m['other_median_s'], '.3f')} | "
                     f"{m['median_cores_busy']:.2f} | {m['median_page_faults']:.0f} | "
                     f"{pair(m['stream_gflops_slow'], m['stream_gflops_other'], '.0f')} | "
                     f"{pair(m['square_gflops_slow'], m['square_gflops_other'], '.0f')} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        print(json.dumps(worker(json.loads(argv[1]))))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    parser.add_argument("--processes", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=60.0, help="calling time per process")
    parser.add_argument("--mode", choices=programs.MODES, default="forward")
    parser.add_argument("--name", default="call_stability", help="results file name (without extension)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    if args.processes < 1 or args.seconds <= 0:
        parser.error("--processes must be at least 1 and --seconds positive")
    height, width = (48, 64) if args.quick else (228, 304)
    if args.quick:
        args.processes, args.seconds = 1, 2.0
    report = {"command": "python benchmarks/bench_call_stability.py " + " ".join(argv),
              "machine": measure.machine_info(), "peak": measure.matmul_peak(),
              "settings": {"mode": args.mode, "height": height, "width": width, "processes": args.processes,
                           "seconds": args.seconds, "slow_factor": SLOW_FACTOR}, "processes": []}
    spec = {"mode": args.mode, "height": height, "width": width, "seconds": args.seconds}
    for _ in range(args.processes):
        result = run_worker_subprocess([sys.executable, os.path.abspath(__file__), "--worker"], spec,
                                       timeout_s=args.seconds + 600)
        if "calls" in result:
            result["summary"] = summary(result["calls"])
        report["processes"].append(result)
        print(render(report).splitlines()[-1], flush=True)
    paths = save_results(report, render(report), args.out, args.name)
    print("wrote", *paths)
    return 0


if __name__ == "__main__":
    sys.exit(main())
