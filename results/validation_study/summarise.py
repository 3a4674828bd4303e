"""Collects the validation study's `jaxdc eval` results into summary.md and summary.json (run.sh calls it).

Usage: python summarise.py WORK_DIR   (WORK_DIR/evals/<run>/results.json for every run of run.sh)
For each run: the linear-interpolation, scaffold, D0 and final rows on the validation rooms; the
targets' ratios (Ours RMSE / linear RMSE; Ours MAE against linear and scaffold MAE; the improvement of
the propagation over D0 in RMSE overall and in the edge band); the step-1 and last-step attention
diagnostics.
"""

from __future__ import annotations

import json
import math
import os
import sys

ROWS = {"linear": "Linear interpolation", "scaffold": "Scaffold (the network's input interpolation)"}


def run_summary(record: dict) -> dict:
    rows = {e["method"]: e["metrics"] for e in record["results"]}
    ours = next(name for name in rows if name.startswith("Ours") and "D0" not in name)
    d0 = next(name for name in rows if "D0" in name)
    linear, scaffold = rows[ROWS["linear"]], rows.get(ROWS["scaffold"])
    diag = next(d for d in record["diagnostics"] if d["method"] == ours)
    o, d = rows[ours], rows[d0]
    return {
        "row": ours, "rmse": o["rmse"], "mae": o["mae"], "edge_rmse": o["edge_rmse"], "edge_mae": o["edge_mae"],
        "d0_rmse": d["rmse"], "d0_edge_rmse": d["edge_rmse"], "linear_rmse": linear["rmse"],
        "linear_mae": linear["mae"], "scaffold_mae": scaffold["mae"] if scaffold else None,
        "rmse_vs_linear": o["rmse"] / linear["rmse"],
        "propagation_gain_rmse": 1 - o["rmse"] / d["rmse"],
        "propagation_gain_edge_rmse": 1 - o["edge_rmse"] / d["edge_rmse"],
        "entropy": diag["entropy"], "self_weight": diag["self_weight"], "change_m": diag["change_m"],
    }


def _f(value, digits=4):
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def main(work: str) -> None:
    evals = os.path.join(work, "evals")
    summary = {}
    for name in sorted(os.listdir(evals)):
        path = os.path.join(evals, name, "results.json")
        if os.path.isfile(path):
            with open(path) as f:
                summary[name] = run_summary(json.load(f))
    lines = ["| run | Ours RMSE | / linear | Ours MAE | linear MAE | scaffold MAE | prop. gain RMSE | "
             "prop. gain edge RMSE | edge RMSE | entropy step 1 / last | self weight step 1 / last |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for name, s in summary.items():
        lines.append(f"| {name} | {_f(s['rmse'])} | {_f(s['rmse_vs_linear'], 3)} | {_f(s['mae'])} | "
                     f"{_f(s['linear_mae'])} | {_f(s['scaffold_mae'])} | {s['propagation_gain_rmse']:.1%} | "
                     f"{s['propagation_gain_edge_rmse']:.1%} | {_f(s['edge_rmse'])} | "
                     f"{_f(s['entropy'][0], 3)} / {_f(s['entropy'][-1], 3)} | "
                     f"{_f(s['self_weight'][0], 3)} / {_f(s['self_weight'][-1], 3)} |")
    with open(os.path.join(work, "summary.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(work, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2, sort_keys=True)
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else ".")
