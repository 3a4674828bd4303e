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
