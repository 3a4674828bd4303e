"""benchmarks/bench_propagation.py's plan: the shipped configs first, the GraphCSPN row only when asked for."""

import json
import os
import re
import shlex

import pytest
from benchmark_scripts import BENCHMARKS, load_benchmark_script


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("bench_propagation.py")


def _rows(point):
    return [(c["config"], c["impl"], c.get("form")) for c in point["cases"]]


def test_plan_measures_the_nyu_config_first_with_every_row(script):
    points = script.plan(script.parse([]))
    first = points[0]["cases"][0]
    assert (first["config"], first["hidden"], first["radius"], first["layers"]) == ("nyu", 64, 4, 3)
    assert [(p["cases"][0]["config"], p["cases"][0]["height"]) for p in points] == [
        ("nyu", 120), ("nyu", 228), ("nyu", 480), ("synthetic", 96), ("synthetic", 228)]
    assert _rows(points[1]) == [("nyu", "jax", "factored"), ("nyu", "torch", "factored"),
                                ("nyu", "torch", "per_edge"), ("nyu", "jax", "per_edge")]
    assert points[1]["rounds"] == 3 and points[0]["rounds"] == 1
    assert not any(c["impl"] == "graphcspn" for p in points for c in p["cases"])  # absent, not faked


def test_graphcspn_option_adds_one_row_beside_the_nyu_config_at_228x304(script, tmp_path):
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "graphcspn.py").write_text("")
    points = script.plan(script.parse(["--graphcspn", str(tmp_path)]))
    anchors = [(p, c) for p in points for c in p["cases"] if c["impl"] == "graphcspn"]
    assert len(anchors) == 1
    point, case = anchors[0]
    assert (case["height"], case["width"], case["path"]) == (228, 304, str(tmp_path))
    assert point["cases"][0]["config"] == "nyu" and point["rounds"] == 3  # alternated with our rows


@pytest.mark.parametrize("argv, message", [(["--graphcspn", "/no/such/checkout"], "no model/graphcspn.py"),
                                           (["--rows", "jax-fused"], "unknown jax-fused"),
                                           (["--sizes", "228by304"], "expected HxW")])
def test_bad_arguments_exit_2_naming_the_value(script, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        script.parse(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_counts_only_writes_both_forms_of_every_point(script, tmp_path):
    assert script.main(["--counts-only", "--configs", "synthetic", "--sizes", "12x16", "--out", str(tmp_path)]) == 0
    with open(tmp_path / "propagation_counts.json") as f:
        rows = {r["form"]: r for r in json.load(f)["rows"]}
    assert set(rows) == {"factored", "per_edge"}
    for mode in ("forward", "forward_backward"):
        assert rows["per_edge"]["gflop"][mode] > rows["factored"]["gflop"][mode] > 0
        assert rows["factored"]["model_gb"][mode] > 0 and rows["factored"]["xla_temp_mb"][mode] > 0
    assert "synthetic (k=8 C=16 h=16 L=2 r=3 T=3) | 12x16 | per_edge" in (tmp_path / "propagation_counts.md").read_text()


def test_gpu_script_passes_options_the_script_knows_within_5_minutes(script):
    """benchmarks/gpu.sh cannot run here (no GPU): its bench_propagation calls must at least parse, cover the
    nyu config, and its stage limits add up to at most 5 minutes."""
    with open(os.path.join(BENCHMARKS, "gpu.sh")) as f:
        text = f.read().replace("\\\n", " ")
    common = shlex.split(re.search(r"COMMON=\((.*?)\)", text).group(1))
    calls = [shlex.split(line.split(">")[0].replace('"${COMMON[@]}"', " ".join(common)).replace('"$OUT"', "out"))
             for line in text.splitlines() if "bench_propagation.py" in line and line.startswith("timeout")]
    assert len(calls) == 3
    configs = set()
    for call in calls:
        args = script.parse(call[call.index("benchmarks/bench_propagation.py") + 1:])
        assert args.torch_device == "cuda" and args.no_train_step
        configs.update(args.configs.split(","))
    assert "nyu" in configs
    assert sum(int(t) for t in re.findall(r"^timeout (\d+)", text, flags=re.M)) <= 300
