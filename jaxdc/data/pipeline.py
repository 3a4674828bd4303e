"""grain input pipelines: training batches (shuffled, augmented, joined with the pose table) and eval batches.

Training: `MapDataset.range(N)` -> seeded shuffle -> random_map (load frame i and its adjacent images,
join the pose table, augment) -> batch(drop_remainder=True) -> repeat (each epoch reshuffled and
re-augmented, deterministically from the seed) -> iterator. Every batch is a pure function of
(seed, step): `make_train_iterator(config, start_step=k)` yields exactly the batches k, k+1, ... of a
fresh run. The iterator's `get_state()` / `set_state()` (grain's, a small dict) checkpoint it too;
that state counts batches from `start_step`, so restore it into an iterator made with the same
`start_step`. One epoch is N // batch_size steps (`steps_per_epoch`).

Batches are dicts of numpy arrays with static shapes (B = batch size, J = len(adjacent_offsets)):
    rgb (B,H,W,3) float32 [0,1], sparse (B,H,W,1) float32 metres, gt (B,H,W,1) float32 metres,
    K (B,3,3) float32, rgb_adj (B,J,H,W,3) float32, pose (B,J,4,4) float32 T_ij (identity where
    invalid), pose_valid (B,J) float32, index (B,) int32 (frame index in the reader).

Eval (`make_eval_batches`): the split in file order, no augmentation, full frames or the centre crop
(data.eval_height x data.eval_width), batches of data.eval_batch_size with keys rgb, sparse, gt, K,
index; the last batch is padded by repeating its final image with index -1. Sparse points: the
dataset's own maps (VOID: the density folder `void_<sparsity>`; synthetic: variant `uniform_<sparsity>`
or a variant name) or, for NYU, `sparsity` uniform draws seeded per image by (eval.seed, i).
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Iterator
from typing import Protocol

import grain
import numpy as np

from jaxdc.data import augment as augmentation
from jaxdc.data.config import DataConfig
from jaxdc.data.readers import open_reader  # also this module's public name: callers use pipeline.open_reader
from jaxdc.errors import ConfigError, InputDataError


class PoseLookup(Protocol):
    """What the pipeline needs of a pose table (jaxdc.poses.table.PoseTable has it)."""

    def lookup(self, frame_key: str, adjacent_key: str) -> tuple[np.ndarray, bool]:
        """T_ij (4,4) mapping camera-i to camera-j coordinates, and whether the estimate is valid."""


class TrainSampleLoader:
    """(index, rng) -> one training sample with the batch keys (module docstring), shapes (height, width).

    `poses` is any object with `lookup(frame_key, adjacent_key) -> (T_ij, valid)`; None means no poses
    (identity, pose_valid 0: the photometric term is off). `rng` draws NYU's sparse points and the
    augmentation; with data.augment False the sample is the centre crop.
    """

    def __init__(self, reader, poses: PoseLookup | None, data: DataConfig):
        self.reader = reader
        self.poses = poses
        self.data = data

    def _adjacent(self, i: int, frame: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """rgb_adj (J,H,W,3), pose (J,4,4) T_ij and pose_valid (J,) of frame i (its loaded `frame`)."""
        shape = frame["rgb"].shape
        neighbours = self.reader.adjacent_index(i)
        rgb_adj = np.zeros((len(neighbours),) + shape, np.float32)
        pose = np.tile(np.eye(4, dtype=np.float32), (len(neighbours), 1, 1))
        valid = np.zeros(len(neighbours), np.float32)
        for k, j in enumerate(neighbours):
            image = self.reader.load_rgb(j)
            if image.shape != shape:
                raise InputDataError(self.reader.image_path(j), f"adjacent image has shape {image.shape}, "
                                                                f"frame {self.reader.image_path(i)} has {shape}")
            # The photometric warp projects frame i's points into frame j with frame i's K: one camera.
            if not np.array_equal(self.reader.intrinsics(j), frame["K"]):
                raise InputDataError(self.reader.image_path(j), "adjacent frame has other intrinsics than frame "
                                                                f"{self.reader.image_path(i)}")
            rgb_adj[k] = image
            if self.poses is not None:
                T, ok = self.poses.lookup(self.reader.frame_key(i), self.reader.frame_key(j))
                if ok:  # an invalid pair keeps the identity, whatever the table stores
                    pose[k], valid[k] = np.asarray(T, np.float32), 1.0
        return rgb_adj, pose, valid

    def __call__(self, index: int, rng: np.random.Generator) -> dict:
        i = int(index)
        frame = self.reader.load(i, rng)
        rgb_adj, pose, valid = self._adjacent(i, frame)
        sample = {"rgb": frame["rgb"], "sparse": frame["sparse"], "gt": frame["gt"], "K": frame["K"],
                  "rgb_adj": rgb_adj, "pose": pose}
        height, width = self.data.height, self.data.width
        if height > frame["rgb"].shape[0] or width > frame["rgb"].shape[1]:
            # The zoom augmentation would upscale the image to cover the crop: refused, not invented.
            raise ConfigError(f"data.height x data.width = {height}x{width}: larger than the "
                              f"{frame['rgb'].shape[0]}x{frame['rgb'].shape[1]} training image "
                              f"{self.reader.image_path(i)}")
        if self.data.augment:
            sample = augmentation.augment(sample, rng, height, width, self.data)
        else:
            sample = augmentation.centre_crop(sample, height, width)
        return {
            "rgb": sample["rgb"].astype(np.float32),
            "sparse": sample["sparse"].astype(np.float32),
            "gt": sample["gt"].astype(np.float32),
            "K": sample["K"].astype(np.float32),
            "rgb_adj": sample["rgb_adj"].astype(np.float32),
            "pose": sample["pose"].astype(np.float32),
            "pose_valid": valid,
            "index": np.int32(i),
        }


def _seeds(seed: int) -> tuple[int, int]:
    """Independent shuffle and augmentation seeds from one master seed."""
    shuffle_seed, sample_seed = np.random.SeedSequence([seed, 0xDA7A]).generate_state(2)
    return int(shuffle_seed), int(sample_seed)


def build_train_dataset(reader, poses: PoseLookup | None, data: DataConfig, batch_size: int,
                        seed: int, process_index: int = 0, process_count: int = 1) -> grain.MapDataset:
    """The infinite, batched training MapDataset (module docstring); element k is batch k.

    With several processes (data-parallel training), process p keeps rows p, p + P, ... of every global
    batch of `batch_size`: the same shuffle, augmentation seeds and dropped remainder as one process,
    batched by batch_size / P. With one process the elements are the global batches themselves.
    """
    if len(reader) < batch_size:
        raise InputDataError(reader.root, f"{len(reader)} training frames, fewer than one batch of {batch_size}")
    if batch_size % process_count:
        raise ValueError(f"batch size {batch_size} is not a multiple of the process count {process_count}")
    shuffle_seed, sample_seed = _seeds(seed)
    samples = (grain.MapDataset.range(len(reader))
               .shuffle(seed=shuffle_seed)
               .random_map(TrainSampleLoader(reader, poses, data), seed=sample_seed))
    used = len(reader) // batch_size * batch_size
    # Slices keep grain's epoch offset, so every repeat is reshuffled exactly as without slicing.
    return (samples[:used][process_index::process_count]
            .batch(batch_size // process_count, drop_remainder=True)
            .repeat(None))


def iterate(dataset: grain.MapDataset, data: DataConfig, start_step: int = 0) -> grain.DatasetIterator:
    """A grain iterator over `dataset` from element `start_step`, with the config's threads/workers/prefetch."""
    if start_step:
        dataset = dataset.slice(slice(start_step, None))
    read = grain.ReadOptions(num_threads=data.read_threads, prefetch_buffer_size=data.prefetch)
    stream = dataset.to_iter_dataset(read)
    if data.num_workers > 0:
        stream = stream.mp_prefetch(grain.MultiprocessingOptions(num_workers=data.num_workers,
                                                                 per_worker_buffer_size=max(1, data.prefetch)))
    return iter(stream)


def load_pose_table(data: DataConfig, reader):
    """The pose table of the training split (data.pose_table, else <root>/poses_<train_split>.npz).

    The table is made for the split's whole list (`jaxdc poses` ignores data.val_scenes), so it serves the
    training frames whichever sequences are held out for validation. Refused (InputDataError) if it was made
    for another frame list or for files that changed since (the table's content digest: every image and
    sparse file of the list is read and hashed once here), if a T is unusable, or if it lacks a pair the
    reader needs: better now than a KeyError hours into training.
    """
    path = data.pose_table or os.path.join(data.root, f"poses_{data.train_split}.npz")
    if not os.path.isfile(path):
        raise InputDataError(path, "pose table not found: run `jaxdc poses` first, or set data.pose_table")
    from jaxdc.poses.table import DatasetId, PoseTable  # here: the data layer needs poses only for training

    keys = [reader.frame_key(i) for i in range(len(reader))]
    whole = reader if data.val_scenes == 0 else open_reader(dataclasses.replace(data, val_scenes=0), data.train_split)
    variant = data.sparse_variant if data.dataset in ("synthetic", "void") else ""
    table = PoseTable.load(path, expect_dataset=DatasetId.of_reader(whole, data.train_split, variant))
    for i in range(len(reader)):
        for j in reader.adjacent_index(i):
            table.lookup(keys[i], keys[j])  # raises MissingPoseError (an InputDataError) naming the pair
    return table


def steps_per_epoch(config) -> int:
    """Training steps in one epoch: (frames of the training split) // batch size."""
    reader = open_reader(config.data, config.data.train_split, seed=config.seed)
    return len(reader) // config.train.batch_size


def make_train_iterator(config, start_step: int = 0, process_index: int = 0,
                        process_count: int = 1) -> grain.DatasetIterator:
    """Training batches of `config` (a jaxdc.config.Config) from step `start_step` on; see the module docstring.

    process_index / process_count: this process's share of each global batch (`build_train_dataset`).
    """
    data = config.data
    reader = open_reader(data, data.train_split, seed=config.seed)
    dataset = build_train_dataset(reader, load_pose_table(data, reader), data, config.train.batch_size, config.seed,
                                  process_index, process_count)
    return iterate(dataset, data, start_step)


class EvalBatches:
    """Iterable over the eval batches of one reader (module docstring); `len()` is the number of batches.

    Attributes: reader, num_images, frame_keys (one per image, in order).
    """

    def __init__(self, reader, data: DataConfig):
        if bool(data.eval_height) != bool(data.eval_width):
            raise ValueError(f"data.eval_height={data.eval_height}, data.eval_width={data.eval_width}: set both "
                             "(a centre crop) or neither (full frames)")
        self.reader = reader
        self.data = data
        self.num_images = len(reader)
        self.frame_keys = [reader.frame_key(i) for i in range(self.num_images)]
        self.batch_size = data.eval_batch_size

    def __len__(self) -> int:
        return -(-self.num_images // self.batch_size)

    def _sample(self, k: int) -> dict:
        i = min(k, self.num_images - 1)  # k past the end pads the last batch
        frame = self.reader.load(i)
        sample = {key: frame[key] for key in ("rgb", "sparse", "gt", "K")}
        height, width = sample["rgb"].shape[:2]
        crop_height, crop_width = self.data.eval_height, self.data.eval_width
        if crop_height and crop_width:
            if crop_height > height or crop_width > width:
                raise ConfigError(f"data.eval_height x data.eval_width = {crop_height}x{crop_width}: larger than the "
                                  f"{height}x{width} test image {self.reader.image_path(i)}")
            sample = augmentation.centre_crop(sample, crop_height, crop_width)
        if not np.any(sample["sparse"] > 0):
            raise InputDataError(self.reader.image_path(i), f"test frame {self.frame_keys[i]!r} has no sparse depth "
                                                            "point (inside the eval crop): nothing to complete from")
        sample["index"] = np.int32(k if k < self.num_images else -1)
        return {key: np.asarray(value, np.int32 if key == "index" else np.float32) for key, value in sample.items()}

    def __iter__(self) -> Iterator[dict]:
        dataset = grain.MapDataset.range(len(self) * self.batch_size).map(self._sample).batch(self.batch_size)
        return iterate(dataset, self.data)


def _void_density_root(root: str, sparsity: int | str | None) -> str:
    if sparsity is None:
        return root
    root = os.path.abspath(root)
    match = re.fullmatch(r"void_(\d+)", os.path.basename(root))
    if match is None:
        raise InputDataError(root, f"cannot pick VOID density {sparsity}: the root is not a void_<N> folder")
    chosen = os.path.join(os.path.dirname(root), f"void_{sparsity}")
    if not os.path.isdir(chosen):
        raise InputDataError(chosen, f"VOID density folder for sparsity {sparsity} not found")
    return chosen


def make_eval_batches(config, root: str | os.PathLike | None, split: str,
                      sparsity: int | str | None) -> EvalBatches:
    """Eval batches of `split` under `root` (None = config.data.root) at one sparsity (module docstring).

    sparsity: NYU: number of uniform samples (None = data.num_sparse); VOID: the density (selects the
    sibling folder void_<N>; None = root as given); synthetic: an int N = variant uniform_<N>, a str =
    the variant name (e.g. "features_150"), None = data.sparse_variant ("" = the plain sparse list).
    """
    data = config.data
    root = os.fspath(root if root is not None else data.root)
    if data.dataset == "void":
        root = _void_density_root(root, sparsity)
    variant = f"uniform_{sparsity}" if isinstance(sparsity, int) else sparsity
    reader = open_reader(data, split, root, adjacent_offsets=(),
                         sparse_variant=variant if data.dataset == "synthetic" else "",
                         num_sparse=sparsity if isinstance(sparsity, int) else None, seed=config.eval.seed)
    return EvalBatches(reader, data)
