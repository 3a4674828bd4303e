"""End to end: the smoke demo (render -> poses -> train -> evaluate -> report), then `jaxdc eval` and
`jaxdc complete` on what it produced. One demo run is shared by the tests of this module; it is the
demo of a regular (non-editable) install, run from an empty folder."""

import json
import math
import re
import shutil

import cv2
import numpy as np
import pytest

from jaxdc.cli import main
from jaxdc.config import apply_overrides
from jaxdc.data.io import read_depth, read_intrinsics, read_rgb
from jaxdc.errors import InputDataError
from jaxdc.eval.evaluate import make_forward
from jaxdc.eval.pointcloud import read_ply
from jaxdc.train.checkpoint import load_model
from jaxdc.train.state import build_model
from jaxdc.workflows.complete import complete_command, complete_depth

ROWS = ("| Nearest fill |", "| Linear interpolation |", "| Morphological fill (Ku et al.) |",
        "| Scaffold (the network's input interpolation) |", "| Ours D0 (no propagation) |", "| Ours |",
        "| Ours (shipped rooms model) D0 (no propagation) |", "| Ours (shipped rooms model) |")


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
    # The shipped model's rows: the installed package's file, evaluated beside the model the demo trained.
    (shipped,) = [n for n in record["networks"] if n["label"] == "Ours (shipped rooms model)"]
    assert shipped["checkpoint"].endswith("jaxdc/pretrained/rooms.npz")
    assert "is a model the package ships" in text and "- 200 points: Ours (shipped rooms model) RMSE" in text


def test_eval_command_reproduces_the_demo_numbers(demo, tmp_path):
    out, _ = demo
    code = main(["eval", "--checkpoint", str(out / "run"), "--data", str(out / "synthetic"), "--out", str(tmp_path)])
    assert code == 0
    again = json.loads((tmp_path / "results.json").read_text())["results"]
    first = json.loads((out / "eval" / "results.json").read_text())["results"]
    # Fixed sparse maps and a deterministic network: identical numbers, not merely close ones.
    first = [e for e in first if not e["method"].startswith("Ours (shipped rooms model)")]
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


def _void_layout_copy(root, out):
    """The demo's data as a user's own VOID-layout folder: the plain lists only, no sparse-variant lists."""
    def variant_lists(folder, names):
        return [n for n in names if re.fullmatch(r"\w+_(sparse_depth|validity_map)_\w+\.txt", n)]

    shutil.copytree(root, out, ignore=variant_lists)
    return out


def test_eval_reads_the_data_with_the_reader_of_its_kind(demo, tmp_path, capsys):
    out, _ = demo
    synthetic = out / "synthetic"
    # A synthetic-trained checkpoint on a plain VOID-layout root: read as VOID data, on its own sparse points.
    mine = _void_layout_copy(synthetic, tmp_path / "mine")
    assert main(["eval", "--checkpoint", str(out / "run"), "--data", str(mine), "--out", str(tmp_path / "a")]) == 0
    record = json.loads((tmp_path / "a" / "results.json").read_text())
    assert record["dataset"] == "void" and record["sparsities"] == [""] and record["protocol"]["name"] == "void"
    assert all(entry["num_images"] == 6 for entry in record["results"])
    # --variant picks the lists of one sparse variant of the root
    assert main(["eval", "--checkpoint", str(out / "run"), "--data", str(synthetic), "--variant", "features_150",
                 "--out", str(tmp_path / "b")]) == 0
    record = json.loads((tmp_path / "b" / "results.json").read_text())
    assert record["dataset"] == "synthetic" and record["sparsities"] == ["features_150"]
    assert "sparse variant features_150" in (tmp_path / "b" / "tables.md").read_text()
    capsys.readouterr()
    for argv, code, message in (
            (["--data", str(mine), "--variant", "features_150"], 1, "no variant lists, only the plain"),
            (["--data", str(synthetic), "--variant", "features_40"], 1, "this root has the variants features_150, "),
            (["--data", str(synthetic), "--variant", "features_150", "--sparsity", "200"], 2, "not both"),
            (["--data", str(synthetic), "--dataset", "nyu"], 1, "NYU split folder not found"),
            (["--data", str(tmp_path)], 1, "cannot tell the dataset kind")):
        with pytest.raises(SystemExit) as exit_info:
            main(["eval", "--checkpoint", str(out / "run"), "--out", str(tmp_path / "c")] + argv)
        assert exit_info.value.code == code and message in capsys.readouterr().err, argv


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
    # That alone an untrained network passes (its D0 starts at the scaffold): the file must hold this
    # checkpoint's prediction (to the PNG's rounding), which differs from the untrained network's.
    image, sparse_m, K = read_rgb(str(rgb)), read_depth(str(sparse)), read_intrinsics(str(frame / "K.txt"))
    model, config = load_model(str(out / "run"))
    trained = np.round(complete_depth(make_forward(model), image, sparse_m, K) * 256)
    untrained = np.round(complete_depth(make_forward(build_model(config)), image, sparse_m, K) * 256)
    np.testing.assert_allclose(depth, trained, rtol=0, atol=1)
    assert np.abs(untrained - depth).max() > 4, np.abs(untrained - depth).max()  # well beyond that rounding
    assert cv2.imread(str(tmp_path / "depth_colour.png")).shape == gt.shape + (3,)
    points, colours = read_ply(tmp_path / "cloud.ply")
    assert points.shape == (gt.size, 3) and colours.shape == (gt.size, 3)
    np.testing.assert_allclose(points[:, 2], depth.ravel() / 256.0, atol=1 / 256)  # z is the depth
    assert str(tmp_path / "cloud.ply") in capsys.readouterr().out

    wrong = tmp_path / "small.png"
    cv2.imwrite(str(wrong), np.zeros((8, 8), np.uint16))
    with pytest.raises(InputDataError, match="must match"):
        complete_command(str(rgb), str(wrong), str(frame / "K.txt"), str(out / "run"), str(tmp_path / "b"))
    with pytest.raises(SystemExit) as exit_info:  # an 8-bit RGB image given as the sparse depth
        main(["complete", "--rgb", str(rgb), "--sparse", str(rgb), "--K", str(frame / "K.txt"),
              "--checkpoint", str(out / "run"), "--out", str(tmp_path / "b")])
    assert exit_info.value.code == 1
    assert "16-bit" in capsys.readouterr().err
    # What a first run wrote is not overwritten without asking; with --overwrite it is, with the same values.
    before = (tmp_path / "depth.png").read_bytes()
    (tmp_path / "depth.png").write_bytes(b"mine")
    with pytest.raises(InputDataError, match="depth.png: exists already"):
        complete_command(str(rgb), str(sparse), str(frame / "K.txt"), str(out / "run"), str(tmp_path))
    assert (tmp_path / "depth.png").read_bytes() == b"mine"
    assert complete_command(str(rgb), str(sparse), str(frame / "K.txt"), str(out / "run"), str(tmp_path),
                            overwrite=True) == 0
    assert (tmp_path / "depth.png").read_bytes() == before


def test_complete_a_folder_writes_every_image_and_checks_inputs_first(demo, tmp_path, capsys):
    out, _ = demo
    frame = out / "synthetic" / "data" / "scene_001"
    stems = ["000000", "000003"]
    rgb_dir, sparse_dir = tmp_path / "rgb", tmp_path / "sparse"
    rgb_dir.mkdir()
    sparse_dir.mkdir()
    for stem in stems:
        shutil.copy(frame / "image" / f"{stem}.png", rgb_dir / f"{stem}.png")
        shutil.copy(frame / "sparse_depth" / f"{stem}.png", sparse_dir / f"{stem}.png")
    (rgb_dir / "notes.txt").write_text("not an image")  # ignored
    main(["complete", "--rgb", str(rgb_dir), "--sparse", str(sparse_dir), "--K", str(frame / "K.txt"),
          "--checkpoint", str(out / "run"), "--out", str(tmp_path / "out")])
    assert "2 images completed" in capsys.readouterr().out
    for stem in stems:  # each file the same as completing that image alone
        alone = tmp_path / f"alone_{stem}"
        complete_command(str(rgb_dir / f"{stem}.png"), str(sparse_dir / f"{stem}.png"), str(frame / "K.txt"),
                         str(out / "run"), str(alone))
        for folder, name in (("depth", f"{stem}.png"), ("depth_colour", f"{stem}.png"), ("cloud", f"{stem}.ply")):
            single = {"depth": "depth.png", "depth_colour": "depth_colour.png", "cloud": "cloud.ply"}[folder]
            assert (tmp_path / "out" / folder / name).read_bytes() == (alone / single).read_bytes(), (folder, stem)
    # Control: the two images' depth maps differ, so a folder run that wrote one image twice would fail above.
    assert (tmp_path / "out" / "depth" / "000000.png").read_bytes() != (tmp_path / "out" / "depth" /
                                                                         "000003.png").read_bytes()
    # A missing sparse map is named before the network runs, and nothing is written.
    (sparse_dir / "000003.png").unlink()
    with pytest.raises(InputDataError, match=r"000003.png: not found \(the input of image .*rgb/000003.png\)"):
        complete_command(str(rgb_dir), str(sparse_dir), str(frame / "K.txt"), str(out / "run"), str(tmp_path / "x"))
    assert not (tmp_path / "x").exists()
    with pytest.raises(InputDataError, match="--sparse must be a folder"):
        complete_command(str(rgb_dir), str(frame / "sparse_depth" / "000000.png"), str(frame / "K.txt"),
                         str(out / "run"), str(tmp_path / "x"))


def test_ablate_trains_every_variant_and_writes_tables_3_to_6(demo, tmp_path):
    from jaxdc.workflows.ablate import run_ablation
    from jaxdc.workflows.demo import SMOKE, demo_config

    out, _ = demo
    # Two of the default three sparsities: one that the full run covers (500, the data's default) and one that
    # trains its own variant; a third would train one more network the same way.
    config = apply_overrides(demo_config(str(out), SMOKE), ["eval.ablation_sparsity=(200,500)"])
    result = run_ablation(config, str(tmp_path))
    assert sorted(result["variants"]) == ["full", "no_3d_perception", "no_attention", "no_geometry_consistency",
                                          "sparse_200"]
    # The sparsity variant trained with its own pose table (the pose stage reads that variant's points).
    assert (out / "synthetic" / "poses_train_uniform_200.npz").is_file()
    networks = [e for e in result["ablation"]["results"] if e["kind"] == "network"]
    assert len(networks) == 4 and all(e["num_images"] == 6 for e in networks)
    rows = [str(row) for row in result["sparsity_table"]["rows"]]
    assert all(any(f"Ours (trained on {points})" in row for row in rows) for points in (200, 500)), rows
    text = (tmp_path / "tables.md").read_text()
    assert text.count("| full |") == 1 and "Ours (trained on 200)" in text and "Ours (trained on 500)" in text
