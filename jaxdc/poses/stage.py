"""The `jaxdc poses` command: a pose table for every (frame, adjacent frame) pair of a dataset split.

Pairs are (i, j) for each frame i and each j in `reader.adjacent_index(i)` (the dataset reader defines
adjacency and clips it to the sequence; a clipped j == i is stored as invalid "same_frame"). Pairs run
in spawned worker processes (OpenCV limited to one thread each), grouped by frame i so that a worker
extracts each frame's SIFT features once and reuses them for all the pairs the frame is part of.

Resume: when the output table exists, its pairs are kept and only the missing ones are computed; it
must have been made for the same dataset (DatasetId) with the same settings, else the command stops
with an error rather than mixing two kinds of poses in one table. The partial table is saved every
SAVE_EVERY_S seconds and on SIGINT (Ctrl-C) or SIGTERM (`jaxdc.interrupts`: the command then exits 130
or 143), so an interrupted run loses at most that much work.

Source "dataset" builds the same table from the dataset's own camera-to-world poses (synthetic GT,
VOID VIO): T_ij = inv(P_j) @ P_i. With source "sift_pnp" and a dataset that has poses, every valid pair
also records its error against them (qc reference_rotation_error_deg / reference_translation_error_m).
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import cv2
import numpy as np
from tqdm import tqdm

from jaxdc.data import readers
from jaxdc.data.config import DataConfig
from jaxdc.errors import InputDataError, Interrupted
from jaxdc.interrupts import StopRequests
from jaxdc.poses import estimate
from jaxdc.poses.config import PoseConfig
from jaxdc.poses.table import DatasetId, PoseTable, PoseTableMismatch, content_fingerprint

if TYPE_CHECKING:
    from jaxdc.config import Config

SOURCES = ("sift_pnp", "dataset")
# Errors of an estimated pose against the dataset's own poses (NaN without them, or for source "dataset").
REFERENCE_FIELDS = ("reference_rotation_error_deg", "reference_translation_error_m")
QC_FIELDS = estimate.QC_FIELDS + REFERENCE_FIELDS
SAVE_EVERY_S = 60.0  # how often a running command writes its partial table (for resume after a crash)
CACHE_FRAMES = 48  # frames (features + sparse depth) a worker keeps; > 2 * max |adjacent offset| + 1
# Frames per batch of tasks sent to a worker. A batch is consecutive frames, so a frame's features serve
# all its pairs; only the 2 * max|offset| frames at a batch's ends are extracted twice (by two workers).
MAX_CHUNK = 64
# Fewer frames than this per worker run in this process: starting a worker (~1-3 s) would cost more.
MIN_FRAMES_PER_WORKER = 16


def open_dataset(kind: str, root: str, split: str, adjacent_offsets: tuple[int, ...], sparse_variant: str,
                 num_sparse: int, seed: int):
    """`jaxdc.data.readers.open_reader` for dataset kind `kind` ("synthetic", "void" or "nyu").

    sparse_variant: VOID-layout sparse lists to read ("" = the plain ones); num_sparse, seed: NYU's draws.
    Plain arguments (no Config) so that a `functools.partial` of it pickles cheaply into spawned workers.
    """
    return readers.open_reader(DataConfig(dataset=kind), split, root, adjacent_offsets, sparse_variant, num_sparse,
                               seed)


def enumerate_pairs(reader) -> list[tuple[int, int]]:
    """All (i, j) pairs in frame order, then the reader's adjacency order; duplicates from clipping dropped."""
    pairs = []
    for i in range(len(reader)):
        pairs.extend(dict.fromkeys((i, int(j)) for j in reader.adjacent_index(i)))
    return pairs


def pose_settings(source: str, dataset_kind: str, adjacent_offsets: Sequence[int], pose_config: PoseConfig,
                  sparse: dict | None = None) -> dict:
    """What determines the table's poses (stored in its header; a resumed table must match exactly).

    `sparse`: how the reader draws sparse depth where the dataset does not fix it (NYU: count and seed).
    """
    settings = {"source": source, "dataset": dataset_kind, "adjacent_offsets": [int(o) for o in adjacent_offsets]}
    if sparse:
        settings["sparse"] = dict(sparse)
    if source == "sift_pnp":
        # workers and source do not change a pose; everything else in PoseConfig does.
        settings["pose_config"] = {k: v for k, v in dataclasses.asdict(pose_config).items()
                                   if k not in ("workers", "source")}
    return settings


@dataclasses.dataclass(frozen=True)
class _Frame:
    key: str
    features: estimate.Features | None  # None for source "dataset"
    sparse: np.ndarray  # (H,W,1) metres
    K: np.ndarray  # (3,3)
    cam_to_world: np.ndarray | None  # (4,4) or None when the dataset has no poses


class PairSolver:
    """Computes table rows for pairs of one reader, caching the last CACHE_FRAMES frames' features."""

    def __init__(self, reader, source: str, pose_config: PoseConfig):
        self.reader = reader
        self.source = source
        self.pose_config = pose_config
        self._cache: collections.OrderedDict[int, _Frame] = collections.OrderedDict()

    def frame(self, i: int) -> _Frame:
        if i in self._cache:
            self._cache.move_to_end(i)
            return self._cache[i]
        sample = self.reader.load(i)
        features = estimate.extract_features(sample["rgb"], self.pose_config) if self.source == "sift_pnp" else None
        pose = sample.get("cam_to_world")
        frame = _Frame(self.reader.frame_key(i), features, sample["sparse"], np.asarray(sample["K"], np.float64),
                       None if pose is None else np.asarray(pose, np.float64))
        self._cache[i] = frame
        if len(self._cache) > CACHE_FRAMES:
            self._cache.popitem(last=False)
        return frame

    def solve(self, i: int, js: Sequence[int]) -> list[tuple]:
        """Rows (frame key, adjacent key, T_ij, valid, qc) for the pairs (i, j) of every j in js."""
        return [self._solve_pair(i, j) for j in js]

    def _solve_pair(self, i: int, j: int) -> tuple:
        fi, fj = self.frame(i), self.frame(j)
        if i == j:
            result = estimate.failed("same_frame")
        elif self.source == "dataset":
            result = self._dataset_pose(fi, fj)
        else:
            result = estimate.estimate_from_features(fi.features, fj.features, fi.sparse, fi.K, self.pose_config)
        qc = dict(result.qc)
        qc.update({name: float("nan") for name in REFERENCE_FIELDS})
        if self.source == "sift_pnp" and result.valid and fi.cam_to_world is not None \
                and fj.cam_to_world is not None:
            qc["reference_rotation_error_deg"], qc["reference_translation_error_m"] = \
                estimate.pose_error(result.T_ij, _relative_pose(fi, fj))
        return fi.key, fj.key, result.T_ij, result.valid, qc

    def _dataset_pose(self, fi: _Frame, fj: _Frame) -> estimate.PoseEstimate:
        if fi.cam_to_world is None or fj.cam_to_world is None:
            missing = fi.key if fi.cam_to_world is None else fj.key
            raise InputDataError(missing, "frame has no camera pose; --source dataset needs the dataset's "
                                          "absolute poses")
        T = _relative_pose(fi, fj)
        qc = {name: float("nan") for name in estimate.QC_FIELDS}
        qc.update(translation_m=float(np.linalg.norm(T[:3, 3])), rotation_deg=estimate.rotation_angle_deg(T[:3, :3]),
                  status="ok")
        # The same plausibility limits as estimated poses, which a loaded table is checked against.
        if qc["translation_m"] > self.pose_config.max_translation_m:
            return estimate.failed("implausible_translation", qc)
        if qc["rotation_deg"] > self.pose_config.max_rotation_deg:
            return estimate.failed("implausible_rotation", qc)
        return estimate.PoseEstimate(T, True, qc)


def _relative_pose(fi: _Frame, fj: _Frame) -> np.ndarray:
    """T_ij = inv(P_j) @ P_i from the frames' camera-to-world poses (docs/conventions.md)."""
    return np.linalg.inv(fj.cam_to_world) @ fi.cam_to_world


_WORKER: PairSolver | None = None  # the PairSolver of a worker process


def _init_worker(open_reader: Callable, source: str, pose_config: PoseConfig) -> None:
    global _WORKER
    # Ctrl-C reaches the whole process group; the parent saves the table and ends the pool, so a worker
    # ignores it rather than dying with a traceback of its own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)  # one process per core already; OpenCV threads would oversubscribe them
    _WORKER = PairSolver(open_reader(), source, pose_config)


def _solve_in_worker(task: tuple[int, tuple[int, ...]]) -> list[tuple]:
    return _WORKER.solve(*task)


def _resumable(out: str | None, dataset: DatasetId, settings: dict) -> PoseTable | None:
    """The existing table at `out` when it may be resumed; None when there is none; error when it differs."""
    if out is None or not os.path.exists(out):
        return None
    table = PoseTable.load(out, expect_dataset=dataset)
    if table.settings != settings:
        diff = sorted(k for k in set(table.settings) | set(settings) if table.settings.get(k) != settings.get(k))
        raise PoseTableMismatch(out, f"existing pose table was made with other settings ({', '.join(diff)}: "
                                     f"{[table.settings.get(k) for k in diff]} vs {[settings.get(k) for k in diff]}); "
                                     "delete it or choose another --out")
    return table


def build_pose_table(open_reader: Callable, root: str, split: str, settings: dict, pose_config: PoseConfig,
                     workers: int, out: str | None = None, progress: bool = True,
                     sparse_variant: str = "") -> PoseTable:
    """The table of every pair of the reader that `open_reader()` returns, resuming from `out` if it exists.

    open_reader: zero-argument callable returning a dataset reader (len, frame_key, adjacent_index, load);
    it must pickle when workers > 1 (each worker opens its own reader). root, split, sparse_variant name
    the dataset in the table (DatasetId). Saves to `out` when given.
    """
    source = settings["source"]
    reader = open_reader()
    keys = [reader.frame_key(i) for i in range(len(reader))]
    dataset = DatasetId.of(root, split, keys, sparse_variant,
                           content_fingerprint([reader.source_files(i) for i in range(len(reader))]))
    existing = _resumable(out, dataset, settings)
    pairs = enumerate_pairs(reader)
    rows = {} if existing is None else {(i, j): existing.row(keys[i], keys[j]) for i, j in pairs
                                        if (keys[i], keys[j]) in existing}
    todo: dict[int, list[int]] = {}
    for i, j in pairs:
        if (i, j) not in rows:
            todo.setdefault(i, []).append(j)
    tasks = [(i, tuple(js)) for i, js in todo.items()]

    def table_of_rows() -> PoseTable:
        return PoseTable.from_rows(dataset, settings, QC_FIELDS, (rows[p] for p in pairs if p in rows))

    bar = tqdm(total=sum(len(js) for _, js in tasks), unit="pair", desc=f"poses {split}", disable=not progress)
    last_save = time.monotonic()
    try:
        with StopRequests() as stop:
            for (i, js), solved in zip(tasks, _run_tasks(open_reader, reader, source, pose_config, tasks, workers)):
                rows.update({(i, j): row for j, row in zip(js, solved)})
                bar.update(len(js))
                if stop.requested:
                    saved = f"the {len(rows)} of {len(pairs)} pairs done are saved in {out}: rerun the same " \
                            "command to compute the rest" if out is not None else "nothing saved (no output file)"
                    if out is not None:
                        table_of_rows().save(out)
                    raise Interrupted(stop.signum, f"pose stage stopped; {saved}")
                if out is not None and time.monotonic() - last_save > SAVE_EVERY_S:
                    table_of_rows().save(out)
                    last_save = time.monotonic()
    finally:
        bar.close()
    table = table_of_rows()
    if out is not None:
        table.save(out)
    return table


def _run_tasks(open_reader: Callable, reader, source: str, pose_config: PoseConfig, tasks: list, workers: int):
    """Yields each task's rows, in task order; in this process when workers == 1 or there is little to do."""
    if workers <= 1 or len(tasks) < MIN_FRAMES_PER_WORKER * workers:
        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)  # same code path as a worker, so the table does not depend on `workers`
        try:
            solver = PairSolver(reader, source, pose_config)
            for task in tasks:
                yield solver.solve(*task)
        finally:
            cv2.setNumThreads(threads)
        return
    chunk = max(1, min(MAX_CHUNK, len(tasks) // (2 * workers)))
    # spawn, not fork: the parent may hold OpenCV or JAX threads, which a forked child would inherit broken.
    with multiprocessing.get_context("spawn").Pool(workers, initializer=_init_worker,
                                                   initargs=(open_reader, source, pose_config)) as pool:
        yield from pool.imap(_solve_in_worker, tasks, chunksize=chunk)


def run_pose_command(config: Config, data: str, split: str, out: str | None, workers: int | None,
                     source: str | None, summary_only: bool) -> int:
    """`jaxdc poses`: compute (or resume, or summarise) the pose table of a split; returns the exit code."""
    from jaxdc.config import ConfigError

    out = out or os.path.join(data, f"poses_{split}.npz")
    if summary_only:
        print(PoseTable.load(out).format_summary())
        return 0
    source = source or config.poses.source
    if source not in SOURCES:
        raise ConfigError(f"poses.source={source!r}: expected one of {SOURCES}")
    try:
        estimate.validate_pose_config(config.poses)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    kind = config.data.dataset
    if kind not in readers.DATASET_KINDS:
        raise ConfigError(f"data.dataset={kind!r}: expected one of {readers.DATASET_KINDS}")
    offsets = tuple(config.data.adjacent_offsets)
    sparse = {"num_sparse": config.data.num_sparse, "seed": config.seed} if kind == "nyu" else None
    settings = pose_settings(source, kind, offsets, config.poses, sparse)
    variant = config.data.sparse_variant if kind != "nyu" else ""
    open_reader = functools.partial(open_dataset, kind, data, split, offsets, variant, config.data.num_sparse,
                                    config.seed)
    table = build_pose_table(open_reader, data, split, settings, config.poses,
                             workers=workers or config.poses.workers, out=out, sparse_variant=variant)
    print(table.format_summary())
    print(f"pose table written to {out}")
    return 0
