"""Which reader serves which dataset kind: `open_reader(data, split)` -> VoidDataset, NyuDataset or TumDataset.

The one place that maps `DataConfig.dataset` to a reader, and that tells a root's kind from its files
(`detect_dataset`). Kept apart from `pipeline` (which imports grain) so that the pose stage's spawned
worker processes can open a reader without loading grain.

Detection: list files `<root>/<split>_image.txt` are the VOID layout; with sparse-variant lists
(`<split>_sparse_depth_<variant>.txt`, which `jaxdc synth` writes and the VOID release has not) it is
"synthetic", else "void". `<root>/{train,val,test}/<scene>/*.h5` is "nyu". `rgb.txt` with `depth.txt` in
the root, in its sequence folders or in those of its split folders is "tum".
"""

from __future__ import annotations

import glob
import os
from collections.abc import Sequence

from jaxdc.data.config import DATASET_KINDS, DataConfig
from jaxdc.data.nyu import NyuDataset
from jaxdc.data.tum import TumDataset
from jaxdc.data.void import VoidDataset
from jaxdc.errors import InputDataError

VOID_LAYOUT_KINDS = ("synthetic", "void")
SPLITS = ("train", "test")


def sparse_variants(root: str | os.PathLike, split: str) -> list[str]:
    """Names of the sparse variants with lists at a VOID-layout root (`<split>_sparse_depth_<name>.txt`), sorted."""
    prefix = os.path.join(os.fspath(root), f"{split}_sparse_depth_")
    return sorted(path[len(prefix):-len(".txt")] for path in glob.glob(glob.escape(prefix) + "*.txt"))


def detect_dataset(root: str | os.PathLike) -> str:
    """The dataset kind ("synthetic", "void", "nyu" or "tum") of the files at `root` (module docstring).

    Raises InputDataError naming the root and what each kind would need when none matches.
    """
    root = os.fspath(root)
    if not os.path.isdir(root):
        raise InputDataError(root, "dataset root not found")
    splits = [split for split in SPLITS if os.path.isfile(os.path.join(root, f"{split}_image.txt"))]
    if splits:
        return "synthetic" if any(sparse_variants(root, split) for split in splits) else "void"
    if glob.glob(os.path.join(glob.escape(root), "*", "*", "*.h5")):
        return "nyu"
    for depth in range(3):  # <root>, <root>/<seq>, <root>/<split>/<seq>
        for listed in glob.glob(os.path.join(glob.escape(root), *("*",) * depth, "rgb.txt")):
            if os.path.isfile(os.path.join(os.path.dirname(listed), "depth.txt")):
                return "tum"
    raise InputDataError(root, "cannot tell the dataset kind: no train_image.txt or test_image.txt list (the VOID "
                               "layout of `jaxdc synth` and of a VOID density folder), no <split>/<scene>/*.h5 "
                               "files (NYU) and no rgb.txt with depth.txt (TUM RGB-D); choose the root that holds "
                               "them, or name the kind")


def check_sparse_variant(root: str | os.PathLike, split: str, variant: str) -> None:
    """InputDataError naming the missing list and the variants the root has, if `variant` has no list there."""
    path = os.path.join(os.fspath(root), f"{split}_sparse_depth_{variant}.txt")
    if not os.path.isfile(path):
        found = sparse_variants(root, split)
        raise InputDataError(path, f"no list of sparse variant {variant!r}; this root has "
                                   + (f"the variants {', '.join(found)}" if found else "no variant lists, "
                                      "only the plain <split>_sparse_depth.txt"))


def open_reader(data: DataConfig, split: str, root: str | os.PathLike | None = None,
                adjacent_offsets: Sequence[int] | None = None, sparse_variant: str | None = None,
                num_sparse: int | None = None, seed: int = 0) -> VoidDataset | NyuDataset | TumDataset:
    """The reader of `data.dataset` for one split; arguments left as None take the config's values.

    split: "train", "val" (the last `data.val_scenes` sequences / scenes of train, which "train" then leaves
    out) or "test".
    sparse_variant: VOID-layout sparse lists to read ("" = the plain ones; ignored for NYU and TUM);
    num_sparse, seed: NYU's and TUM's uniform draws per image (ignored for VOID, whose sparse maps are files).
    Raises ValueError for an unknown `data.dataset`.
    """
    root = os.fspath(root if root is not None else data.root)
    offsets = data.adjacent_offsets if adjacent_offsets is None else tuple(adjacent_offsets)
    if data.dataset in VOID_LAYOUT_KINDS:
        variant = data.sparse_variant if sparse_variant is None else sparse_variant
        return VoidDataset(root, split, offsets, sparse_variant=variant or None, val_scenes=data.val_scenes)
    if data.dataset == "nyu":
        return NyuDataset(root, split, num_sparse=num_sparse or data.num_sparse, seed=seed, adjacent_offsets=offsets,
                          val_scenes=data.val_scenes)
    if data.dataset == "tum":
        return TumDataset(root, split, num_sparse=num_sparse or data.num_sparse, seed=seed, adjacent_offsets=offsets,
                          val_scenes=data.val_scenes)
    raise ValueError(f"data.dataset must be one of {DATASET_KINDS}, got {data.dataset!r}")
