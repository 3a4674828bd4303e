"""Measurement helpers: the memory sampler, the timers, the bounds and the machine record."""

import importlib.metadata
import mmap
import time

import numpy as np
import pytest

from jaxdc.bench import measure


def test_timed_with_memory_samples_the_warm_up_calls_not_the_timed_ones():
    calls = []

    def fn():
        if not calls:  # the first call touches 200 MB and holds them while the sampler looks
            block = np.ones(50 * 2 ** 20, np.float32)
            time.sleep(0.05)
            del block
        calls.append(1)

    times, increase_mb, _ = measure.timed_with_memory(fn, repeats=3, warmup=1)
    assert len(times) == 3 and len(calls) == 4
    assert increase_mb > 150
    calls.clear()
    times, _, _ = measure.timed_with_memory(fn, repeats=2, warmup=0)
    assert len(times) == 2 and len(calls) == 2  # no warm-up: the timed calls are the sampled ones


def test_page_faults_count_first_touches_of_new_memory():
    pages = 16 * 2 ** 20 // 4096

    def touch_fresh():  # a new 16 MB mapping, every page written once
        with mmap.mmap(-1, 16 * 2 ** 20) as block:
            np.frombuffer(block, np.uint8).fill(1)

    held = np.zeros(16 * 2 ** 20, np.uint8)

    def touch_held():  # the control: the same writes into memory already faulted in
        held.fill(1)

    _, fresh = measure.timed_with_faults(touch_fresh, repeats=3)
    _, reused = measure.timed_with_faults(touch_held, repeats=3)
    assert fresh > 0.9 * pages
    assert reused < 0.05 * pages
    _, _, per_call = measure.timed_with_memory(touch_fresh, repeats=2)
    assert per_call > 0.9 * pages


def test_bounds_report_rates_of_the_work_they_time():
    peak = measure.matmul_peak(size=64, repeats=2)
    assert peak["jax_gflops"] > 0 and peak["peak_gflops"] == max(v for k, v in peak.items() if k.endswith("_gflops"))
    bandwidth = measure.memory_bandwidth(megabytes=4, repeats=2)
    assert bandwidth["bytes_per_call"] == 2 * 4 * 2 ** 20  # x read once, y written once
    assert bandwidth["jax_gbps"] > 0 and bandwidth["jax_fresh_output_gbps"] > 0
    assert bandwidth["fresh_output_faults_per_call"] >= 0
    assert bandwidth["peak_gbps"] == max(bandwidth["jax_gbps"], bandwidth.get("torch_gbps", 0.0))


def test_machine_info_records_versions_and_absent_modules():
    info = measure.machine_info(extra_modules=("numpy", "a_module_that_is_not_installed"))
    assert info["numpy"] == np.__version__
    assert info["a_module_that_is_not_installed"] is None
    assert info["cores"] >= 1 and info["jax"]
    assert "glibc_tunables" in info and "transparent_hugepages" in info


def test_a_module_without_version_gets_its_distributions(tmp_path, monkeypatch):
    """typing_extensions (installed with jax) has no __version__: its distribution's version stands in. A module
    that no distribution of its name installed is "unknown", not a guess."""
    import typing_extensions

    assert not hasattr(typing_extensions, "__version__")
    (tmp_path / "jaxdc_no_version_module.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    info = measure.machine_info(extra_modules=("jaxdc_no_version_module", "typing_extensions", "pytest"))
    assert info["typing_extensions"] == importlib.metadata.version("typing-extensions")
    assert info["jaxdc_no_version_module"] == "unknown"
    assert info["pytest"] == pytest.__version__


def test_timed_runs_warm_up_calls_untimed():
    calls = []
    times = measure.timed(lambda: calls.append(1), repeats=2, warmup=3)
    assert len(calls) == 5 and len(times) == 2
    assert all(t >= 0 for t in times)
    with pytest.raises(ZeroDivisionError):  # the function's own errors come through
        measure.timed(lambda: 1 / 0, repeats=1, warmup=0)
