"""How much each network's completion rests on its image: the same frames with the image grey, blurred or blank.

    pip install scikit-image                      # for the real frame (as benchmarks/real_frame.py)
    pip install --no-deps rpx-benchmark==0.3.7    # for --frame rpx
    python benchmarks/image_reliance.py [--frame motorcycle|rpx] [--out DIR] [--checkpoint FILE ...] [--quick]

Two sets of frames, each evaluated by `jaxdc.eval.evaluate.evaluate_networks` exactly as `jaxdc eval` does
(500 uniform sparse points), once per IMAGE_VARIANTS entry: the image as it is, its grey level in all three
channels, blurred by a Gaussian of BLUR_SIGMA_PX pixels, and replaced by its own mean colour (no image at all).
Only the network's image changes (re-encoded as 8-bit PNG like the original); the sparse points and the depth are
the same files, so linear interpolation scores the same in every variant.
- synthetic: the furnished style's validation scenes (`jaxdc synth --style furnished --scenes 10 --frames 8
  --height 96 --width 128 --seed 1 --test-scenes 5`, its 5 held-out scenes, 40 images), protocol `synthetic`;
- real: --frame's real frame (`jaxdc.data.real_frames`: Middlebury 2014 Motorcycle, or RPX scene049) at 96x128,
  DRAWS draws of its points, as benchmarks/real_frame.py writes it (the same TUM-format copies, so "as is" there
  reproduces its real_frame.md), protocol `nyu`.
Beside the scores, each set's local contrast (`local_contrast`, over every colour image of its files: for the
synthetic set all 10 scenes). A network whose MAE rises when its image is blanked uses the image; one that improves on the real frame when its
image is blanked or blurred draws something into the depth from that frame's image that does not belong there.
--quick: 2 scenes of 4 frames at 24x32 and 2 draws of the frame at 24x32 (to check that it runs).

Writes image_reliance.json and image_reliance.md in --out (default: results/image_reliance, or
results/image_reliance_rpx; default checkpoints: the two shipped models).
"""

from __future__ import annotations

import argparse
import glob
import os
import shutil
import sys
import tempfile

import cv2
import numpy as np

from jaxdc.bench.measure import machine_info
from jaxdc.bench.report import save_results
from jaxdc.data.io import read_rgb
from jaxdc.data.real_frames import FRAMES, SizedFrame
from jaxdc.data.synth.write import render_dataset
from jaxdc.data.tum import write_sequence
from jaxdc.errors import InputDataError
from jaxdc.eval.baselines import BASELINE_LABELS
from jaxdc.pretrained import SHIPPED_MODELS

SPARSE_POINTS = 500
DRAWS = 8
BLUR_SIGMA_PX = 2.0
CONTRAST_SIGMAS_PX = (1.0, 4.0)  # scales of the images' local contrast reported beside the scores
LINEAR = BASELINE_LABELS["linear"]
CHECKPOINTS = (SHIPPED_MODELS["furnished"], SHIPPED_MODELS["rooms"])
OUT = {"motorcycle": "results/image_reliance", "rpx": "results/image_reliance_rpx"}  # the default --out per frame
SYNTHETIC = dict(scenes=10, frames=8, height=96, width=128, seed=1, test_scenes=5)  # the furnished validation scenes
QUICK_SYNTHETIC = dict(scenes=2, frames=4, height=24, width=32, seed=1, test_scenes=1)


def _grey(rgb: np.ndarray) -> np.ndarray:
    return np.repeat(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)[..., None], 3, axis=-1)


IMAGE_VARIANTS = {  # name -> (H,W,3) float32 [0,1] -> the same
    "as is": lambda rgb: rgb,
    "grey": _grey,
    f"blurred {BLUR_SIGMA_PX:g} px": lambda rgb: cv2.GaussianBlur(rgb, (0, 0), BLUR_SIGMA_PX),
    "blank (mean colour)": lambda rgb: np.broadcast_to(rgb.mean(axis=(0, 1)), rgb.shape).astype(np.float32),
}


def local_contrast(rgb: np.ndarray, sigma_px: float) -> float:
    """Mean |g - blur(g)| of the grey level g of `rgb` (H,W,3) in [0,1], blur a Gaussian of sigma_px pixels: how
    much detail the image holds at scales up to about sigma_px."""
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    return float(np.abs(grey - cv2.GaussianBlur(grey, (0, 0), sigma_px)).mean())


def _write_rgb(path: str, rgb: np.ndarray) -> None:
    if not cv2.imwrite(path, np.uint8(np.clip(np.round(rgb * 255), 0, 255))[..., ::-1]):
        raise InputDataError(path, "cv2.imwrite could not write the PNG")


def replace_images(folder: str, pattern: str, variant) -> int:
    """Rewrites every image matching `folder`/`pattern` (a glob) as variant(image); returns their number."""
    paths = sorted(glob.glob(os.path.join(folder, pattern)))
    for path in paths:
        _write_rgb(path, variant(read_rgb(path).astype(np.float32)))
    return len(paths)


def evaluate_variants(networks, base: str, pattern: str, scratch: str, **evaluate) -> dict:
    """{variant: evaluate_networks's results} on copies of the dataset at `base` whose colour images (the glob
    `pattern`) are replaced by each variant (the "as is" copy goes through the same 8-bit encoding), and under
    "local_contrast" the images' mean `local_contrast` at each of CONTRAST_SIGMAS_PX."""
    from jaxdc.eval.evaluate import evaluate_networks

    images = [read_rgb(path).astype(np.float32) for path in sorted(glob.glob(os.path.join(base, pattern)))]
    out = {"local_contrast": {f"{sigma:g}": float(np.mean([local_contrast(im, sigma) for im in images]))
                              for sigma in CONTRAST_SIGMAS_PX}}
    for name, variant in IMAGE_VARIANTS.items():
        folder = os.path.join(scratch, name.split()[0])
        shutil.copytree(base, folder)
        if not replace_images(folder, pattern, variant):
            raise InputDataError(folder, f"no colour image matches {pattern}")
        record = evaluate_networks(networks, folder, sparsity=(SPARSE_POINTS,), split="test", ablation=False,
                                   **evaluate)
        out[name] = [{"method": r["method"], "checkpoint": r["checkpoint"], "num_images": r["num_images"],
                      "metrics": r["metrics"]}
                     for r in record["results"]]
        shutil.rmtree(folder)
    return out


def synthetic_set(networks, scratch: str, quick: bool) -> dict:
    base = render_dataset(os.path.join(scratch, "furnished_val"), style="furnished",
                          **(QUICK_SYNTHETIC if quick else SYNTHETIC))
    return evaluate_variants(networks, base, "data/*/image/*.png", os.path.join(scratch, "synthetic"),
                             dataset="synthetic", protocol="synthetic")


def real_set(networks, sized: SizedFrame, draws: int, scratch: str) -> dict:
    base = os.path.join(scratch, "real_frame")
    write_sequence(base, [sized.view] * draws, [sized.depth] * draws, None, sized.K)
    return evaluate_variants(networks, base, "rgb/*.png", os.path.join(scratch, "real"), dataset="tum", protocol="nyu")


def set_markdown(title: str, record: dict) -> str:
    """One table: per method, MAE and RMSE over linear interpolation's in each image variant."""
    variants = {name: rows for name, rows in record.items() if name in IMAGE_VARIANTS}
    names = list(variants)
    linear = next(r["metrics"] for r in variants[names[0]] if r["method"] == LINEAR)
    contrast = ", ".join(f"{value:.3f} at {sigma} px" for sigma, value in record["local_contrast"].items())
    lines = [f"### {title} ({variants[names[0]][0]['num_images']} images)", "",
             "MAE / linear interpolation's, then RMSE / linear's, per image variant; linear interpolation: MAE "
             f"{linear['mae']:.4f} m, RMSE {linear['rmse']:.4f} m. The images' local contrast (mean |g - blur(g)| "
             f"of their grey level, 0-1): {contrast}.", "",
             "| method | " + " | ".join(f"MAE, {n}" for n in names) + " | " + " | ".join(f"RMSE, {n}" for n in names)
             + " |", "| --- |" + " ---: |" * (2 * len(names))]
    for i, r in enumerate(variants[names[0]]):
        if r["method"] in BASELINE_LABELS.values():
            continue
        rows = [variants[n][i]["metrics"] for n in names]
        cells = [f"{m['mae'] / linear['mae']:.3f}" for m in rows] + [f"{m['rmse'] / linear['rmse']:.3f}" for m in rows]
        lines.append(f"| {r['method']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report_markdown(report: dict) -> str:
    s = report["settings"]
    head = [f"# {__doc__.splitlines()[0]}", "",
            f"`python benchmarks/image_reliance.py{' --frame rpx' if s['frame'] == 'rpx' else ''}"
            f"{' --quick' if s['quick'] else ''}"
            + "".join(f" --checkpoint {c}" for c in s["given_checkpoints"]) + "`; "
            f"{SPARSE_POINTS} uniform sparse points; the image variants are the network's input only (the blur a "
            f"Gaussian of {BLUR_SIGMA_PX:g} px, the blank image the image's mean colour). Machine: "
            f"{report['machine']['cpu']}, jax {report['machine']['jax']}.", ""]
    size = "24x32" if s["quick"] else "96x128"
    body = [set_markdown(f"Furnished validation scenes, {size}", report["synthetic"]), "",
            set_markdown(f"{FRAMES[s['frame']].title.split(' (')[0]} (real), {size}, draws of its sparse points",
                         report["real"])]
    return "\n".join(head + body)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frame", choices=sorted(FRAMES), default="motorcycle")
    parser.add_argument("--out", default=None, help="default: results/image_reliance, or results/image_reliance_rpx")
    parser.add_argument("--data", default=None, help="the real frame's folder (default: the installed scikit-image's "
                                                     "skimage/data, or rpx-benchmark's assets)")
    parser.add_argument("--checkpoint", action="append", default=None,
                        help="model file or run (repeatable; default: the two shipped models)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    from jaxdc.workflows.evaluate_checkpoints import load_networks

    source = FRAMES[args.frame]
    try:
        frame = source.load(args.data or source.default_folder())
    except InputDataError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    networks = load_networks(list(args.checkpoint or CHECKPOINTS))
    (height, width), draws = ((24, 32), 2) if args.quick else ((96, 128), DRAWS)
    report = {"machine": machine_info((source.package,)),
              "settings": {"frame": args.frame, "quick": args.quick, "sparse_points": SPARSE_POINTS, "draws": draws,
                           "blur_sigma_px": BLUR_SIGMA_PX, "given_checkpoints": list(args.checkpoint or []),
                           "checkpoints": [n.checkpoint for n in networks]}}
    with tempfile.TemporaryDirectory() as scratch:
        report["synthetic"] = synthetic_set(networks, scratch, args.quick)
        report["real"] = real_set(networks, source.at_size(frame, height, width), draws, scratch)
    markdown = report_markdown(report)
    print(markdown)
    print("wrote", *save_results(report, markdown, args.out or OUT[args.frame], "image_reliance"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
