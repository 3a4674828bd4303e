"""Config of the data layer: which dataset, how samples are drawn, augmented and batched."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class DataConfig:
    dataset: str = "synthetic"  # "synthetic" (VOID layout, rendered by `jaxdc synth`), "void" or "nyu"
    root: str = "data/synthetic"  # dataset root (for VOID/synthetic: the density folder with the list files)
    height: int = 96  # training crop height in pixels (static shape of every batch)
    width: int = 128  # training crop width in pixels
    num_sparse: int = 500  # sparse points drawn per image where the dataset does not fix them (NYU)
    adjacent_offsets: tuple[int, ...] = (-2, 2)  # adjacent frames j = i + offset, clipped to the sequence
    pose_table: str = ""  # pose table joined to training samples ("" = <root>/poses_train.npz)
    augment: bool = True  # random crop / flip / scale and colour jitter on training samples
    num_workers: int = 0  # grain worker processes (0 = in-process; right for 2 cores)
    prefetch: int = 2  # batches prefetched by the grain iterator
