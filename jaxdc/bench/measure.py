"""Measurement helpers shared by `jaxdc bench` and the scripts in benchmarks/: machine info, timers, a resident
memory sampler, and the two hardware bounds the throughput tables compare with (float32 matmul peak, memory
bandwidth), each measured in the same run as the numbers it bounds.
"""

from __future__ import annotations

import datetime
import importlib
import importlib.metadata
import os
import platform
import resource
import threading
import time

import numpy as np


def _version(module_name: str) -> str | None:
    """The module's __version__, else its distribution's version (rpx_benchmark has no __version__), else
    "unknown"; None when it is not installed."""
    try:
        module = importlib.import_module(module_name)
    except ImportError:
        return None
    if hasattr(module, "__version__"):
        return module.__version__
    try:
        return importlib.metadata.version(module_name.replace("_", "-"))
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _transparent_hugepages() -> str | None:
    """The kernel's transparent-hugepage mode (the bracketed word of its sysfs setting), None off Linux."""
    try:
        with open("/sys/kernel/mm/transparent_hugepage/enabled") as f:
            text = f.read()
    except OSError:
        return None
    return text[text.index("[") + 1:text.index("]")] if "[" in text else text.strip()


def machine_info(extra_modules: tuple[str, ...] = ()) -> dict:
    """CPU, core count, library versions (jax, flax, torch, numpy and `extra_modules`; None when absent), the
    date and the load average, for every results file: other processes on shared cores inflate the times. Also
    the memory settings that change CPU times through page faults: GLIBC_TUNABLES (e.g. glibc.malloc.hugetlb=1)
    and the transparent-hugepage mode."""
    import jax

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    info = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "host": platform.node(), "cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "jax": jax.__version__, "jax_backend": jax.default_backend(), "jax_device": str(jax.devices()[0]),
            "load_average_at_start": load, "glibc_tunables": os.environ.get("GLIBC_TUNABLES"),
            "transparent_hugepages": _transparent_hugepages()}
    for name in ("flax", "torch", "numpy") + tuple(extra_modules):
        info[name] = _version(name)
    return info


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


def timed_with_memory(fn, repeats: int, warmup: int = 1) -> tuple[list[float], float, float]:
    """`timed`, the peak RSS increase (MB, `PeakRss`) during the warm-up calls, or during the timed calls
    when warmup = 0, and the minor page faults per timed call (`minor_page_faults`). The sampling thread
    competes for the cores, so it stays out of timed calls when it can."""
    before = minor_page_faults()
    with PeakRss() as rss:
        sampled = timed(fn, warmup or repeats, warmup=0)
    if not warmup:
        return sampled, rss.increase_mb, (minor_page_faults() - before) / repeats
    times, faults = timed_with_faults(fn, repeats, warmup=0)
    return times, rss.increase_mb, faults


def minor_page_faults() -> int:
    """Page faults this process has taken that needed no disk read (ru_minflt): mostly first touches of newly
    mapped memory, which the kernel must zero before handing over."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def timed_with_faults(fn, repeats: int, warmup: int = 1) -> tuple[list[float], float]:
    """`timed`, and the minor page faults per timed call (`minor_page_faults`, all threads of this process)."""
    for _ in range(warmup):
        fn()
    before = minor_page_faults()
    times = timed(fn, repeats, warmup=0)
    return times, (minor_page_faults() - before) / repeats


def max_rss_mb() -> float:
    """The process's lifetime high-water resident memory (MB); Linux reports ru_maxrss in KiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def rss_mb() -> float:
    """Current resident memory (MB) from /proc/self/statm."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


class PeakRss:
    """Samples the current RSS every `interval_s` in a thread while active: `increase_mb` = peak - start.

    ru_maxrss alone cannot isolate a call: XLA's compilation (and earlier modes) raise the high-water mark
    first. JAX and torch release the GIL inside their kernels, so the sampler keeps running.
    """

    def __init__(self, interval_s: float = 0.002):
        self.interval_s, self.increase_mb = interval_s, 0.0

    def __enter__(self):
        self._start, self._peak, self._stop = rss_mb(), rss_mb(), threading.Event()

        def sample():
            while not self._stop.is_set():
                self._peak = max(self._peak, rss_mb())
                time.sleep(self.interval_s)

        self._thread = threading.Thread(target=sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.increase_mb = max(self._peak, rss_mb()) - self._start


def _best_rate(result: dict, suffix: str) -> float:
    return max(value for key, value in result.items() if key.endswith(suffix))


def matmul_peak(size: int = 1024, repeats: int = 5) -> dict:
    """Float32 matmul GFLOP/s of JAX (XLA) and torch (if installed) on this machine: the compute bound.

    Returns {"size", "jax_gflops", ["torch_gflops"], "peak_gflops" (the larger)}.
    """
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
    result["peak_gflops"] = _best_rate(result, "_gflops")
    return result


def memory_bandwidth(megabytes: int = 256, repeats: int = 5) -> dict:
    """Streaming memory bandwidth (GB/s) of JAX and torch (if installed): y = x + 1 over `megabytes` of float32,
    which reads x and writes y once, 2 * megabytes moved per call. Both write into memory they already hold (JAX
    a donated x, torch `out=`): that is the bound of the roofline's bytes column.

    JAX's fresh output is measured too: without donation each call writes a newly allocated buffer, and every
    page of it is a page fault the first time it is touched (what XLA's temporaries cost per call on CPU).
    Returns {"megabytes", "bytes_per_call", "jax_gbps", "jax_fresh_output_gbps", "fresh_output_faults_per_call",
    ["torch_gbps"], "peak_gbps" (the larger of jax_gbps and torch_gbps)}.
    """
    import jax
    import jax.numpy as jnp

    elements = megabytes * 2 ** 20 // 4
    moved = 2.0 * 4 * elements
    add_one, add_one_in_place = jax.jit(lambda a: a + 1.0), jax.jit(lambda a: a + 1.0, donate_argnums=0)
    x, held = jnp.zeros((elements,), jnp.float32), [jnp.zeros((elements,), jnp.float32)]

    def in_place():
        held[0] = add_one_in_place(held[0]).block_until_ready()

    fresh, faults = timed_with_faults(lambda: add_one(x).block_until_ready(), repeats)
    result = {"megabytes": megabytes, "bytes_per_call": moved,
              "jax_gbps": moved / float(np.median(timed(in_place, repeats))) / 1e9,
              "jax_fresh_output_gbps": moved / float(np.median(fresh)) / 1e9, "fresh_output_faults_per_call": faults}
    try:
        import torch
        t, out = torch.zeros(elements), torch.empty(elements)
        result["torch_gbps"] = moved / float(np.median(timed(lambda: torch.add(t, 1.0, out=out), repeats))) / 1e9
    except ImportError:
        pass
    result["peak_gbps"] = max(result["jax_gbps"], result.get("torch_gbps", 0.0))
    return result
