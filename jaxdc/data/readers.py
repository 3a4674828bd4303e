"""Which reader serves which dataset kind: `open_reader(data, split)` -> VoidDataset, NyuDataset or TumDataset.

The one place that maps `DataConfig.dataset` to a reader. Kept apart from `pipeline` (which imports
grain) so that the pose stage's spawned worker processes can open a reader without loading grain.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from jaxdc.data.config import DATASET_KINDS, DataConfig
from jaxdc.data.nyu import NyuDataset
from jaxdc.data.tum import TumDataset
from jaxdc.data.void import VoidDataset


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
    if data.dataset in ("synthetic", "void"):
        variant = data.sparse_variant if sparse_variant is None else sparse_variant
        return VoidDataset(root, split, offsets, sparse_variant=variant or None, val_scenes=data.val_scenes)
    if data.dataset == "nyu":
        return NyuDataset(root, split, num_sparse=num_sparse or data.num_sparse, seed=seed, adjacent_offsets=offsets,
                          val_scenes=data.val_scenes)
    if data.dataset == "tum":
        return TumDataset(root, split, num_sparse=num_sparse or data.num_sparse, seed=seed, adjacent_offsets=offsets,
                          val_scenes=data.val_scenes)
    raise ValueError(f"data.dataset must be one of {DATASET_KINDS}, got {data.dataset!r}")
