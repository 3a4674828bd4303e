"""Config of the data layer: which dataset, how samples are drawn, augmented and batched."""

from __future__ import annotations

import dataclasses

from jaxdc.field_checks import FieldChecks

DATASET_KINDS = ("synthetic", "void", "nyu", "tum")  # "synthetic" is read with the VOID reader (same layout)


@dataclasses.dataclass(frozen=True)
class DataConfig:
    dataset: str = "synthetic"  # "synthetic" (VOID layout, rendered by `jaxdc synth`), "void", "nyu" or "tum"
    root: str = "data/synthetic"  # dataset root (for VOID/synthetic: the density folder with the list files)
    height: int = 96  # training crop height in pixels (static shape of every batch)
    width: int = 128  # training crop width in pixels
    num_sparse: int = 500  # sparse points drawn per image where the dataset does not fix them (NYU, TUM)
    adjacent_offsets: tuple[int, ...] = (-2, 2)  # adjacent frames j = i + offset, clipped to the sequence
    sparse_variant: str = ""  # VOID-layout sparse lists <split>_sparse_depth_<variant>.txt ("" = the plain list)
    pose_table: str = ""  # pose table joined to training samples ("" = <root>/poses_train.npz)
    train_split: str = "train"  # split the training iterator reads
    # Validation split "val": the last this many sequences (VOID, synthetic) or scene folders (NYU) of the train
    # list, held out of "train" (0 = none). Pose tables stay per list (poses_train.npz covers both).
    val_scenes: int = 0
    augment: bool = True  # random crop / flip / scale and colour jitter on training samples
    # Random resize factor range (raised to cover the crop). Default no zoom: a zoom by s leaves ~1/s^2 of the
    # sparse points in the crop, and a network trained on sparser inputs than it is tested with over-corrects.
    scale_range: tuple[float, float] = (1.0, 1.0)
    flip_prob: float = 0.5  # probability of a horizontal flip (mirrors K and the relative poses too)
    brightness: float = 0.2  # brightness factor drawn from [1 - b, 1 + b], the same for all frames of a sample
    contrast: float = 0.2  # contrast factor drawn from [1 - c, 1 + c]
    saturation: float = 0.2  # saturation factor drawn from [1 - s, 1 + s]
    num_workers: int = 0  # grain worker processes (0 = in-process; right for 2 cores)
    read_threads: int = 2  # threads of the in-process grain reader (order and results stay deterministic)
    prefetch: int = 2  # batches prefetched by the grain iterator (per worker when num_workers > 0)
    eval_batch_size: int = 1  # images per eval batch (the last batch is padded, padded rows have index -1)
    eval_height: int = 0  # eval centre-crop height (0 = full frame)
    eval_width: int = 0  # eval centre-crop width (0 = full frame)

    def problems(self) -> list[str]:
        """Values no run can use (`jaxdc.field_checks`); [] when the section is usable. Whether the crop
        fits the images is checked when the images are read (`jaxdc.data.pipeline`)."""
        checks = FieldChecks("data", self)
        checks.one_of("dataset", DATASET_KINDS)
        checks.at_least(1, "height", "width", "num_sparse", "eval_batch_size")
        checks.at_least(0, "val_scenes", "num_workers", "read_threads", "prefetch", "eval_height", "eval_width")
        checks.require("adjacent_offsets", bool(self.adjacent_offsets) and all(self.adjacent_offsets),
                       "must be nonzero frame offsets, at least one")
        checks.require("scale_range", len(self.scale_range) == 2 and 0 < self.scale_range[0] <= self.scale_range[1],
                       "must be (low, high) with 0 < low <= high")
        checks.fraction("flip_prob", include_one=True)
        for name in ("brightness", "contrast", "saturation"):
            checks.fraction(name)
        checks.require("eval_width", bool(self.eval_height) == bool(self.eval_width),
                       f"set data.eval_height and data.eval_width both (a centre crop) or neither "
                       f"(data.eval_height={self.eval_height})")
        return checks.problems
