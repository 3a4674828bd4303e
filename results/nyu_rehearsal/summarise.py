"""Summarises the NYU-recipe rehearsal (run.sh calls it): training curve, propagation diagnostics, evaluation.

Usage: python summarise.py WORK_DIR   (WORK_DIR/run/metrics.jsonl and WORK_DIR/eval/results.json from run.sh)
Writes summary.md and summary.json into WORK_DIR (it reads nothing else and changes nothing else).
The curve is every logged step's loss terms, the batch's ground-truth MAE (monitor_mae: watched, never trained
on) and each propagation step's mean depth change; the "first / last 20 %" rows average the logged steps of the
run's first and last fifth, which is what "the loss falls" is read from.
"""

from __future__ import annotations

import json
import math
import os
import sys

TERMS = ("loss", "sparse_mse", "photometric", "smoothness", "monitor_mae", "monitor_rmse", "grad_norm")


def _f(value, digits=4) -> str:
    return "–" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{value:.{digits}g}"


def _mean(rows: list[dict], key: str):
    values = [r[key] for r in rows if isinstance(r.get(key), (int, float))]
    return sum(values) / len(values) if values else None


def curve_summary(lines: list[dict]) -> dict:
    """Means of every term over the first and the last fifth of the logged steps, and the change columns."""
    fifth = max(1, len(lines) // 5)
    change_keys = sorted(k for k in lines[-1] if k.startswith("prop") and k.endswith("_change_m"))
    keys = TERMS + tuple(change_keys)
    return {"steps": lines[-1]["step"], "logged": len(lines), "change_keys": change_keys,
            "first": {k: _mean(lines[:fifth], k) for k in keys}, "last": {k: _mean(lines[-fifth:], k) for k in keys},
            "all_finite": all(r.get("finite") == 1.0 for r in lines),
            "seconds_per_step": _mean(lines[1:], "seconds_per_step")}


def main(work: str) -> None:
    with open(os.path.join(work, "run", "metrics.jsonl")) as f:
        lines = [json.loads(line) for line in f if line.strip()]
    with open(os.path.join(work, "eval", "results.json")) as f:
        record = json.load(f)
    curve = curve_summary(lines)
    keys = TERMS + tuple(curve["change_keys"])
    out = [f"Training: {curve['steps']} steps, {curve['logged']} logged; every update finite: "
           f"{'yes' if curve['all_finite'] else 'NO'}; {_f(curve['seconds_per_step'], 3)} s per step.", "",
           "| logged steps | " + " | ".join(keys) + " |", "| --- |" + " ---: |" * len(keys)]
    for label in ("first", "last"):
        out.append(f"| {label} 20 % | " + " | ".join(_f(curve[label][k]) for k in keys) + " |")
    out += ["", "| step | " + " | ".join(keys) + " |", "| ---: |" + " ---: |" * len(keys)]
    for r in lines:
        if r["step"] % 10 == 0 or r is lines[0]:
            out.append(f"| {r['step']} | " + " | ".join(_f(r.get(k)) for k in keys) + " |")
    rows = [(e["method"], e["metrics"]) for e in record["results"]]
    out += ["", f"Evaluation ({record['split']} split, {record['results'][0]['num_images']} images, protocol "
            f"{record['protocol']['name']}):", "",
            "| method | MAE | RMSE | edge MAE | edge RMSE | rest MAE | rest RMSE |",
            "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    out += [f"| {name} | " + " | ".join(_f(m[k]) for k in ("mae", "rmse", "edge_mae", "edge_rmse", "rest_mae",
                                                            "rest_rmse")) + " |" for name, m in rows]
    with open(os.path.join(work, "summary.md"), "w") as f:
        f.write("\n".join(out) + "\n")
    with open(os.path.join(work, "summary.json"), "w") as f:
        json.dump({"curve": curve, "evaluation": {name: m for name, m in rows}}, f, indent=2, sort_keys=True)
    print("\n".join(out))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else ".")
