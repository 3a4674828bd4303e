"""Writing a synthetic dataset to disk in the VOID layout, with several sparse variants per frame.

Dataset layout written by `render_dataset` (the VOID layout, names from `jaxdc.data.void_layout`; one
root for all densities):

    <root>/data/<seq>/image/<ts>.png                      8-bit RGB
    <root>/data/<seq>/ground_truth/<ts>.png               16-bit, metres * 256, the true depth (all valid)
    <root>/data/<seq>/sparse_depth/<ts>.png               16-bit, default variant = uniform_500
    <root>/data/<seq>/validity_map/<ts>.png               16-bit, 256 where sparse depth is valid, else 0
    <root>/data/<seq>/sparse_depth_<variant>/<ts>.png     the other variants (see SPARSE_VARIANTS)
    <root>/data/<seq>/validity_map_<variant>/<ts>.png
    <root>/data/<seq>/absolute_pose/<ts>.txt              4x4 camera-to-world
    <root>/data/<seq>/K.txt                               3x3 intrinsics
    <root>/{train,test}_{image,sparse_depth,validity_map,ground_truth,intrinsics}.txt
    <root>/{train,test}_{sparse_depth,validity_map}_<variant>.txt

`<seq>` is `scene_NNN`, `<ts>` the zero-padded frame number (`000000`). List files hold one path per
line relative to `<root>`; the lists of one split are parallel (line k of each names frame k), and
intrinsics lines point at the sequence's K.txt. The plain `sparse_depth`/`validity_map` lists are the
default variant; `<split>_sparse_depth_uniform_500.txt` names the same files. A reader picks a variant
by name with `variant_list_name(split, kind, variant)`. Test scenes are the last `test_scenes` scenes.
Sparse points sample the true depth (style "rooms") or, where the style has a sensor model ("furnished"),
the sensor's depth: noisy values, and none in the sensor's holes.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from jaxdc.data import sparse as sparse_sampling
from jaxdc.data import void_layout as layout
from jaxdc.data.io import DEPTH_SCALE
from jaxdc.data.synth.render import STYLES, render_sequence
from jaxdc.errors import InputDataError

# variant name -> (sampler, number of points); "uniform" = sparse.sample_uniform, "features" = sparse.sample_features.
SPARSE_VARIANTS: dict[str, tuple[str, int]] = {
    "uniform_200": ("uniform", 200),
    "uniform_500": ("uniform", 500),
    "uniform_800": ("uniform", 800),
    "features_150": ("features", 150),
    "features_500": ("features", 500),
    "features_1500": ("features", 1500),
}
DEFAULT_VARIANT = "uniform_500"  # stored in the plain sparse_depth/ and validity_map/ folders


def variant_list_name(split: str, kind: str, variant: str | None = None) -> str:
    """Name of a list file at the dataset root, e.g. ("test", "sparse_depth", "features_500")
    -> "test_sparse_depth_features_500.txt"; variant None -> the plain (default-variant) list."""
    if variant is not None and variant not in SPARSE_VARIANTS:
        raise InputDataError("sparse variant", f"unknown variant {variant!r}; known: {sorted(SPARSE_VARIANTS)}")
    return layout.list_file_name(split, kind, variant)


def _variant_folders(variant: str) -> tuple[str, str]:
    """(sparse depth folder, validity folder) of a variant inside data/<seq>/; the default variant's are
    the plain folders."""
    stored_as = None if variant == DEFAULT_VARIANT else variant
    return tuple(layout.variant_folder(kind, stored_as) for kind in layout.VARIANT_KINDS)


def _write_png(path: str, image: np.ndarray) -> None:
    if not cv2.imwrite(path, image):
        raise InputDataError(path, "cv2.imwrite could not write the PNG")


def _write_matrix(path: str, matrix: np.ndarray) -> None:
    """A matrix as text, one row per line, with enough digits to round-trip float64 exactly."""
    with open(path, "w") as f:
        for row in matrix:
            f.write(" ".join(f"{x:.17g}" for x in row) + "\n")


def scene_seed(seed: int, scene: int) -> int:
    """The `render_sequence` seed of scene number `scene` in a dataset rendered with `seed`."""
    return int(np.random.SeedSequence((seed, scene)).generate_state(1)[0])


def default_test_scenes(scenes: int) -> int:
    """About a quarter of the scenes, at least one when there are two or more (one scene: train only)."""
    return 0 if scenes < 2 else max(1, round(scenes / 4))


# (kind, variant) of every list file of a split; variant None = the plain list (default variant for sparse).
_LIST_KEYS = ([(kind, None) for kind in layout.LIST_KINDS]
              + [(kind, variant) for kind in layout.VARIANT_KINDS for variant in SPARSE_VARIANTS])


def _quantised(depth: np.ndarray) -> np.ndarray:
    """Depth (H,W) metres -> the uint16 PNG values (metres * DEPTH_SCALE, 0 = no value)."""
    return np.clip(np.round(depth * DEPTH_SCALE), 0, 65535).astype(np.uint16)


def _write_frame(seq_dir: str, rel: str, ts: str, rgb: np.ndarray, depth: np.ndarray, measured: np.ndarray | None,
                 pose: np.ndarray, seeds: tuple[int, int, int]) -> dict[tuple[str, str | None], str]:
    """Write one frame's image, ground truth, pose and sparse variants; return (kind, variant) -> path.

    rgb (H,W,3) float32 [0,1], depth (H,W) float32 metres (the true depth: the ground truth), measured (H,W)
    float32 metres (the sensor's depth, 0 = hole; the sparse points are drawn from it) or None (drawn from
    the true depth), pose (4,4) camera-to-world; seeds = (dataset seed, scene, frame) seed the sparse draws;
    paths are relative to the dataset root.
    """
    rgb8 = np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)
    gt16 = _quantised(depth)
    source16 = gt16 if measured is None else _quantised(measured)
    source_depth = source16.astype(np.float32) / DEPTH_SCALE
    _write_png(os.path.join(seq_dir, layout.IMAGE, f"{ts}.png"), rgb8[..., ::-1])  # cv2 writes BGR
    _write_png(os.path.join(seq_dir, layout.GROUND_TRUTH, f"{ts}.png"), gt16)
    _write_matrix(os.path.join(seq_dir, layout.ABSOLUTE_POSE, f"{ts}.txt"), pose)
    entries = {(layout.IMAGE, None): f"{rel}/{layout.IMAGE}/{ts}.png",
               (layout.GROUND_TRUTH, None): f"{rel}/{layout.GROUND_TRUTH}/{ts}.png",
               (layout.INTRINSICS, None): f"{rel}/{layout.INTRINSICS_FILE}"}
    for variant_id, (variant, (sampler, count)) in enumerate(SPARSE_VARIANTS.items()):
        rng = np.random.default_rng(np.random.SeedSequence(seeds + (variant_id,)))
        source = f"{rel}/{ts}"
        if sampler == "uniform":
            sparse = sparse_sampling.sample_uniform(source_depth, count, rng, source=source)
        else:
            sparse = sparse_sampling.sample_features(rgb8, source_depth, count, rng, source=source)
        sparse16 = np.round(sparse * DEPTH_SCALE).astype(np.uint16)
        validity16 = np.where(sparse16 > 0, layout.VALIDITY_VALUE, 0).astype(np.uint16)
        sparse_dir, validity_dir = _variant_folders(variant)
        _write_png(os.path.join(seq_dir, sparse_dir, f"{ts}.png"), sparse16)
        _write_png(os.path.join(seq_dir, validity_dir, f"{ts}.png"), validity16)
        entries[(layout.SPARSE_DEPTH, variant)] = f"{rel}/{sparse_dir}/{ts}.png"
        entries[(layout.VALIDITY_MAP, variant)] = f"{rel}/{validity_dir}/{ts}.png"
    for kind in layout.VARIANT_KINDS:  # the plain lists name the default variant's files
        entries[(kind, None)] = entries[(kind, DEFAULT_VARIANT)]
    return entries


def checked_test_scenes(scenes: int, frames: int, test_scenes: int | None, source: str) -> int:
    """The number of held-out scenes (`default_test_scenes` when None), after checking the dataset's size;
    InputDataError naming `source` for scenes or frames < 1 or test_scenes outside [0, scenes]."""
    if scenes < 1 or frames < 1:
        raise InputDataError(source, f"need scenes >= 1 and frames >= 1, got {scenes} and {frames}")
    test_scenes = default_test_scenes(scenes) if test_scenes is None else test_scenes
    if not 0 <= test_scenes <= scenes:
        raise InputDataError(source, f"test_scenes must be in [0, {scenes}], got {test_scenes}")
    return test_scenes


def render_dataset(out: str | os.PathLike, scenes: int, frames: int, height: int, width: int, seed: int,
                   test_scenes: int | None = None, style: str = "rooms") -> str:
    """Render `scenes` sequences of `frames` frames of `style` and write them in the VOID layout (module
    docstring).

    Scene k is rendered with `scene_seed(seed, k)`; every sparse map draws from a Generator seeded by
    (seed, scene, frame, variant), so the output is byte-identical for the same arguments. The ground
    truth is the true depth. Sparse samples are taken from the 16-bit-quantised true depth (style
    "rooms": sparse and ground-truth PNGs agree exactly at sampled pixels), or from the 16-bit-quantised
    sensor depth where the style has a sensor model ("furnished": noisy values, no sample in a hole).
    The last `test_scenes` scenes (default `default_test_scenes`) form the test split. Existing files
    under `out` are overwritten, others left alone. Returns `out` as a str.
    """
    test_scenes = checked_test_scenes(scenes, frames, test_scenes, "render_dataset")
    if style not in STYLES:
        raise InputDataError("render_dataset", f"unknown style {style!r}; known: {', '.join(STYLES)}")
    root = os.fspath(out)
    lists = {(split, key): [] for split in ("train", "test") for key in _LIST_KEYS}
    for scene in range(scenes):
        split = "train" if scene < scenes - test_scenes else "test"
        rel = f"{layout.DATA_FOLDER}/scene_{scene:03d}"
        seq_dir = os.path.join(root, *rel.split("/"))
        for folder in [layout.IMAGE, layout.GROUND_TRUTH, layout.ABSOLUTE_POSE] + [
                name for variant in SPARSE_VARIANTS for name in _variant_folders(variant)]:
            os.makedirs(os.path.join(seq_dir, folder), exist_ok=True)
        sequence = render_sequence(scene_seed(seed, scene), frames, height, width, style=style)
        _write_matrix(os.path.join(seq_dir, layout.INTRINSICS_FILE), sequence.K)
        for k in range(frames):
            measured = None if sequence.sensor_depth is None else sequence.sensor_depth[k]
            entries = _write_frame(seq_dir, rel, f"{k:06d}", sequence.rgb[k], sequence.depth[k], measured,
                                   sequence.cam_to_world[k], (seed, scene, k))
            for key, path in entries.items():
                lists[(split, key)].append(path)
    for (split, (kind, variant)), lines in lists.items():
        with open(os.path.join(root, variant_list_name(split, kind, variant)), "w") as f:
            f.write("".join(line + "\n" for line in lines))
    return root
