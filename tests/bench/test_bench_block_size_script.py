"""benchmarks/bench_block_size.py: its smoke run measures every requested block size and writes both files."""

import json

import pytest
from benchmark_scripts import load_benchmark_script


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("bench_block_size.py")


def test_quick_run_writes_one_row_per_block_size_with_both_modes(script, tmp_path):
    assert script.main(["--quick", "--configs", "synthetic", "--blocks", "512,0", "--out", str(tmp_path)]) == 0
    with open(tmp_path / "block_size.json") as f:
        rows = json.load(f)["results"]["synthetic"]
    assert [r["block_pixels"] for r in rows] == [512, 48 * 64]  # 0 = one block of the whole image
    for r in rows:
        assert set(r["modes"]) == {"forward", "forward_backward"} and r["rounds"] == 1
        assert all(m["median_s"] > 0 and m["xla_temp_mb"] > 0 for m in r["modes"].values())
    # Fewer blocks hold more edge tensors at once: the one-block program needs more temporaries.
    assert rows[1]["modes"]["forward_backward"]["xla_temp_mb"] > rows[0]["modes"]["forward_backward"]["xla_temp_mb"]
    text = (tmp_path / "block_size.md").read_text()
    assert "| 512 | 6 |" in text and "| one block | 1 |" in text


def test_name_sets_the_results_files_name(script):
    assert script.parse(["--name", "block_size_nyu"]).name == "block_size_nyu"
    assert script.parse([]).name == "block_size"


def test_bad_arguments_exit_2(script, capsys):
    with pytest.raises(SystemExit) as exit_info:
        script.parse(["--blocks", "a,b"])
    assert exit_info.value.code == 2 and "--blocks integers" in capsys.readouterr().err


def _canned(case):
    """A result whose times depend on the program: GraphCSPN 3 s per mode, block b: b / 1024 s."""
    seconds = 3.0 if case["impl"] == "graphcspn" else case["block_pixels"] / 1024
    modes = {mode: {"times_s": [seconds], "median_s": seconds, "compile_s": 1.0, "xla_temp_mb": 10.0, "gflop": 1.0,
                    "peak_rss_increase_mb": 1.0, "torch_cuda_peak_increase_mb": None} for mode in case["modes"]}
    extra = {} if case["impl"] == "graphcspn" else {"k": 8, "channels": 32, "hidden": 64, "layers": 3, "radius": 4}
    return dict(case, **extra, modes=modes)


def test_graphcspn_runs_last_in_every_round_and_is_compared_with_every_block_size(script, tmp_path, monkeypatch):
    checkout = tmp_path / "checkout"
    (checkout / "model").mkdir(parents=True)
    (checkout / "model" / "graphcspn.py").write_text("")
    calls = []
    monkeypatch.setattr(script, "run_case_subprocess",
                        lambda case: calls.append(case.get("block_pixels", "graphcspn")) or _canned(case))
    out = tmp_path / "out"
    assert script.main(["--configs", "nyu", "--blocks", "1024,2048", "--rounds", "2", "--graphcspn", str(checkout),
                        "--out", str(out)]) == 0
    assert calls == [1024, 2048, "graphcspn"] * 2
    with open(out / "block_size.json") as f:
        data = json.load(f)
    assert [r["block_pixels"] for r in data["results"]["nyu"]] == [1024, 2048]
    assert data["graphcspn"]["nyu"]["rounds"] == 2
    text = (out / "block_size.md").read_text()
    assert "| 1024 | 76 | 1.000 | 1.000 | 1.00x | 1.0 | 10 | 3.00x | 3.00x |" in text  # 228 rows: 76 blocks of 3
    assert "| 2048 | 38 | 2.000 | 2.000 | 0.50x | 1.0 | 10 | 1.50x | 1.50x |" in text


def test_graphcspn_needs_its_size_and_a_checkout(script, tmp_path, capsys):
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "graphcspn.py").write_text("")
    with pytest.raises(SystemExit) as exit_info:
        script.parse(["--graphcspn", str(tmp_path), "--size", "120x160"])
    assert exit_info.value.code == 2 and "228x304 only" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        script.parse(["--graphcspn", str(tmp_path / "missing")])
    assert exit_info.value.code == 2 and "no model/graphcspn.py there" in capsys.readouterr().err
