"""`jaxdc bench` end to end at a tiny size."""

import json

from jaxdc.bench.command import bench_command


def test_bench_command_measures_the_like_for_like_rows_side_by_side(torch, tmp_path, capsys):
    """One worker process per row (JAX factored, torch factored, torch per-edge), both modes, saved."""
    assert bench_command(parity=False, height=12, width=16, out=str(tmp_path), config="synthetic") == 0
    with open(tmp_path / "propagation_12x16.json") as f:
        saved = json.load(f)
    results = {(r["impl"], r["form"]): r for r in saved["results"]}
    assert set(results) == {("jax", "factored"), ("torch", "factored"), ("torch", "per_edge")}
    for result in results.values():
        assert "error" not in result and result["config"] == "synthetic"
        for mode in ("forward", "forward_backward"):
            measured = result["modes"][mode]
            assert len(measured["times_s"]) == 3 and measured["median_s"] > 0 and measured["gflop"] > 0
    assert results[("jax", "factored")]["modes"]["forward_backward"]["compile_s"] > 0
    assert saved["bandwidth"]["peak_gbps"] > 0 and saved["matmul_peak"]["peak_gflops"] > 0
    assert (tmp_path / "propagation_12x16.md").exists()
    out = capsys.readouterr().out
    assert "torch factored / JAX factored" in out and "implementation: the same algorithm" in out
