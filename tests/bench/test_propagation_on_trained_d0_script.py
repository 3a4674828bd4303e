"""benchmarks/propagation_on_trained_d0.py: a smoke run that trains all four variants on the shipped model's D0."""

import json

import numpy as np
import pytest
from benchmark_scripts import load_benchmark_script


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("propagation_on_trained_d0.py")


def test_quick_run_trains_every_variant_on_the_same_frames(script, tmp_path):
    assert script.main(["--quick", "--out", str(tmp_path)]) == 0
    with open(tmp_path / "propagation_on_trained_d0.json") as f:
        result = json.load(f)["result"]
    variants = result["variants"]
    assert [(v["neighbours"], v["guidance"]) for v in variants] == list(script.VARIANTS)
    assert result["checkpoint"] == "jaxdc/pretrained/furnished.npz"
    for v in variants:
        # The same frames and D0 for every variant, and training moved its parameters downhill.
        assert (v["train_d0_rmse"], v["test_d0_rmse"]) == (variants[0]["train_d0_rmse"], variants[0]["test_d0_rmse"])
        assert v["train_loss_last"] < v["train_loss_first"]
        kinds = v["test_edge_band_kinds"]
        assert [row["kind"] for row in kinds] == ["right surface", "other surface", "between", "beyond", "all"]
        assert sum(row["pixels"] for row in kinds[:-1]) == kinds[-1]["pixels"] > 0
        np.testing.assert_allclose(sum(row["error_share"] for row in kinds[:-1]), 1.0, rtol=1e-9)
        for row, first in zip(kinds, variants[0]["test_edge_band_kinds"]):
            assert row["rmse"]["D0"] == first["rmse"]["D0"]
    # The noise really replaces the guidance: from the same fresh parameters the untrained depths differ.
    by = {(v["neighbours"], v["guidance"]): v for v in variants}
    assert by["3-D", "model"]["test_untrained_rmse"] != by["3-D", "noise"]["test_untrained_rmse"]
    text = (tmp_path / "propagation_on_trained_d0.md").read_text()
    assert "| 3-D | model |" in text and "per kind of D0's error" in text
