"""One benchmark case measured in its own process, and the protocol between that process and its caller.

`python -m jaxdc.bench --worker '<case json>'` runs `run_case` and prints its result as the last JSON line;
`run_case_subprocess` starts it and reads that line back. A fresh process per case gives each its own memory
reading, warms no other case's caches (or compilation cache), and survives a case being killed (e.g. for
memory): the case then comes back with an `error` field instead of results.

Per mode a result holds the wall times of `repeats` calls after `warmup` (default 1) untimed calls and their
median, mega-pixel-iterations per second (H * W * T / 1e6 / median), the JAX compile time (separately, never
inside the timings), the peak resident memory above the level before them and the page faults per timed call
(`measure.timed_with_memory`), XLA's temporary buffer size for JAX, the FLOPs of the case's algorithm (`programs.program_flops`; GraphCSPN:
torch's FlopCounterMode) with the GFLOP/s achieved, and the bytes the algorithm must move
(`roofline.propagation_bytes`) with the GB/s that implies. The caller relates both to the bounds measured in
its own run (matmul peak, memory bandwidth).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from jaxdc.bench import graphcspn, measure, programs, roofline


def _jax_runners(case: dict, data: dict) -> tuple[dict, dict, str]:
    import jax

    compiled_programs = programs.jax_programs(case, data)
    flops = programs.program_flops(case, data)
    runners = {}
    for mode in case["modes"]:
        fn, args = compiled_programs[mode]
        start = time.perf_counter()
        compiled = fn.lower(*args).compile()
        compile_s = time.perf_counter() - start
        memory = compiled.memory_analysis()
        runners[mode] = (lambda c=compiled, a=args: jax.block_until_ready(c(*a)), compile_s,
                         memory.temp_size_in_bytes / 2 ** 20 if memory else None)
    return runners, flops, f"xla cost analysis of the JAX {case['form']} form (`program_flops`)"


def _torch_runners(case: dict, data: dict) -> tuple[dict, dict, str]:
    import torch

    torch.set_num_threads(os.cpu_count())
    device = torch.device(case.get("torch_device", "cpu"))
    module = programs.torch_propagation(case).to(device)
    t = {key: torch.tensor(value, device=device) for key, value in data.items()}
    # CUDA kernels run asynchronously: wait for them so the wall time covers the work.
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)

    def forward():
        with torch.no_grad():
            module(t["guidance"], t["depth"], t["sparse"], t["K"])
        sync()

    def forward_backward():
        module.zero_grad(set_to_none=True)
        guidance, depth = t["guidance"].clone().requires_grad_(), t["depth"].clone().requires_grad_()
        (module(guidance, depth, t["sparse"], t["K"]) * t["w"]).sum().backward()
        sync()

    calls = {"forward": forward, "forward_backward": forward_backward}
    runners = {mode: (calls[mode], None, None) for mode in case["modes"]}
    source = f"xla cost analysis of the JAX {case['form']} form, the same maths (`program_flops`)"
    return runners, programs.program_flops(case, data), source


def _graphcspn_runners(case: dict, data: dict) -> tuple[dict, dict, str]:
    calls, flops = graphcspn.runners(case, data)
    return ({mode: (call, None, None) for mode, call in calls.items()}, flops,
            "torch FlopCounterMode (matrix products and convolutions only)")


def run_case(case: dict) -> dict:
    """Measures one case in this process (see `jaxdc.bench.programs` for the case's keys; GraphCSPN: impl
    "graphcspn", path, height, width, steps (1: it has no steps of ours)). Also: repeats, modes (subset of
    MODES), optional warmup (untimed calls first, default 1), torch_device (torch impls, default cpu)."""
    data = programs.inputs(case["height"], case["width"], case.get("channels", 1), case["steps"])
    build = {"jax": _jax_runners, "torch": _torch_runners, "graphcspn": _graphcspn_runners}[case["impl"]]
    runners, flops, flops_source = build(case, data)
    pixels_iterations = case["height"] * case["width"] * case["steps"]
    result = dict(case, modes={}, flops_source=flops_source)
    for mode in case["modes"]:
        fn, compile_s, temp_mb = runners[mode]
        cuda_before = _cuda_reset_peak(case)
        times, rss_increase_mb, faults = measure.timed_with_memory(fn, case["repeats"], case.get("warmup", 1))
        median = float(np.median(times))
        moved = None if case["impl"] == "graphcspn" else roofline.propagation_bytes(case, mode)
        result["modes"][mode] = {
            "times_s": times, "median_s": median, "compile_s": compile_s,
            "mpix_iter_per_s": pixels_iterations / 1e6 / median, "gflop": flops[mode] / 1e9,
            "gflops_achieved": flops[mode] / median / 1e9,
            "model_gb": None if moved is None else moved / 1e9,
            "gbps_achieved": None if moved is None else moved / median / 1e9,
            "peak_rss_increase_mb": rss_increase_mb, "xla_temp_mb": temp_mb, "page_faults_per_call": faults,
            "torch_cuda_peak_increase_mb": _cuda_peak_increase(case, cuda_before)}
    result["max_rss_mb"] = measure.max_rss_mb()  # whole process, compilation included
    return result


def pool_rounds(rounds: list[dict]) -> dict:
    """One result from several `run_case` results of the same case (e.g. measured alternately with another
    implementation): the timed calls pooled, medians and rates recomputed, memory the largest seen, page faults
    per call the median of the rounds'."""
    first = rounds[0]
    pixels_iterations = first["height"] * first["width"] * first["steps"]
    pooled = dict(first, modes={}, rounds=len(rounds))
    for mode, entry in first["modes"].items():
        entries = [r["modes"][mode] for r in rounds]
        times = [t for e in entries for t in e["times_s"]]
        median = float(np.median(times))
        peaks = {key: max((e[key] for e in entries if e[key] is not None), default=None)
                 for key in ("peak_rss_increase_mb", "torch_cuda_peak_increase_mb")}
        gbps = None if entry.get("model_gb") is None else entry["model_gb"] / median
        faults = [e["page_faults_per_call"] for e in entries if e.get("page_faults_per_call") is not None]
        peaks["page_faults_per_call"] = float(np.median(faults)) if faults else None
        pooled["modes"][mode] = dict(entry, times_s=times, median_s=median, gflops_achieved=entry["gflop"] / median,
                                     gbps_achieved=gbps, mpix_iter_per_s=pixels_iterations / 1e6 / median, **peaks)
    return pooled


def _cuda_reset_peak(case: dict) -> float | None:
    """For a torch case on CUDA: reset the allocator's peak and return the memory in use now (MB)."""
    if case["impl"] != "torch" or case.get("torch_device", "cpu") == "cpu":
        return None
    import torch
    torch.cuda.reset_peak_memory_stats()
    return torch.cuda.memory_allocated() / 2 ** 20


def _cuda_peak_increase(case: dict, before: float | None) -> float | None:
    if before is None:
        return None
    import torch
    return torch.cuda.max_memory_allocated() / 2 ** 20 - before


def child_environment(changes: dict[str, str | None] | None) -> dict[str, str] | None:
    """This process's environment with `changes` applied (a value None removes the variable); None: unchanged."""
    if not changes:
        return None
    env = dict(os.environ)
    for name, value in changes.items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = value
    return env


def run_worker_subprocess(command: list[str], spec: dict, timeout_s: float,
                          env: dict[str, str | None] | None = None) -> dict:
    """Runs `command + [json(spec)]` in a fresh Python process (its environment changed by `env`, see
    `child_environment`) and returns the last JSON line it prints, or the spec with an `error` field (exit code
    and the last lines of its output, or the time-out)."""
    try:
        done = subprocess.run(command + [json.dumps(spec)], capture_output=True, text=True, timeout=timeout_s,
                              env=child_environment(env))
    except subprocess.TimeoutExpired:
        return dict(spec, error=f"timed out after {timeout_s:.0f} s")
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
        return dict(spec, error=f"exit code {done.returncode}: {' | '.join(tail)}")
    return json.loads(lines[-1])


def run_case_subprocess(case: dict, timeout_s: float = 1800, env: dict[str, str | None] | None = None) -> dict:
    """run_case in a fresh Python process (`run_worker_subprocess`)."""
    return run_worker_subprocess([sys.executable, "-m", "jaxdc.bench", "--worker"], case, timeout_s, env)


def worker_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxdc.bench",
                                     description="run one benchmark case and print its JSON result")
    parser.add_argument("--worker", required=True, help="case as JSON")
    case = json.loads(parser.parse_args(argv).worker)
    print(json.dumps(run_case(case)))
    return 0
