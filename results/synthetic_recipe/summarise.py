"""Collects the synthetic recipe's `jaxdc eval` results into summary.md and summary.json (run.sh calls it).

Usage: python summarise.py WORK_DIR   (WORK_DIR/evals/{test,val}/<run>/results.json for every run of run.sh)
Writes the learning targets read on the test scenes (the full run, and each run of TARGET_RUNS where it was evaluated
there), and per split the component table: each run's Ours and D0 rows overall, in the edge band and in the rest, the
propagation's gain over D0, and the attention diagnostics of its first and last step; and, where
WORK_DIR/evals/cross/<name>/results.json exist (a model on another style's scenes, results/furnished_recipe/run.sh),
one row per such evaluation against linear interpolation; where WORK_DIR/runs/<run>/metrics.jsonl exist, the means
of each run's last training steps; and where WORK_DIR/evals/reach/<run>/reach.json exist (`jaxdc reach`), the
neighbour-reach table.
"""

from __future__ import annotations

import json
import math
import os
import sys

from jaxdc.eval.figures import read_metrics_jsonl
from jaxdc.eval.reach import INPUT_LABEL, TRAINED_STEP_LABEL, best_label, greedy_label, set_labels, trained_label

LINEAR, SCAFFOLD = "Linear interpolation", "Scaffold (the network's input interpolation)"
# run.sh's runs; those after no_3d_perception are furnished-style variants, validation only but for long3000 and
# its two ablations (no_3d_perception_long3000, no_attention_long3000) and the shipped furnished model,
# scenes100_long6000_photometric10_smoothness001, with its 3-D ablation; NAME_stepN is run NAME's step N
RUNS = ("full", "no_attention", "no_3d_perception", "full_seed1", "no_3d_perception_seed1", "full_seed2",
        "no_3d_perception_seed2", "steps6", "k16", "logit_scale10", "no_smoothness",
        "gt_ceiling", "no_d0_loss", "mlp32x3", "long3000", "no_3d_perception_long3000", "no_attention_long3000",
        "scenes100_long3000", "long6000_step4500", "long6000", "scenes100_long6000_step4500", "scenes100_long6000",
        "prop_only", "prop_only_gt", "prop_only_gt_2d", "dilation2", "no_3d_perception_dilation2",
        "image_guidance", "width32", "edge_aware10", "gt_ceiling_long3000", "gt_ceiling_scenes100_long3000",
        "photometric10", "min_reprojection", "no_photometric", "ssim_min", "intensity255", "ssim_min_photometric10",
        "holdout50", "adjacent4", "photometric25_smoothness001", "photometric10_smoothness001",
        "photometric25_edge_aware10", "finetune_photometric25_smoothness001", "finetune_recipe",
        "long3000_seed1", "robust01", "photometric10_robust01",
        "scenes100_long3000_photometric10_smoothness001", "scenes100_long3000_photometric10_robust01",
        "long3000_photometric10_smoothness001", "scenes100_long6000_photometric10_smoothness001_step4500",
        "scenes100_long6000_photometric10_smoothness001",
        "no_3d_perception_scenes100_long6000_photometric10_smoothness001_step3000",
        "no_3d_perception_scenes100_long6000_photometric10_smoothness001", "fixed4", "d0_stride2",
        "no_3d_perception_d0_stride2", "d0_stride4")
# The runs whose test evaluation is read against the learning targets, each with its 3-D ablation: the recipe,
# and the changes of it chosen on the validation scenes (furnished style: training length, then 100 scenes, 6000 steps
# and the photometric and smoothness weights; the second is the shipped furnished model).
TARGET_RUNS = {"full": "no_3d_perception", "long3000": "no_3d_perception_long3000",
               "scenes100_long6000_photometric10_smoothness001":
                   "no_3d_perception_scenes100_long6000_photometric10_smoothness001"}


def run_summary(record: dict) -> dict:
    """The numbers of one run's results.json that the tables show (metres; gains as fractions)."""
    rows = {e["method"]: e["metrics"] for e in record["results"]}
    ours = next(name for name in rows if name.startswith("Ours") and "D0" not in name)
    d0 = next(name for name in rows if "D0" in name)
    o, d, linear, scaffold = rows[ours], rows[d0], rows[LINEAR], rows[SCAFFOLD]
    diag = next(x for x in record["diagnostics"] if x["method"] == ours)
    return {
        "ours": o, "d0": d, "linear": linear, "scaffold": scaffold,
        "rmse_vs_linear": o["rmse"] / linear["rmse"],
        "gain_rmse": 1 - o["rmse"] / d["rmse"], "gain_edge_rmse": 1 - o["edge_rmse"] / d["edge_rmse"],
        "entropy": diag["entropy"], "self_weight": diag["self_weight"], "change_m": diag["change_m"],
        "num_images": record["results"][0]["num_images"],
    }


def _f(value, digits=4) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def targets_table(run: dict, ablation: dict | None = None) -> list[str]:
    """The learning targets, each with the run's measurement on the test scenes and whether it is met; with its 3-D
    ablation's summary (`ablation`), also whether 3-D perception beats it in the edge band."""
    o = run["ours"]
    checks = [
        ("Ours RMSE ≤ 0.85 × linear RMSE", f"{run['rmse_vs_linear']:.3f} × ({_f(o['rmse'])} vs "
         f"{_f(run['linear']['rmse'])})", run["rmse_vs_linear"] <= 0.85),
        ("Ours MAE ≤ linear MAE", f"{_f(o['mae'])} vs {_f(run['linear']['mae'])}", o["mae"] <= run["linear"]["mae"]),
        ("Ours MAE ≤ scaffold MAE", f"{_f(o['mae'])} vs {_f(run['scaffold']['mae'])}",
         o["mae"] <= run["scaffold"]["mae"]),
        ("propagation ≥ 3 % better than D0 (RMSE)", f"{run['gain_rmse']:.1%}", run["gain_rmse"] >= 0.03),
        ("propagation ≥ 5 % better than D0 in the edge band (RMSE)", f"{run['gain_edge_rmse']:.1%}",
         run["gain_edge_rmse"] >= 0.05),
    ]
    if ablation is not None:
        without = ablation["ours"]["edge_rmse"]
        checks.append(("3-D perception better than without it, edge band (RMSE)",
                       f"{_f(o['edge_rmse'])} vs {_f(without)} without it", o["edge_rmse"] < without))
    lines = ["| target | measured (test scenes) | met |", "| --- | --- | --- |"]
    lines += [f"| {name} | {value} | {'yes' if met else '**no**'} |" for name, value, met in checks]
    return lines


def component_table(runs: dict) -> list[str]:
    """Ours and D0 of every run, overall / edge band / rest, with the propagation's gain and the attention."""
    lines = ["| run | RMSE | MAE | edge RMSE | edge MAE | rest RMSE | rest MAE | D0 RMSE | D0 edge RMSE | "
             "prop. gain RMSE | prop. gain edge RMSE | entropy step 1 / last | self weight step 1 / last |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for name, s in runs.items():
        o, d = s["ours"], s["d0"]
        lines.append(f"| {name} | {_f(o['rmse'])} | {_f(o['mae'])} | {_f(o['edge_rmse'])} | {_f(o['edge_mae'])} | "
                     f"{_f(o['rest_rmse'])} | {_f(o['rest_mae'])} | {_f(d['rmse'])} | {_f(d['edge_rmse'])} | "
                     f"{s['gain_rmse']:.1%} | {s['gain_edge_rmse']:.1%} | "
                     f"{_f(s['entropy'][0], 3)} / {_f(s['entropy'][-1], 3)} | "
                     f"{_f(s['self_weight'][0], 3)} / {_f(s['self_weight'][-1], 3)} |")
    first = next(iter(runs.values()))
    for label, key in (("linear interpolation", "linear"), ("scaffold", "scaffold")):
        m = first[key]
        lines.append(f"| *{label}* | {_f(m['rmse'])} | {_f(m['mae'])} | {_f(m['edge_rmse'])} | {_f(m['edge_mae'])} | "
                     f"{_f(m['rest_rmse'])} | {_f(m['rest_mae'])} | | | | | | |")
    return lines


SEED_PAIRS = (("full", "no_3d_perception"), ("full_seed1", "no_3d_perception_seed1"),
              ("full_seed2", "no_3d_perception_seed2"))  # (full, 3-D ablation) of seeds 0, 1, 2


def seed_table(runs: dict) -> list[str]:
    """The full run and its 3-D ablation paired by seed, with the mean of each over the seeds measured."""
    pairs = [(seed, pair) for seed, pair in enumerate(SEED_PAIRS) if all(name in runs for name in pair)]
    if len(pairs) < 2:
        return []
    keys = ("rmse", "mae", "edge_rmse")
    lines = ["## The full run and the 3-D ablation, paired by seed", "",
             "| seed | run | RMSE | MAE | edge RMSE | prop. gain RMSE |", "| --- | --- | ---: | ---: | ---: | ---: |"]
    for seed, pair in pairs:
        for name in pair:
            o = runs[name]["ours"]
            lines.append(f"| {seed} | {name} | " + " | ".join(_f(o[k]) for k in keys)
                         + f" | {runs[name]['gain_rmse']:.1%} |")
    for column, label in enumerate(("full", "no_3d_perception")):
        chosen = [runs[pair[column]] for _, pair in pairs]
        means = [sum(r["ours"][k] for r in chosen) / len(chosen) for k in keys]
        gain = sum(r["gain_rmse"] for r in chosen) / len(chosen)
        lines.append(f"| mean of {len(chosen)} | {label} | " + " | ".join(_f(m) for m in means) + f" | {gain:.1%} |")
    return lines + [""]


def cross_table(work: str) -> list[str]:
    """One row per evals/cross/<name>: the network's MAE and RMSE against linear interpolation's."""
    folder = os.path.join(work, "evals", "cross")
    names = sorted(os.listdir(folder)) if os.path.isdir(folder) else []
    if not names:
        return []
    lines = ["## Across styles: a model on the other style's scenes", "",
             "| evaluation | images | network | MAE | RMSE | linear MAE | linear RMSE | RMSE / linear |",
             "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: |"]
    for name in names:
        with open(os.path.join(folder, name, "results.json")) as f:
            record = json.load(f)
        rows = {e["method"]: e for e in record["results"]}
        network = next(m for m in rows if m.startswith("Ours") and "D0" not in m)
        o, linear = rows[network]["metrics"], rows[LINEAR]["metrics"]
        lines.append(f"| {name} | {rows[network]['num_images']} | {network} | {_f(o['mae'])} | {_f(o['rmse'])} | "
                     f"{_f(linear['mae'])} | {_f(linear['rmse'])} | {o['rmse'] / linear['rmse']:.3f} |")
    return lines + [""]


def reach_table(work: str) -> list[str]:
    """Two tables over evals/reach/<run> (`jaxdc reach`), edge-band MAE: one step (the propagation's input, the
    trained first step, the best first step over each neighbour set) and all T steps (the prediction, the best
    step repeated T times over each set); each with the share of its own set's possible repair the network makes."""
    runs = [name for name in RUNS if os.path.isfile(os.path.join(work, "evals", "reach", name, "reach.json"))]
    if not runs:
        return []
    records = {}
    for name in runs:
        with open(os.path.join(work, "evals", "reach", name, "reach.json")) as f:
            records[name] = json.load(f)
    first = records[runs[0]]
    sets = set_labels(first["ks"])
    one_step = [best_label(label) for label in sets]
    lines = ["## Neighbour reach (`jaxdc reach`), edge band: what propagation does and could do", "",
             f"Edge MAE [m] on the {first['num_images']} images of `{first['data']}` (its {first['split']} split). "
             "'best' = the best depth any attention could write in one step over that set; 'greedy' = that best "
             "step repeated over the network's T steps (reached by some attention); 'made' = (input - the network's "
             "depth) / (input - best or greedy over the network's own set).", "",
             "| run | own set | input | trained step 1 | made | " + " | ".join(one_step) + " |",
             "| --- | --- | ---: | ---: | ---: |" + " ---: |" * len(one_step)]
    many = []
    for name, record in records.items():
        edge = {row["depth"]: row["metrics"]["edge_mae"] for row in record["rows"]}
        start, trained = edge[INPUT_LABEL], edge[TRAINED_STEP_LABEL]
        made = (start - trained) / (start - edge[best_label(record["own_set"])])
        lines.append(f"| {name} | {record['own_set']} | {_f(start)} | {_f(trained)} | {made:.0%} | "
                     + " | ".join(_f(edge.get(label)) for label in one_step) + " |")
        steps = record.get("steps", 1)
        if steps > 1 and trained_label(steps) in edge:
            prediction = edge[trained_label(steps)]
            made_all = (start - prediction) / (start - edge[greedy_label(record["own_set"], steps)])
            many.append((name, record["own_set"], steps, start, prediction, made_all,
                         [edge.get(greedy_label(label, steps)) for label in sets]))
    lines.append("")
    if many:
        lines += ["| run | own set | T | input | prediction (step T) | made | "
                  + " | ".join(f"greedy, {label}" for label in sets) + " |",
                  "| --- | --- | ---: | ---: | ---: | ---: |" + " ---: |" * len(sets)]
        for name, own_set, steps, start, prediction, made_all, greedy in many:
            lines.append(f"| {name} | {own_set} | {steps} | {_f(start)} | {_f(prediction)} | {made_all:.0%} | "
                         + " | ".join(_f(value) for value in greedy) + " |")
        lines.append("")
    return lines


TAIL_STEPS = 500  # the training table averages each run's logged metrics over its last this-many steps


def training_table(work: str) -> list[str]:
    """One row per WORK_DIR/runs/<run>/metrics.jsonl (`jaxdc train`'s log): the means over the last TAIL_STEPS
    steps of the loss and of the attention's entropy and self weight at the first and the last propagation step."""
    rows = []
    for name in RUNS:
        path = os.path.join(work, "runs", name, "metrics.jsonl")
        if not os.path.isfile(path):
            continue
        records = read_metrics_jsonl(path)
        last = records[-1]["step"]
        tail = [r for r in records if r["step"] > last - TAIL_STEPS]
        steps = sum(f"prop{t}_entropy" in tail[0] for t in range(1, len(tail[0]) + 1))  # T: prop1_ ... propT_

        def mean(key):
            return sum(r[key] for r in tail) / len(tail)

        rows.append(f"| {name} | {last} | {len(tail)} | {_f(mean('loss'))} | {_f(mean('prop1_entropy'), 3)} / "
                    f"{_f(mean(f'prop{steps}_entropy'), 3)} | {_f(mean('prop1_self_weight'), 3)} / "
                    f"{_f(mean(f'prop{steps}_self_weight'), 3)} |")
    if not rows:
        return []
    return [f"## Training: means over each run's last {TAIL_STEPS} steps (runs/<run>/metrics.jsonl)", "",
            "| run | steps | logged steps averaged | loss | entropy step 1 / last | self weight step 1 / last |",
            "| --- | ---: | ---: | ---: | ---: | ---: |"] + rows + [
            "", "The loss is each run's own training objective on its own training images: comparable only between "
            "runs with the same loss terms.", ""]


def main(work: str) -> None:
    summary = {}
    for split in ("test", "val"):
        for name in RUNS:
            path = os.path.join(work, "evals", split, name, "results.json")
            if os.path.isfile(path):
                with open(path) as f:
                    summary.setdefault(split, {})[name] = run_summary(json.load(f))
    lines = []
    test = summary.get("test", {})
    for name, ablation in TARGET_RUNS.items():
        if name in test:
            lines += [f"## Targets ({name} run, test scenes)", ""] + targets_table(test[name], test.get(ablation)) + [""]
            if ablation not in test:
                lines += [f"Its 3-D ablation (`{ablation}`) has no test evaluation yet: the 3-D-perception target is "
                          "not measured for this run.", ""]
    for split, title in (("test", "test scenes (reported)"), ("val", "validation scenes (where choices are made)")):
        if split in summary:
            images = next(iter(summary[split].values()))["num_images"]
            lines += [f"## Components, {title}: {images} images", ""] + component_table(summary[split]) + [""]
    lines += seed_table(summary.get("val", {}))
    lines += training_table(work) + cross_table(work) + reach_table(work)
    with open(os.path.join(work, "summary.md"), "w") as f:
        f.write("\n".join(lines))
    with open(os.path.join(work, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2, sort_keys=True)
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else ".")
