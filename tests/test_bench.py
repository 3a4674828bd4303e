"""The benchmark's FLOP count (jaxdc.bench.program_flops): XLA's cost analysis counts a loop body once."""

import pytest

from jaxdc import bench


def test_flops_count_every_step_and_every_row_block():
    case = {"height": 12, "width": 16, "k": 4, "channels": 8, "hidden": 8, "radius": 1}
    data = bench._inputs(12, 16, 8, 2)
    one = bench.program_flops(dict(case, steps=1, row_blocks=1), dict(data, w=data["w"][:1]), per_edge=False)
    two = bench.program_flops(dict(case, steps=2, row_blocks=4), data, per_edge=False)
    for mode in ("forward", "forward_backward"):
        assert one[mode] > 0
        assert two[mode] == pytest.approx(2 * one[mode], rel=1e-6)  # blocks change nothing, T multiplies
