"""FLOP counts of the benchmarked programs and the roofline's byte model."""

import numpy as np
import pytest

from jaxdc.bench import programs, roofline

CASE = {"height": 12, "width": 16, "k": 4, "channels": 8, "hidden": 8, "layers": 3, "radius": 1, "form": "factored"}


def _raw_flops(steps: int, block_pixels: int, form: str = "factored") -> dict:
    """XLA's own count for the whole program, loops counted once."""
    data = programs.inputs(12, 16, 8, steps)
    compiled = programs.jax_programs(dict(CASE, steps=steps, block_pixels=block_pixels, form=form), data)
    return {mode: programs.cost_flops(fn.lower(*args)) for mode, (fn, args) in compiled.items()}


def test_flops_count_every_step_and_every_row_block():
    """XLA's cost analysis counts a loop body once; program_flops counts every step and block."""
    raw = {steps: _raw_flops(steps, block_pixels=12 * 16) for steps in (1, 2, 3)}  # one block
    raw_blocked = _raw_flops(2, block_pixels=3 * 16)  # four blocks of three rows
    counted = programs.program_flops(dict(CASE, steps=3, block_pixels=3 * 16), programs.inputs(12, 16, 8, 3))
    for mode in programs.MODES:
        # Why program_flops cannot take XLA's number as it is: the scan over steps and the map over row
        # blocks are counted once however many times they run.
        assert raw[3][mode] == pytest.approx(raw[2][mode], rel=1e-6)
        assert raw_blocked[mode] < raw[2][mode]
        # A step that feeds another also updates the features: more work than the last step alone.
        step = raw[2][mode] - raw[1][mode]
        assert step > raw[1][mode] > 0
        assert counted[mode] == pytest.approx(raw[1][mode] + 2 * step, rel=1e-6)


def test_the_per_edge_form_counts_more_flops_than_the_factored_form():
    data = programs.inputs(12, 16, 8, 2)
    factored = programs.program_flops(dict(CASE, steps=2), data)
    per_edge = programs.program_flops(dict(CASE, steps=2, form="per_edge"), data)
    for mode in programs.MODES:
        assert per_edge[mode] > 1.3 * factored[mode]


def test_config_propagation_reads_the_shipped_config():
    shape = programs.config_propagation("nyu")
    assert shape == {"config": "nyu", "k": 8, "channels": 32, "hidden": 64, "layers": 3, "radius": 4, "steps": 6,
                     "block_pixels": 1024}
    config = programs.model_config(dict(shape, block_pixels=100))
    assert (config.mlp_hidden, config.window_radius, config.propagation_block_pixels) == (64, 4, 100)


def test_step_bytes_of_the_factored_form_by_hand():
    """C = 2, h = 3, L = 3, k = 2, r = 1, attention and features on: every tensor listed by name."""
    c, h, k = 2, 3, 2
    gathered_width = h + h + 4  # W_b^phi x, W_b^psi x, [depth, point]
    per_edge_tensors = {"e": 3, "psi first": h, "psi middle": h, "psi logit": 1, "phi first": h, "phi middle": h}
    per_pixel_tensors = {"x": c, "tables": gathered_width, "psi own": h, "psi self first": h, "psi self middle": h,
                         "psi self logit": 1, "phi own": h, "phi self first": h, "phi self middle": h,
                         "mixed hidden": h, "x new": c, "beta": 1 + k, "depth new": 1}
    tensors = k * gathered_width + k * sum(per_edge_tensors.values()) + sum(per_pixel_tensors.values())
    candidates = 3 * 3 - 1
    elements = roofline.step_elements("factored", c, h, 3, k, radius=1)
    expected = {"forward": 5 * candidates + 1 * k * gathered_width + 2 * tensors,
                "forward_backward": 5 * candidates + 3 * k * gathered_width + 5 * tensors}
    for mode, count in expected.items():
        assert roofline.step_bytes(elements, mode)["total"] == 4 * count
    # Negative controls: the count depends on the form and on whether the step updates features.
    assert roofline.step_elements("per_edge", c, h, 3, k, radius=1) != elements
    assert roofline.step_elements("factored", c, h, 3, k, radius=1, features=False)["edge"] < elements["edge"]
    with pytest.raises(ValueError, match="unknown propagation form"):
        roofline.step_elements("fused", c, h, 3, k, radius=1)


def test_propagation_bytes_counts_the_last_step_without_features():
    case = dict(CASE, steps=4)
    shape = dict(form="factored", channels=8, hidden=8, layers=3, k=4, radius=1)
    full = roofline.step_bytes(roofline.step_elements(**shape), "forward")["total"]
    last = roofline.step_bytes(roofline.step_elements(**shape, features=False), "forward")["total"]
    assert last < full
    np.testing.assert_allclose(roofline.propagation_bytes(case, "forward"), 12 * 16 * (3 * full + last))
