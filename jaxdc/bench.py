"""Propagation throughput, JAX vs the PyTorch reference, and the `jaxdc bench` command.

One benchmark case runs in its own process (`python -m jaxdc.bench --worker '<json>'`) so that its memory
belongs to it alone and no case warms another's caches (or compilation cache). A case
times one implementation ("jax": `jaxdc.model.propagation.Propagation`, efficient form; "torch":
`jaxdc.reference.propagation.Propagation`, per edge) on one image (batch 1) in two modes:

- forward: the T-step propagation, depths (T, 1, H, W, 1) out (torch under `no_grad`);
- forward_backward: the gradient of sum(w * depths) (fixed random w) w.r.t. every parameter, the guidance
  features and D0, i.e. what a training step asks of the propagation.

Per mode it reports the median wall time over `repeats` calls after `warmup` (default 1) untimed calls,
mega-pixel-iterations per second (H * W * T / 1e6 / median), the JAX compile time (separately; never inside
the timings), the peak resident memory above the level before them during the warm-up calls, or the timed
calls when there is no warm-up (`timed_with_memory`: the sampling thread stays out of timed calls), XLA's
temporary buffer size for JAX (`compiled.memory_analysis()`), and
the FLOPs XLA's cost analysis counts, extrapolated over the T steps from the one- and two-step programs
(`program_flops`; for torch: the count of the JAX per-edge form, the same maths, less the last step's
unused feature update that torch also computes), with the achieved GFLOP/s and its fraction of a float32
matmul peak measured in the same run (`matmul_peak`). XLA's count covers the dots and elementwise
arithmetic; gathers, scatters and top-k move data and count (almost) nothing, so the fraction is a lower
bound of the hardware use.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time

import numpy as np

from jaxdc.reference.scene import make_scene

PAPER_DEFAULTS = {"k": 8, "channels": 32, "steps": 6}  # k, C, T of issue 7 unless a sweep says otherwise
MODES = ("forward", "forward_backward")


def machine_info() -> dict:
    """CPU, core count, library versions and the date, for every results file."""
    import flax
    import jax

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    try:
        import torch
        torch_version = torch.__version__
    except ImportError:
        torch_version = None
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "host": platform.node(), "cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "jax": jax.__version__, "jax_backend": jax.default_backend(), "flax": flax.__version__,
            "torch": torch_version, "numpy": np.__version__, "load_average_at_start": load}


def timed(fn, repeats: int, warmup: int = 1) -> list[float]:
    """Wall times (s) of `repeats` calls of fn() after `warmup` untimed calls; fn must block until done."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times


def timed_with_memory(fn, repeats: int, warmup: int = 1) -> tuple[list[float], float]:
    """`timed`, and the peak RSS increase (MB, `PeakRss`) during the warm-up calls, or during the timed calls
    when warmup = 0: the sampling thread slowed timed calls by 2-8 % on 2 cores, so it stays out of them."""
    with PeakRss() as rss:
        sampled = timed(fn, warmup or repeats, warmup=0)
    return (timed(fn, repeats, warmup=0) if warmup else sampled), rss.increase_mb


def matmul_peak(size: int = 1024, repeats: int = 5) -> dict:
    """Float32 matmul GFLOP/s of JAX (XLA) and torch (if installed) on this machine: the peak to compare with."""
    import jax
    import jax.numpy as jnp

    a = jnp.asarray(np.random.default_rng(0).normal(size=(size, size)), jnp.float32)
    dot = jax.jit(jnp.dot)
    flops = 2.0 * size ** 3
    result = {"size": size,
              "jax_gflops": flops / float(np.median(timed(lambda: dot(a, a).block_until_ready(), repeats))) / 1e9}
    try:
        import torch
        t = torch.tensor(np.asarray(a))
        result["torch_gflops"] = flops / float(np.median(timed(lambda: t @ t, repeats))) / 1e9
    except ImportError:
        pass
    result["peak_gflops"] = max(v for key, v in result.items() if key.endswith("_gflops"))
    return result


def _inputs(height: int, width: int, channels: int, steps: int) -> dict:
    """Batch-1 propagation inputs (numpy float32) from the parity scene generator, plus the objective weights."""
    rng = np.random.default_rng(0)
    scene = make_scene(0, 1, height, width, adjacent=1)
    return {"guidance": rng.normal(size=(1, height, width, channels)).astype(np.float32),
            "depth": scene["depth"], "sparse": scene["sparse"], "K": scene["K"],
            "w": rng.normal(size=(steps, 1, height, width, 1)).astype(np.float32)}


def _model_config(case: dict):
    from jaxdc.model.config import ModelConfig
    blocks = {"propagation_block_pixels": case["block_pixels"]} if "block_pixels" in case else {}
    return ModelConfig(guidance_channels=case["channels"], mlp_hidden=case.get("hidden", 32),
                       propagation_steps=case["steps"], num_neighbours=case["k"],
                       window_radius=case.get("radius", 3), remat=case.get("remat", False), **blocks)


def max_rss_mb() -> float:
    """The process's lifetime high-water resident memory (MB); Linux reports ru_maxrss in KiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _rss_mb() -> float:
    """Current resident memory (MB) from /proc/self/statm."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


class PeakRss:
    """Samples the current RSS every `interval_s` in a thread while active: `increase_mb` = peak - start.

    ru_maxrss alone cannot isolate a call: XLA's compilation (and earlier modes) raise the high-water mark
    first. Both implementations release the GIL inside their kernels, so the sampler keeps running.
    """

    def __init__(self, interval_s: float = 0.002):
        self.interval_s, self.increase_mb = interval_s, 0.0

    def __enter__(self):
        import threading

        self._start, self._peak, self._stop = _rss_mb(), _rss_mb(), threading.Event()

        def sample():
            while not self._stop.is_set():
                self._peak = max(self._peak, _rss_mb())
                time.sleep(self.interval_s)

        self._thread = threading.Thread(target=sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.increase_mb = max(self._peak, _rss_mb()) - self._start


def _cost_flops(compiled_or_lowered) -> float:
    cost = compiled_or_lowered.cost_analysis()
    if isinstance(cost, (list, tuple)):  # older JAX returned one dict per device program
        cost = cost[0]
    return float(cost.get("flops", 0.0)) if cost else 0.0


def _jax_programs(case: dict, data: dict):
    """name -> (jitted function, args) for the forward and forward+backward programs of the JAX module."""
    import jax
    import jax.numpy as jnp
    from flax import nnx

    from jaxdc.model.propagation import Propagation

    graphdef, params = nnx.split(Propagation(_model_config(case), rngs=nnx.Rngs(0)))
    per_edge = case.get("per_edge", False)

    def forward(params, guidance, depth, sparse, K):
        return nnx.merge(graphdef, params)(guidance, depth, sparse, K, per_edge=per_edge)

    def objective(params, guidance, depth, sparse, K, w):
        return jnp.sum(forward(params, guidance, depth, sparse, K) * w)

    args = tuple(jnp.asarray(data[key]) for key in ("guidance", "depth", "sparse", "K"))
    return {"forward": (jax.jit(forward), (params,) + args),
            "forward_backward": (jax.jit(jax.grad(objective, argnums=(0, 1, 2))),
                                 (params,) + args + (jnp.asarray(data["w"]),))}


def program_flops(case: dict, data: dict, per_edge: bool) -> dict:
    """FLOPs per mode of the JAX program (per_edge: the per-edge form, the maths torch runs) for case["steps"].

    XLA's cost analysis counts the body of a loop once. The propagation runs T - 1 steps in a lax.scan and the
    last step on its own (without its dead feature update), so this lowers the one- and two-step programs
    in one row block (the lax.map over blocks; the same maths), which have no loop over steps, and
    extrapolates: flops(T) = flops(2) + (T - 2) * (flops(2) - flops(1)).
    """
    def count(steps: int) -> dict:
        programs = _jax_programs(dict(case, steps=steps, per_edge=per_edge,
                                      block_pixels=case["height"] * case["width"]),
                                 dict(data, w=data["w"][:steps]))
        return {mode: _cost_flops(fn.lower(*args)) for mode, (fn, args) in programs.items()}

    one = count(1)
    if case["steps"] == 1:
        return one
    two = count(2)
    return {mode: two[mode] + (case["steps"] - 2) * (two[mode] - one[mode]) for mode in one}


def run_case(case: dict) -> dict:
    """Measures one case in this process.

    case: impl ("jax" or "torch"), height, width, k, channels, steps, repeats, modes (subset of MODES);
    optional warmup (untimed calls first, default 1), hidden (MLP width, 32), radius (window, 3), remat,
    block_pixels (ModelConfig.propagation_block_pixels; default: the ModelConfig default).
    """
    data = _inputs(case["height"], case["width"], case["channels"], case["steps"])
    pixels_iterations = case["height"] * case["width"] * case["steps"]
    result = dict(case, modes={})
    if case["impl"] == "jax":
        import jax

        programs = _jax_programs(case, data)
        flops = program_flops(case, data, per_edge=False)
        runners = {}
        for mode in case["modes"]:
            fn, args = programs[mode]
            start = time.perf_counter()
            compiled = fn.lower(*args).compile()
            compile_s = time.perf_counter() - start
            memory = compiled.memory_analysis()
            runners[mode] = (lambda c=compiled, a=args: jax.block_until_ready(c(*a)), compile_s,
                             flops[mode], memory.temp_size_in_bytes / 2 ** 20 if memory else None)
        flops_source = "xla cost analysis of the efficient form (`program_flops`)"
    else:
        import torch

        from jaxdc.reference.propagation import Propagation as TorchPropagation

        torch.set_num_threads(os.cpu_count())
        device = torch.device(case.get("torch_device", "cpu"))
        module = TorchPropagation.from_config(_model_config(case)).to(device)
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

        flops = program_flops(case, data, per_edge=True)
        runners = {mode: ({"forward": forward, "forward_backward": forward_backward}[mode], None, flops[mode], None)
                   for mode in case["modes"]}
        flops_source = "xla cost analysis of the JAX per-edge form, the same maths (`program_flops`)"
    for mode in case["modes"]:
        fn, compile_s, flops, temp_mb = runners[mode]
        cuda_before = _cuda_reset_peak(case)
        times, rss_increase_mb = timed_with_memory(fn, case["repeats"], case.get("warmup", 1))
        median = float(np.median(times))
        result["modes"][mode] = {
            "times_s": times, "median_s": median, "compile_s": compile_s,
            "mpix_iter_per_s": pixels_iterations / 1e6 / median, "gflop": flops / 1e9,
            "gflops_achieved": flops / median / 1e9,
            "peak_rss_increase_mb": rss_increase_mb, "xla_temp_mb": temp_mb,
            "torch_cuda_peak_increase_mb": _cuda_peak_increase(case, cuda_before)}
    result["flops_source"] = flops_source
    result["max_rss_mb"] = max_rss_mb()  # whole process, compilation included
    return result


def pool_rounds(rounds: list[dict]) -> dict:
    """One result from several `run_case` results of the same case (e.g. measured alternately with another
    implementation): the timed calls pooled, medians and rates recomputed, memory the largest seen."""
    first = rounds[0]
    pixels_iterations = first["height"] * first["width"] * first["steps"]
    pooled = dict(first, modes={}, rounds=len(rounds))
    for mode, entry in first["modes"].items():
        entries = [r["modes"][mode] for r in rounds]
        times = [t for e in entries for t in e["times_s"]]
        median = float(np.median(times))
        peaks = {key: max((e[key] for e in entries if e[key] is not None), default=None)
                 for key in ("peak_rss_increase_mb", "torch_cuda_peak_increase_mb")}
        pooled["modes"][mode] = dict(entry, times_s=times, median_s=median, gflops_achieved=entry["gflop"] / median,
                                     mpix_iter_per_s=pixels_iterations / 1e6 / median, **peaks)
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


def run_worker_subprocess(command: list[str], spec: dict, timeout_s: float) -> dict:
    """Runs `command + [json(spec)]` in a fresh Python process and returns the last JSON line it prints.

    A fresh process per case gives each its own peak-memory reading and survives a case being killed
    (e.g. for memory): then the spec comes back with an `error` field instead of results.
    """
    try:
        done = subprocess.run(command + [json.dumps(spec)], capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return dict(spec, error=f"timed out after {timeout_s:.0f} s")
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
        return dict(spec, error=f"exit code {done.returncode}: {' | '.join(tail)}")
    return json.loads(lines[-1])


def run_case_subprocess(case: dict, timeout_s: float = 1800) -> dict:
    """run_case in a fresh Python process (`run_worker_subprocess`)."""
    return run_worker_subprocess([sys.executable, "-m", "jaxdc.bench", "--worker"], case, timeout_s)


def breakdown(height: int, width: int, repeats: int = 3, k: int = 8, channels: int = 32) -> dict:
    """Where one propagation step's time goes, per implementation: neighbour search, gathers, the rest (MLPs).

    Each part is timed as its own program on the same inputs (step = whole step): JAX parts are jitted,
    forward and forward+backward (the neighbour search has no backward: its indices carry no gradient);
    the remainder step - neighbours - gather is the MLPs, softmax and weighted sums. Times in ms.
    """
    import jax
    import jax.numpy as jnp
    from flax import nnx

    from jaxdc.geometry import gather_neighbours
    from jaxdc.model.propagation import Propagation

    case = {"k": k, "channels": channels, "steps": 1}
    data = _inputs(height, width, channels, 1)
    module = Propagation(_model_config(case), rngs=nnx.Rngs(0))
    graphdef, params = nnx.split(module)
    x, d, s, K = (jnp.asarray(data[key]) for key in ("guidance", "depth", "sparse", "K"))
    index = module.neighbours(d, K)[0]
    hidden = module.phi.first.kernel.shape[-1]
    # The efficient step gathers 2 * hidden + 4 channels per edge, from three tables (W_b x of phi, of psi,
    # and [depth, position]); timed here as one table of that width.
    table = jnp.asarray(np.random.default_rng(0).normal(size=(1, height, width, 2 * hidden + 4)), jnp.float32)

    def step(p, x, d):
        return nnx.merge(graphdef, p).step(x, d, s, K)

    def step_objective(p, x, d):
        x_new, d_new = step(p, x, d)
        return jnp.sum(x_new) + jnp.sum(d_new)

    parts = {
        "neighbours (backproject + window top-k)": (jax.jit(lambda d: module.neighbours(d, K)[:2]), (d,), None),
        # value_and_grad: with grad alone XLA would drop the forward gather (the cotangent does not need it).
        "gather (efficient-form table)": (jax.jit(gather_neighbours), (table, index), jax.jit(jax.value_and_grad(
            lambda t, i: jnp.sum(gather_neighbours(t, i))))),
        "whole step": (jax.jit(step), (params, x, d),
                       jax.jit(jax.value_and_grad(step_objective, argnums=(0, 1, 2)))),
    }
    out = {"jax": {}, "torch": {}}
    for name, (fwd, args, fwd_bwd) in parts.items():
        entry = {"forward_ms": 1e3 * float(np.median(timed(lambda: jax.block_until_ready(fwd(*args)), repeats)))}
        if fwd_bwd is not None:
            entry["forward_backward_ms"] = 1e3 * float(np.median(
                timed(lambda: jax.block_until_ready(fwd_bwd(*args)), repeats)))
        out["jax"][name] = entry
    try:
        out["torch"] = _torch_breakdown(data, case, repeats)
    except ImportError:
        out.pop("torch")
    for impl in out.values():
        step_entry, rest = impl["whole step"], {}
        for mode in ("forward_ms", "forward_backward_ms"):
            used = sum(part.get(mode, part["forward_ms"]) for name, part in impl.items() if name != "whole step")
            rest[mode] = step_entry[mode] - used
        impl["rest (MLPs, softmax, weighted sums)"] = rest
    return out


def _torch_breakdown(data: dict, case: dict, repeats: int) -> dict:
    import torch

    from jaxdc.reference.geometry import backproject, gather_neighbours, window_topk_neighbours
    from jaxdc.reference.propagation import Propagation as TorchPropagation

    torch.set_num_threads(os.cpu_count())
    module = TorchPropagation.from_config(_model_config(case))
    x, d, s, K = (torch.tensor(data[key]) for key in ("guidance", "depth", "sparse", "K"))
    with torch.no_grad():
        index = window_topk_neighbours(backproject(d, K), d > 0, case["k"], 3).index
    # The per-edge step gathers [x, depth, position]: C + 4 channels.
    table = torch.randn(1, x.shape[1], x.shape[2], case["channels"] + 4)

    def neighbours():
        with torch.no_grad():
            window_topk_neighbours(backproject(d, K), d > 0, case["k"], 3)

    def gather(grad: bool):
        values = table.clone().requires_grad_(grad)
        out = gather_neighbours(values, index)
        if grad:
            out.sum().backward()

    def step(grad: bool):
        module.zero_grad(set_to_none=True)
        xs, ds = x.clone().requires_grad_(grad), d.clone().requires_grad_(grad)
        with torch.set_grad_enabled(grad):
            x_new, d_new = module.step(xs, ds, s, K)
            if grad:
                (x_new.sum() + d_new.sum()).backward()

    def ms(fn):
        return 1e3 * float(np.median(timed(fn, repeats)))

    return {"neighbours (backproject + window top-k)": {"forward_ms": ms(neighbours)},
            "gather (per-edge table)": {"forward_ms": ms(lambda: gather(False)),
                                        "forward_backward_ms": ms(lambda: gather(True))},
            "whole step": {"forward_ms": ms(lambda: step(False)), "forward_backward_ms": ms(lambda: step(True))}}


def case_markdown(results: list[dict], peak_gflops: float) -> str:
    """Markdown table of measured cases (one row per case and mode)."""
    head = ("| impl | H x W | k | C | T | mode | median s/img | Mpix-iter/s | compile s | peak RSS +MB "
            "| XLA temp MB | GFLOP | GFLOP/s | % matmul peak |\n|" + " --- |" * 14)
    rows = [head]
    for r in results:
        size = f"{r['height']}x{r['width']}"
        if "error" in r:
            rows.append(f"| {r['impl']} | {size} | {r['k']} | {r['channels']} | {r['steps']} | - | "
                        f"failed: {r['error']} |" + " |" * 8)
            continue
        for mode, m in r["modes"].items():
            compile_s = "-" if m["compile_s"] is None else f"{m['compile_s']:.1f}"
            temp = "-" if m["xla_temp_mb"] is None else f"{m['xla_temp_mb']:.0f}"
            rows.append(f"| {r['impl']} | {size} | {r['k']} | {r['channels']} | {r['steps']} | {mode} "
                        f"| {m['median_s']:.3f} | {m['mpix_iter_per_s']:.3g} | {compile_s} "
                        f"| {m['peak_rss_increase_mb']:.0f} | {temp} | {m['gflop']:.3g} "
                        f"| {m['gflops_achieved']:.2f} | {100 * m['gflops_achieved'] / peak_gflops:.1f} |")
        for mode in r.get("skipped_modes", {}):
            rows.append(f"| {r['impl']} | {size} | {r['k']} | {r['channels']} | {r['steps']} | {mode} | "
                        f"skipped: {r['skipped_modes'][mode]} |" + " |" * 8)
    return "\n".join(rows)


def speedups(results: list[dict]) -> list[dict]:
    """torch median / JAX median for every (size, k, C, T, mode) measured by both."""
    def key(r):
        return (r["height"], r["width"], r["k"], r["channels"], r["steps"])

    jax_rows = {key(r): r for r in results if r["impl"] == "jax" and "error" not in r}
    out = []
    for r in results:
        if r["impl"] != "torch" or "error" in r or key(r) not in jax_rows:
            continue
        for mode, m in r["modes"].items():
            if mode in jax_rows[key(r)]["modes"]:
                out.append({"height": r["height"], "width": r["width"], "k": r["k"], "channels": r["channels"],
                            "steps": r["steps"], "mode": mode,
                            "speedup": m["median_s"] / jax_rows[key(r)]["modes"][mode]["median_s"]})
    return out


def speedup_markdown(rows: list[dict]) -> str:
    lines = ["| H x W | k | C | T | mode | JAX speed-up over torch |", "| --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {r['height']}x{r['width']} | {r['k']} | {r['channels']} | {r['steps']} | {r['mode']} "
              f"| {r['speedup']:.1f}x |" for r in rows]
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


def _load(machine: dict):
    load = machine.get("load_average_at_start")
    return None if load is None else tuple(round(v, 1) for v in load)


def machine_markdown(machine: dict, peak: dict) -> str:
    torch_peak = f", torch {peak['torch_gflops']:.0f}" if "torch_gflops" in peak else ""
    return (f"Machine: {machine['cpu']}, {machine['cores']} cores, backend {machine['jax_backend']}; "
            f"jax {machine['jax']}, flax {machine['flax']}, torch {machine['torch']}, numpy {machine['numpy']}, "
            f"Python {machine['python']}; {machine['date']}; load average at start {_load(machine)}.\n"
            f"Float32 matmul peak ({peak['size']}^2): JAX {peak['jax_gflops']:.0f}{torch_peak} GFLOP/s "
            f"(the % column uses {peak['peak_gflops']:.0f}).")


def _parity_markdown(rows) -> str:
    lines = ["| check | measure | error | tolerance | ok |", "| --- | --- | --- | --- | --- |"]
    for r in rows:
        verdict = ("yes" if r.ok else "NO") if math.isfinite(r.tolerance) else "(info)"
        tolerance = f"{r.tolerance:.0e}" if math.isfinite(r.tolerance) else "-"
        lines.append(f"| {r.name} | {r.kind} | {r.error:.2e} | {tolerance} | {verdict} |")
    return "\n".join(lines)


def bench_command(parity: bool, height: int, width: int, out: str | None) -> int:
    """`jaxdc bench`: JAX vs torch numerics (--parity) or propagation throughput at H x W (k=8, C=32, T=6).

    Returns the exit code: 1 when a parity check fails (or torch is missing for --parity), else 0.
    """
    machine = machine_info()
    if parity:
        try:
            from jaxdc.reference.parity import run_parity
        except ImportError as e:
            print(f"jaxdc bench --parity needs torch (pip install torch==2.13.0): {e}")
            return 1
        rows = run_parity(height, width)
        text = (f"# JAX vs PyTorch parity at {height}x{width} (batch 1; float32 unless a row says float64)\n\n"
                f"{_parity_markdown(rows)}")
        print(text)
        if out:
            report = {"machine": machine, "height": height, "width": width,
                      "rows": [dict(r.__dict__, ok=r.ok, tolerance=r.tolerance if math.isfinite(r.tolerance) else None)
                               for r in rows]}
            print("saved:", *save_results(report, text, out, f"parity_{height}x{width}"))
        return 0 if all(r.ok for r in rows) else 1
    peak = matmul_peak()
    base = dict(height=height, width=width, repeats=3, modes=list(MODES), **PAPER_DEFAULTS)
    impls = ["jax"]
    try:
        import torch  # noqa: F401
        impls.append("torch")
    except ImportError:
        print("torch not installed: JAX only (pip install torch==2.13.0 for the side-by-side comparison)")
    results = [run_case_subprocess(dict(base, impl=impl)) for impl in impls]
    text = (f"# Propagation throughput at {height}x{width}\n\n{machine_markdown(machine, peak)}\n\n"
            f"{case_markdown(results, peak['peak_gflops'])}\n\n{speedup_markdown(speedups(results))}")
    print(text)
    if out:
        print("saved:", *save_results({"machine": machine, "matmul_peak": peak, "results": results}, text, out,
                                      f"propagation_{height}x{width}"))
    return 0


def _worker_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description="run one benchmark case and print its JSON result")
    parser.add_argument("--worker", required=True, help="case as JSON")
    case = json.loads(parser.parse_args(argv).worker)
    print(json.dumps(run_case(case)))
    return 0


if __name__ == "__main__":
    sys.exit(_worker_main(sys.argv[1:]))
