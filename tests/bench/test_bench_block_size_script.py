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
