"""benchmarks/bench_hugepages.py: every program under both settings, alternated, the environment passed on, and the
table's ratios from the pooled rounds. The programs are stood in for by canned results (the subprocess plumbing with
its environment is tested in test_bench_worker.py; a real --quick run takes minutes)."""

import json

import pytest
from benchmark_scripts import load_benchmark_script


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("bench_hugepages.py")


def _canned(kind, spec, env):
    """A result whose times depend on the setting (hugetlb twice as fast) and on the program."""
    huge = env["GLIBC_TUNABLES"] is not None
    scale = (0.5 if huge else 1.0) * (3.0 if spec.get("impl") == "graphcspn" else 1.0)
    if kind == "train":
        return {"config": spec["config"], "batch_size": 4, "height": 96, "width": 128, "times_s": [scale, scale],
                "median_step_s": scale, "images_per_s": 4 / scale, "page_faults_per_step": 10.0 if huge else 1000.0}
    modes = {mode: {"times_s": [scale * (i + 1)], "median_s": scale * (i + 1), "gflop": 1.0, "model_gb": None,
                    "peak_rss_increase_mb": 1.0, "torch_cuda_peak_increase_mb": None,
                    "page_faults_per_call": 5.0 if huge else 500.0} for i, mode in enumerate(spec["modes"])}
    return dict(spec, modes=modes)


def test_every_program_runs_under_both_settings_alternated(script, tmp_path, monkeypatch):
    checkout = tmp_path / "checkout"
    (checkout / "model").mkdir(parents=True)
    (checkout / "model" / "graphcspn.py").write_text("")
    calls = []
    monkeypatch.setattr(script, "_run", lambda kind, spec, env: calls.append((spec.get("impl", kind), env))
                        or _canned(kind, spec, env))
    out = tmp_path / "out"
    assert script.main(["--graphcspn", str(checkout), "--rounds", "2", "--out", str(out)]) == 0
    default, huge = {"GLIBC_TUNABLES": None}, {"GLIBC_TUNABLES": "glibc.malloc.hugetlb=1"}
    one_round = [("jax", default), ("jax", huge), ("graphcspn", default), ("graphcspn", huge),
                 ("train", default), ("train", huge)]
    assert calls == one_round * 2
    with open(out / "hugepages.json") as f:
        data = json.load(f)
    assert data["results"]["hugetlb"]["jax factored, nyu"]["rounds"] == 2
    assert data["results"]["default"]["train step, synthetic"]["rounds"] == 2
    text = (out / "hugepages.md").read_text()
    assert "| jax factored, nyu | forward | 1.000 | 0.500 | 2.00x | 500 | 5 |" in text
    assert "| jax factored, nyu | forward_backward | 2.000 | 1.000 | 2.00x | 500 | 5 |" in text
    assert "| train step, synthetic | one step, batch 4, 96x128 | 1.000 | 0.500 | 2.00x | 1000 | 10 |" in text
    assert "| forward | 3.00x | 3.00x |" in text  # GraphCSPN / ours under the same setting on both sides


def test_without_graphcspn_its_rows_are_absent_and_quick_is_small(script):
    measured = script.programs_measured(script.parse(["--quick"]))
    assert list(measured) == ["jax factored, nyu", "train step, synthetic"]
    kind, spec = measured["jax factored, nyu"]
    assert kind == "case" and (spec["hidden"], spec["radius"], spec["height"], spec["width"]) == (64, 4, 48, 64)
    assert measured["train step, synthetic"][1]["overrides"] == ["data.height=48", "data.width=64"]


def test_a_graphcspn_path_without_its_module_exits_2(script, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        script.parse(["--graphcspn", str(tmp_path)])
    assert exit_info.value.code == 2 and "no model/graphcspn.py" in capsys.readouterr().err


def test_name_sets_the_results_files_name(script):
    assert script.parse(["--name", "hugepages_block1024"]).name == "hugepages_block1024"
    assert script.parse([]).name == "hugepages"
