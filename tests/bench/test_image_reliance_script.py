"""benchmarks/image_reliance.py: the image variants, and a quick run on the furnished style and a frame the test
writes in scikit-image's layout, in which only the network's image changes between variants."""

import json

import cv2
import numpy as np
import pytest
from benchmark_scripts import load_benchmark_script
from test_real_frame_script import write_frame, write_rpx_frame

from jaxdc.pretrained import SHIPPED_MODELS


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("image_reliance.py")


def test_image_variants_grey_blur_and_blank_the_image(script):
    rng = np.random.default_rng(0)
    rgb = rng.random((20, 24, 3)).astype(np.float32)
    variants = {name: np.asarray(f(rgb)) for name, f in script.IMAGE_VARIANTS.items()}
    grey, blurred, blank = (variants[n] for n in list(script.IMAGE_VARIANTS)[1:])
    np.testing.assert_array_equal(variants["as is"], rgb)
    np.testing.assert_allclose(grey[..., 0], grey[..., 2])
    np.testing.assert_allclose(grey[..., 0], rgb @ np.float32([0.299, 0.587, 0.114]), atol=1e-3)
    roughness = lambda x: np.abs(np.diff(x, axis=1)).mean()  # noqa: E731
    assert roughness(blurred) < 0.25 * roughness(rgb)
    np.testing.assert_allclose(blank, np.broadcast_to(rgb.mean(axis=(0, 1)), rgb.shape), atol=1e-6)
    assert all(v.shape == rgb.shape and v.dtype == np.float32 for v in variants.values())


def test_local_contrast_measures_detail_below_the_blur_scale(script):
    rng = np.random.default_rng(1)
    flat = np.full((32, 40, 3), 0.5, np.float32)
    noisy = np.clip(flat + 0.1 * rng.standard_normal(flat.shape), 0, 1).astype(np.float32)
    smoothed = cv2.GaussianBlur(noisy, (0, 0), 3.0)
    assert script.local_contrast(flat, 1.0) == 0.0
    assert script.local_contrast(noisy, 1.0) > 0.03  # pixel noise is local detail
    assert script.local_contrast(smoothed, 1.0) < 0.1 * script.local_contrast(noisy, 1.0)  # blurred, it is gone


@pytest.mark.parametrize("frame, writer, title", [("motorcycle", write_frame, "Middlebury 2014 Motorcycle (real)"),
                                                  ("rpx", write_rpx_frame, "RPX scene049, frame 185 (real)")])
def test_quick_run_changes_only_the_networks_image(script, tmp_path, frame, writer, title):
    data = writer(tmp_path / "frame")
    out = tmp_path / "out"
    assert script.main(["--frame", frame, "--quick", "--data", str(data), "--out", str(out),
                        "--checkpoint", SHIPPED_MODELS["furnished"]]) == 0
    report = json.loads((out / "image_reliance.json").read_text())
    for name in ("synthetic", "real"):
        variants = dict(report[name])
        contrast = variants.pop("local_contrast")
        assert list(variants) == list(script.IMAGE_VARIANTS)
        assert all(value > 0 for value in contrast.values()) and len(contrast) == 2
        rows = {v: {r["method"]: r["metrics"] for r in results} for v, results in variants.items()}
        reference = rows["as is"]
        # Methods that do not read the image score identically in every variant: the sparse points and the
        # depth are the same files. The network's score moves when its image is blanked: the variant reached it.
        for method in (script.LINEAR, "Scaffold (the network's input interpolation)"):
            assert all(rows[v][method] == reference[method] for v in rows), (name, method)
        network = "Ours (shipped furnished model)"
        assert rows["blank (mean colour)"][network]["mae"] != reference[network]["mae"], name
        assert all(np.isfinite(m["rmse"]) for v in rows.values() for m in v.values())
    markdown = (out / "image_reliance.md").read_text()
    assert "| Ours (shipped furnished model) |" in markdown and "MAE, blank (mean colour)" in markdown
    assert f"### {title}, 24x32" in markdown


def test_a_missing_frame_is_an_error_and_writes_nothing(script, tmp_path, capsys):
    assert script.main(["--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")]) == 2
    assert "nowhere" in capsys.readouterr().err and not (tmp_path / "out").exists()
