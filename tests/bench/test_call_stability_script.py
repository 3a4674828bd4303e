"""benchmarks/bench_call_stability.py: which calls count as slow and what the probes beside them say (on calls the
test makes up), and a quick run through its worker process."""

import json

import pytest
from benchmark_scripts import load_benchmark_script


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("bench_call_stability.py")


def made_up_calls(walls, stream):
    return [{"wall_s": w, "cores_busy": 1.9, "page_faults": 100, "stream_gflops": g, "square_gflops": 90.0}
            for w, g in zip(walls, stream)]


def test_calls_over_the_factor_of_the_fastest_tenth_are_slow_and_keep_their_own_probe_rates(script):
    walls = [0.70] * 14 + [1.20] * 6
    stream = [150.0] * 14 + [140.0] * 6
    m = script.summary(made_up_calls(walls, stream))
    assert m["calls"] == 20 and m["slow_share"] == pytest.approx(0.3)
    assert m["slow_median_s"] == pytest.approx(1.20) and m["other_median_s"] == pytest.approx(0.70)
    assert m["stream_gflops_slow"] == pytest.approx(140.0) and m["stream_gflops_other"] == pytest.approx(150.0)
    # Control: calls within the factor of each other are none of them slow.
    steady = script.summary(made_up_calls([0.70, 0.72, 0.80, 0.90] * 5, [150.0] * 20))
    assert steady["slow_share"] == 0 and steady["slow_median_s"] is None and steady["stream_gflops_slow"] is None


def test_a_quick_run_records_every_call_of_its_worker_process(script, tmp_path):
    assert script.main(["--quick", "--out", str(tmp_path), "--name", "stability"]) == 0
    report = json.loads((tmp_path / "stability.json").read_text())
    (process,) = report["processes"]
    assert "error" not in process and len(process["calls"]) >= 2
    call = process["calls"][0]
    assert call["wall_s"] > 0 and call["stream_gflops"] > 0 and call["square_gflops"] > 0
    assert process["summary"]["calls"] == len(process["calls"])
    markdown = (tmp_path / "stability.md").read_text()
    assert "48x64" in markdown and "| 0 |" in markdown


def test_nonsense_settings_are_refused(script, tmp_path, capsys):
    with pytest.raises(SystemExit):
        script.main(["--processes", "0", "--out", str(tmp_path)])
    assert "--processes must be at least 1" in capsys.readouterr().err
