"""Ratios name what they compare; tables carry both bounds."""

import pytest

from jaxdc.bench import report

SHAPE = {"config": "nyu", "k": 8, "channels": 32, "hidden": 64, "layers": 3, "radius": 4, "steps": 6,
         "height": 228, "width": 304}


def _result(impl, form, median, gflop, **extra):
    entry = {"times_s": [median], "median_s": median, "compile_s": None, "peak_rss_increase_mb": 10.0,
             "xla_temp_mb": None, "gflop": gflop, "gflops_achieved": gflop / median,
             "model_gb": 2.0, "gbps_achieved": 2.0 / median}
    return dict(SHAPE, impl=impl, form=form, modes={"forward_backward": entry}, **extra)


RESULTS = [_result("jax", "factored", 2.0, 100.0), _result("torch", "factored", 4.0, 100.0),
           _result("torch", "per_edge", 9.0, 230.0), _result("jax", "per_edge", 3.0, 230.0),
           dict(_result("graphcspn", None, 5.0, 50.0), config="graphcspn")]


def test_comparisons_state_what_each_ratio_compares():
    rows = {(r["row"], r["base"]): r for r in report.comparisons(RESULTS)}
    assert set(rows) == {("torch factored", "JAX factored"), ("torch per-edge", "JAX factored"),
                         ("torch per-edge", "torch factored"), ("JAX per-edge", "JAX factored"),
                         ("GraphCSPN Graph_Prop", "JAX factored")}
    implementation = rows[("torch factored", "JAX factored")]
    assert implementation["ratio"] == pytest.approx(2.0)
    assert implementation["gflop"] == implementation["base_gflop"]  # same algorithm, same FLOPs
    assert "implementation" in implementation["compares"]
    literal = rows[("torch per-edge", "JAX factored")]
    assert literal["ratio"] == pytest.approx(4.5) and literal["gflop"] / literal["base_gflop"] == pytest.approx(2.3)
    assert "algorithm + implementation" in literal["compares"]
    assert rows[("torch per-edge", "torch factored")]["ratio"] == pytest.approx(2.25)
    assert rows[("GraphCSPN Graph_Prop", "JAX factored")]["config"] == "nyu"  # anchored at the first config
    text = report.comparison_markdown(report.comparisons(RESULTS))
    assert "| 2.00x | torch factored / JAX factored | 100 / 100 (1.00x) |" in text
    assert "230 / 100 (2.30x)" in text


def test_case_table_has_the_compute_and_the_memory_bound():
    text = report.case_markdown(RESULTS[:1], {"peak_gflops": 100.0, "peak_gbps": 4.0})
    assert "% matmul peak" in text and "% bandwidth" in text
    # 100 GFLOP in 2 s = 50 GFLOP/s = 50 % of 100; 2 GB in 2 s = 1 GB/s = 25 % of 4.
    assert "| 100 | 50.0 | 50.0 | 2 | 1.0 | 25.0 |" in text
    assert "nyu (k=8 C=32 h=64 L=3 r=4 T=6)" in text
