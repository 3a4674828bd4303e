"""The benchmark's FLOP count (jaxdc.bench.program_flops): XLA's cost analysis counts a loop body once."""

import pytest

from jaxdc import bench

CASE = {"height": 12, "width": 16, "k": 4, "channels": 8, "hidden": 8, "radius": 1}


def _raw_flops(steps: int, row_blocks: int) -> dict:
    """XLA's own count for the whole program, loops counted once."""
    data = bench._inputs(12, 16, 8, steps)
    programs = bench._jax_programs(dict(CASE, steps=steps, row_blocks=row_blocks), data)
    return {mode: bench._cost_flops(fn.lower(*args)) for mode, (fn, args) in programs.items()}


def test_flops_count_every_step_and_every_row_block():
    raw = {steps: _raw_flops(steps, row_blocks=1) for steps in (1, 2, 3)}
    raw_blocked = _raw_flops(2, row_blocks=4)
    counted = bench.program_flops(dict(CASE, steps=3, row_blocks=4), bench._inputs(12, 16, 8, 3), per_edge=False)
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
