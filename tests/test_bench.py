"""The benchmark's helpers (FLOP count, pooling, memory sampling) and `jaxdc bench` end to end."""

import json
import time

import numpy as np
import pytest

from jaxdc import bench

CASE = {"height": 12, "width": 16, "k": 4, "channels": 8, "hidden": 8, "radius": 1}


def _raw_flops(steps: int, block_pixels: int) -> dict:
    """XLA's own count for the whole program, loops counted once."""
    data = bench._inputs(12, 16, 8, steps)
    programs = bench._jax_programs(dict(CASE, steps=steps, block_pixels=block_pixels), data)
    return {mode: bench._cost_flops(fn.lower(*args)) for mode, (fn, args) in programs.items()}


def test_flops_count_every_step_and_every_row_block():
    """XLA's cost analysis counts a loop body once; program_flops counts every step and block."""
    raw = {steps: _raw_flops(steps, block_pixels=12 * 16) for steps in (1, 2, 3)}  # one block
    raw_blocked = _raw_flops(2, block_pixels=3 * 16)  # four blocks of three rows
    counted = bench.program_flops(dict(CASE, steps=3, block_pixels=3 * 16), bench._inputs(12, 16, 8, 3), per_edge=False)
    for mode in ("forward", "forward_backward"):
        # Why program_flops cannot take XLA's number as it is: the scan over steps and the map over row
        # blocks are counted once however many times they run.
        assert raw[3][mode] == pytest.approx(raw[2][mode], rel=1e-6)
        assert raw_blocked[mode] < raw[2][mode]
        # A step that feeds another also updates the features: more work than the last step alone.
        step = raw[2][mode] - raw[1][mode]
        assert step > raw[1][mode] > 0
        assert counted[mode] == pytest.approx(raw[1][mode] + 2 * step, rel=1e-6)


def test_pool_rounds_pools_calls_and_recomputes_rates():
    def measured(times, rss):
        entry = {"times_s": times, "median_s": float(sorted(times)[len(times) // 2]), "gflop": 6.0,
                 "gflops_achieved": 0.0, "mpix_iter_per_s": 0.0, "peak_rss_increase_mb": rss,
                 "torch_cuda_peak_increase_mb": None, "compile_s": 1.0, "xla_temp_mb": 5.0}
        return {"impl": "jax", "height": 10, "width": 20, "steps": 3, "modes": {"forward": entry}}

    pooled = bench.pool_rounds([measured([1.0, 3.0, 2.0], 10.0), measured([4.0, 6.0], 30.0)])
    forward = pooled["modes"]["forward"]
    assert pooled["rounds"] == 2
    assert forward["times_s"] == [1.0, 3.0, 2.0, 4.0, 6.0]
    assert forward["median_s"] == 3.0
    assert forward["gflops_achieved"] == pytest.approx(2.0)
    assert forward["mpix_iter_per_s"] == pytest.approx(10 * 20 * 3 / 1e6 / 3.0)
    assert forward["peak_rss_increase_mb"] == 30.0
    assert forward["torch_cuda_peak_increase_mb"] is None


def test_timed_with_memory_samples_the_warm_up_calls_not_the_timed_ones():
    calls = []

    def fn():
        if not calls:  # the first call touches 200 MB and holds them while the sampler looks
            block = np.ones(50 * 2 ** 20, np.float32)
            time.sleep(0.05)
            del block
        calls.append(1)

    times, increase_mb = bench.timed_with_memory(fn, repeats=3, warmup=1)
    assert len(times) == 3 and len(calls) == 4
    assert increase_mb > 150
    calls.clear()
    times, _ = bench.timed_with_memory(fn, repeats=2, warmup=0)
    assert len(times) == 2 and len(calls) == 2  # no warm-up: the timed calls are the sampled ones


def test_bench_command_measures_jax_and_torch_side_by_side(torch, tmp_path, capsys):
    """`jaxdc bench` end to end at a tiny size: one worker process per implementation, both modes, saved."""
    assert bench.bench_command(parity=False, height=12, width=16, out=str(tmp_path)) == 0
    with open(tmp_path / "propagation_12x16.json") as f:
        results = {r["impl"]: r for r in json.load(f)["results"]}
    assert set(results) == {"jax", "torch"}
    for result in results.values():
        assert "error" not in result
        for mode in ("forward", "forward_backward"):
            measured = result["modes"][mode]
            assert len(measured["times_s"]) == 3 and measured["median_s"] > 0 and measured["gflop"] > 0
    assert results["jax"]["modes"]["forward_backward"]["compile_s"] > 0
    assert (tmp_path / "propagation_12x16.md").exists()
    assert "JAX speed-up over torch" in capsys.readouterr().out
