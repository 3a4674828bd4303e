"""`jaxdc bench`: JAX vs PyTorch numerics (--parity), or the propagation's throughput at one size."""

from __future__ import annotations

from jaxdc.bench import measure, programs, report
from jaxdc.bench.worker import run_case_subprocess

# The rows of `jaxdc bench` (benchmarks/bench_propagation.py also times JAX per-edge): the like-for-like pair
# and the literal form a paper's PyTorch code would run.
COMMAND_ROWS = (("jax", "factored"), ("torch", "factored"), ("torch", "per_edge"))


def bench_command(parity: bool, height: int, width: int, out: str | None, config: str = "nyu") -> int:
    """JAX vs torch numerics (parity) or throughput of `config`'s propagation at H x W, batch 1.

    Throughput: JAX factored, torch factored and torch per-edge, each in its own process, forward and
    forward+backward, 3 timed calls after a warm-up. Returns the exit code: 1 when a parity check fails (or
    torch is missing for --parity), else 0.
    """
    machine = measure.machine_info()
    if parity:
        try:
            from jaxdc.reference.parity import run_parity
        except ImportError as e:
            print(f"jaxdc bench --parity needs torch (pip install torch==2.13.0): {e}")
            return 1
        rows = run_parity(height, width)
        text = (f"# JAX vs PyTorch parity at {height}x{width} (batch 1; float32 unless a row says float64)\n\n"
                f"{report.parity_markdown(rows)}")
        print(text)
        if out:
            saved = {"machine": machine, "height": height, "width": width,
                     "rows": [dict(r.__dict__, ok=r.ok, tolerance=r.tolerance if r.tolerance != float("inf") else None)
                              for r in rows]}
            print("saved:", *report.save_results(saved, text, out, f"parity_{height}x{width}"))
        return 0 if all(r.ok for r in rows) else 1
    bounds = {"matmul_peak": measure.matmul_peak(), "bandwidth": measure.memory_bandwidth()}
    base = dict(programs.config_propagation(config), height=height, width=width, repeats=3,
                modes=list(programs.MODES))
    rows = list(COMMAND_ROWS)
    try:
        import torch  # noqa: F401
    except ImportError:
        rows = [row for row in rows if row[0] != "torch"]
        print("torch not installed: JAX only (pip install torch==2.13.0 for the side-by-side comparison)")
    results = [run_case_subprocess(dict(base, impl=impl, form=form)) for impl, form in rows]
    peaks = {"peak_gflops": bounds["matmul_peak"]["peak_gflops"], "peak_gbps": bounds["bandwidth"]["peak_gbps"]}
    text = (f"# Propagation throughput at {height}x{width}, the {config} config\n\n"
            f"{report.machine_markdown(machine, bounds['matmul_peak'], bounds['bandwidth'])}\n\n"
            f"{report.case_markdown(results, peaks)}\n\n"
            f"{report.comparison_markdown(report.comparisons(results))}")
    print(text)
    if out:
        saved = dict(bounds, machine=machine, results=results)
        print("saved:", *report.save_results(saved, text, out, f"propagation_{height}x{width}"))
    return 0
