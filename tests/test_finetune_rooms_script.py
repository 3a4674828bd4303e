"""results/finetune_rooms/choose.py: the checkpoint rule (the network's lowest validation RMSE) and the report."""

import importlib.util
import json
import os

import pytest

SCRIPT = os.path.join(os.path.dirname(__file__), "..", "results", "finetune_rooms", "choose.py")


@pytest.fixture(scope="module")
def choose():
    spec = importlib.util.spec_from_file_location("finetune_rooms_choose", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _write(folder, ours_rmse, d0_rmse, images=40):
    """A results.json as `jaxdc eval` writes it, reduced to what choose.py reads."""
    def row(method, rmse):
        return {"method": method, "num_images": images,
                "metrics": {"mae": rmse / 3, "rmse": rmse, "edge_rmse": 2 * rmse}}
    record = {"results": [row("Linear interpolation", 0.15), row("Scaffold (the network's input interpolation)", 0.14),
                          row("Ours (run) D0 (no propagation)", d0_rmse), row("Ours (run)", ours_rmse)],
              "diagnostics": [{"method": "Ours (run)", "entropy": [2.0], "self_weight": [0.1], "change_m": [0.01]}]}
    os.makedirs(folder)
    with open(os.path.join(folder, "results.json"), "w") as f:
        json.dump(record, f)


def test_choose_takes_the_step_of_the_networks_lowest_rmse_not_its_d0s(choose, tmp_path):
    val = tmp_path / "val"
    # tuned: step 400 has the best network; step 200 the best D0, which must not decide.
    for step, ours, d0 in ((200, 0.130, 0.100), (400, 0.120, 0.125), (600, 0.125, 0.126)):
        _write(val / f"tuned_step{step}", ours, d0)
    for step, ours in ((200, 0.140), (400, 0.139), (600, 0.135)):
        _write(val / f"scratch_step{step}", ours, ours)
    assert choose.choose(str(val)) == {"tuned": 400, "scratch": 600}


def test_report_lists_every_validation_checkpoint_and_the_chosen_test_rows(choose, tmp_path):
    val, test = tmp_path / "val", tmp_path / "test"
    _write(val / "shipped", 0.168, 0.167)
    _write(val / "rooms_model", 0.125, 0.126)
    for run, best in (("tuned", 400), ("scratch", 200)):
        for step in (200, 400, 600):
            _write(val / f"{run}_step{step}", 0.12 if step == best else 0.13, 0.13)
    for name, rmse in (("shipped", 0.168), ("rooms_model", 0.125), ("tuned", 0.12), ("scratch", 0.135)):
        _write(test / name, rmse, rmse, images=20)
    text = choose.report(str(val), str(test))
    for label in ("shipped", "rooms_model", "tuned step 200", "tuned step 600", "scratch step 400"):
        assert f"| {label} |" in text  # every validation checkpoint
    test_part = text.split("## Test sequences")[1]
    assert "| tuned step 400 | 0.0400 | 0.1200 | 0.800 | 0.800 |" in test_part
    assert "| scratch step 200 |" in test_part and "(20 images)" in test_part


def test_choose_names_the_folder_when_a_run_has_no_evaluation(choose, tmp_path):
    _write(tmp_path / "tuned_step200", 0.1, 0.1)
    with pytest.raises(SystemExit, match="no scratch_step<N> evaluation in"):
        choose.choose(str(tmp_path))
