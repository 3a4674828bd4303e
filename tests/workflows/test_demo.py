"""End to end: the smoke demo (render -> poses -> train -> evaluate -> report), then `jaxdc eval` and
`jaxdc complete` on what it produced. One demo run is shared by the tests of this module; it is the
demo of a regular (non-editable) install, run from an empty folder."""

import json
import math

import cv2
import numpy as np
import pytest

from jaxdc.cli import main
from jaxdc.errors import InputDataError
from jaxdc.workflows.complete import complete_command
from jaxdc.eval.pointcloud import read_ply

ROWS = ("| Nearest fill |", "| Linear interpolation |", "| Morphological fill (Ku et al.) |",
        "| Scaffold (the network's input interpolation) |", "| Ours D0 (no propagation) |", "| Ours |")


@pytest.fixture(scope="module")
def demo(installed_jaxdc, tmp_path_factory):
    """(output folder, report path) of `jaxdc demo --smoke`, run where there is no configs/ folder."""
    cwd = tmp_path_factory.mktemp("empty")
    result = installed_jaxdc.run("demo", "--smoke", "--out", "demo", cwd=cwd)
    assert result.returncode == 0, result.stderr[-4000:]
    report = result.stdout.splitlines()[-1]
    assert report.startswith("report: "), result.stdout[-2000:]
    return cwd / "demo", report.removeprefix("report: ")


def test_report_has_the_tables_pose_qc_and_figures(demo):
    out, report = demo
    assert report == str(out / "REPORT.md")
    text = open(report).read()
    for row in ROWS:
        assert sum(line.startswith(row) for line in text.splitlines()) == 1, row
    assert "## Pose stage" in text and "pairs " in text
    assert "test images" in text and "protocol `synthetic`" in text
    for figure in ("qualitative.png", "training_curves.png"):
        assert f"]({figure})" in text and cv2.imread(str(out / figure)) is not None
    record = json.loads((out / "eval" / "results.json").read_text())
    assert len(record["results"]) == len(ROWS)
    for entry in record["results"]:
        assert entry["num_images"] == 6  # the held-out scene's 6 frames
        assert all(math.isfinite(v) for v in entry["metrics"].values()), entry


def test_eval_command_reproduces_the_demo_numbers(demo, tmp_path):
    out, _ = demo
    code = main(["eval", "--checkpoint", str(out / "run"), "--data", str(out / "synthetic"), "--out", str(tmp_path)])
    assert code == 0
    again = json.loads((tmp_path / "results.json").read_text())["results"]
    first = json.loads((out / "eval" / "results.json").read_text())["results"]
    # Fixed sparse maps and a deterministic network: identical numbers, not merely close ones.
    assert [(e["method"], e["metrics"]) for e in again] == [(e["method"], e["metrics"]) for e in first]
    tables = (tmp_path / "tables.md").read_text()
    assert tables.count("| Ours |") == 1 and "| Edge MAE [m] |" in tables
    record = json.loads((tmp_path / "results.json").read_text())
    assert {"edge_mae", "rest_mae"} <= set(record["results"][-1]["metrics"])  # Ours: the test rooms have edges
    (diagnosed,) = record["diagnostics"]
    steps = record["networks"][0]["config"]["model"]["propagation_steps"]
    assert diagnosed["method"] == "Ours" and diagnosed["num_images"] == 6
    assert all(len(diagnosed[name]) == steps for name in ("change_m", "self_weight", "entropy"))
    assert tables.count("### Propagation diagnostics of Ours") == 1
    with pytest.raises(SystemExit) as exit_info:  # the demo holds no rooms out for validation: a clear error
        main(["eval", "--checkpoint", str(out / "run"), "--data", str(out / "synthetic"), "--split", "val",
              "--out", str(tmp_path / "val")])
    assert exit_info.value.code == 1


def test_complete_writes_depth_png_colour_map_and_point_cloud(demo, tmp_path, capsys):
    out, _ = demo
    frame = out / "synthetic" / "data" / "scene_001"
    rgb, sparse = frame / "image" / "000000.png", frame / "sparse_depth" / "000000.png"
    assert complete_command(str(rgb), str(sparse), str(frame / "K.txt"), str(out / "run"), str(tmp_path)) == 0
    depth = cv2.imread(str(tmp_path / "depth.png"), cv2.IMREAD_UNCHANGED)
    gt = cv2.imread(str(frame / "ground_truth" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and depth.shape == gt.shape
    valid = gt > 0
    # metres x 256 like the input: the prediction is within a factor 2 of the truth almost everywhere.
    assert np.mean(np.abs(np.log(np.maximum(depth[valid], 1) / gt[valid])) < math.log(2)) > 0.9
    assert cv2.imread(str(tmp_path / "depth_colour.png")).shape == gt.shape + (3,)
    points, colours = read_ply(tmp_path / "cloud.ply")
    assert points.shape == (gt.size, 3) and colours.shape == (gt.size, 3)
    np.testing.assert_allclose(points[:, 2], depth.ravel() / 256.0, atol=1 / 256)  # z is the depth
    assert str(tmp_path / "cloud.ply") in capsys.readouterr().out

    wrong = tmp_path / "small.png"
    cv2.imwrite(str(wrong), np.zeros((8, 8), np.uint16))
    with pytest.raises(InputDataError, match="must match"):
        complete_command(str(rgb), str(wrong), str(frame / "K.txt"), str(out / "run"), str(tmp_path))
    with pytest.raises(SystemExit) as exit_info:  # an 8-bit RGB image given as the sparse depth
        main(["complete", "--rgb", str(rgb), "--sparse", str(rgb), "--K", str(frame / "K.txt"),
              "--checkpoint", str(out / "run"), "--out", str(tmp_path)])
    assert exit_info.value.code == 1
    assert "16-bit" in capsys.readouterr().err


def test_ablate_trains_every_variant_and_writes_tables_3_to_6(demo, tmp_path):
    from jaxdc.workflows.ablate import run_ablation
    from jaxdc.workflows.demo import SMOKE, demo_config

    out, _ = demo
    config = demo_config(str(out), SMOKE)
    result = run_ablation(config, str(tmp_path))
    assert sorted(result["variants"]) == ["full", "no_3d_perception", "no_attention", "no_geometry_consistency",
                                          "sparse_200", "sparse_800"]
    # Each sparsity variant trained with its own pose table (the pose stage reads that variant's points).
    for points in (200, 800):
        assert (out / "synthetic" / f"poses_train_uniform_{points}.npz").is_file()
    networks = [e for e in result["ablation"]["results"] if e["kind"] == "network"]
    assert len(networks) == 4 and all(e["num_images"] == 6 for e in networks)
    rows = [str(row) for row in result["sparsity_table"]["rows"]]
    assert all(any(f"Ours (trained on {points})" in row for row in rows) for points in (200, 500, 800)), rows
    text = (tmp_path / "tables.md").read_text()
    assert text.count("| full |") == 1 and "Ours (trained on 200)" in text and "Ours (trained on 800)" in text
