"""Reader for the VOID release layout (and the synthetic data written in the same layout).

Layout of one density root (e.g. `void_release/void_500`, or a `jaxdc synth` output folder; the names
are `jaxdc.data.void_layout`'s):

    <root>/data/<seq>/{image,sparse_depth,validity_map,ground_truth}/<ts>.png
    <root>/data/<seq>/absolute_pose/<ts>.txt      camera-to-world (optional)
    <root>/data/<seq>/K.txt
    <root>/<split>_{image,sparse_depth,validity_map,ground_truth,intrinsics}.txt   (+ <split>_absolute_pose.txt)

The list files are parallel (line k of each names frame k). Their entries may be relative to the
root (`data/<seq>/image/<ts>.png`, as `jaxdc synth` writes) or to the root's parent, as in the real
release (`void_500/data/<seq>/image/<ts>.png` relative to `void_release/`); absolute paths work too.
Which base applies is decided per list file from its first entry. `image`, `sparse_depth` and
`intrinsics` lists are required; without a `validity_map` list the validity is `sparse > 0`; without
a `ground_truth` list `gt` is all zeros; poses come from `<split>_absolute_pose.txt`, else from
`<seq>/absolute_pose/<ts>.txt` where that folder exists, else `cam_to_world` is None.

Sparse variants (synthetic data, see `jaxdc.data.synth`): `sparse_variant="uniform_200"` reads the
lists `<split>_sparse_depth_uniform_200.txt` and `<split>_validity_map_uniform_200.txt`; None reads the
plain `<split>_sparse_depth.txt` / `<split>_validity_map.txt`.

Validation split (`val_scenes` = V > 0): the last V sequences of the train list (in order of first appearance)
form split "val", read from the train list files; split "train" then leaves them out. Whole sequences are
held out, so no validation frame is an adjacent frame of a training one. Split "test" is unaffected.

Adjacency: frames of one sequence (same `<seq>` folder) in list order; frame j = i + offset, clipped
to the sequence. Where clipping would give the frame itself (the first frame with a negative offset,
the last with a positive one) the opposite offset is used instead, so an adjacent frame always differs
from the frame and gives parallax. A sequence with fewer than max|offset| + 1 frames is an error.
"""

from __future__ import annotations

import collections
import os
from collections.abc import Sequence

import numpy as np

from jaxdc.data import io
from jaxdc.data import void_layout as layout
from jaxdc.errors import InputDataError


def adjacent_table(sequence_of: Sequence[str], offsets: Sequence[int], source: str) -> np.ndarray:
    """Adjacent-frame indices (N, J) int64 for frames grouped by sequence name, in the given order.

    `sequence_of[i]` names frame i's sequence; positions within a sequence follow list order. The rule
    (clip, and use the opposite offset where clipping returns the frame itself) is the module's.
    Raises InputDataError naming the sequence if it has fewer than max|offset| + 1 frames.
    """
    offsets = tuple(int(o) for o in offsets)
    if any(o == 0 for o in offsets):
        raise ValueError(f"adjacent offsets must be nonzero, got {offsets}")
    members: dict[str, list[int]] = {}
    for index, name in enumerate(sequence_of):
        members.setdefault(name, []).append(index)
    table = np.zeros((len(sequence_of), len(offsets)), np.int64)
    reach = max((abs(o) for o in offsets), default=0)
    for name, frames in members.items():
        count = len(frames)
        if count <= reach:
            raise InputDataError(source, f"sequence {name!r} has {count} frames, too short for the adjacency "
                                         f"offset {reach} (needs at least {reach + 1})")
        for position, index in enumerate(frames):
            for k, offset in enumerate(offsets):
                other = min(max(position + offset, 0), count - 1)
                if other == position:
                    other = min(max(position - offset, 0), count - 1)
                table[index, k] = frames[other]
    return table


def validation_sequences(sequences: Sequence[str], val_scenes: int, source: str) -> set[str]:
    """The held-out sequences of a train list: the last `val_scenes` distinct names of `sequences` (in order of
    first appearance). Raises InputDataError naming `source` unless 0 < val_scenes < number of sequences."""
    names = list(dict.fromkeys(sequences))
    if not 0 < val_scenes < len(names):
        raise InputDataError(source, f"cannot hold out data.val_scenes={val_scenes} of its {len(names)} sequences "
                                     "for validation (needs 1 .. sequences - 1; train keeps the rest)")
    return set(names[-val_scenes:])


def split_source(split: str, val_scenes: int, source: str) -> str:
    """The split whose files hold `split`: "val" is held out of "train" (InputDataError when val_scenes is 0)."""
    if split != "val":
        return split
    if val_scenes < 1:
        raise InputDataError(source, "no validation split: set data.val_scenes (sequences held out of train)")
    return "train"


class SequenceFrames:
    """The reader interface VoidDataset and NyuDataset share: frames named by key, in sequences, with adjacency.

    A subclass sets `_keys` (N frame keys, "<sequence>/<frame>") and `_adjacent` ((N, J) int64 from
    `adjacent_table`, J = len(adjacent_offsets)).
    """

    _keys: list[str]
    _adjacent: np.ndarray

    def __len__(self) -> int:
        return len(self._keys)

    def frame_key(self, i: int) -> str:
        """The name of frame i in pose tables: "<seq>/<ts>" (VOID) or "<scene>/<NNNNN>" (NYU)."""
        return self._keys[i]

    def adjacent_index(self, i: int) -> tuple[int, ...]:
        """Indices of frame i's adjacent frames, one per offset (clipped to its sequence: `adjacent_table`)."""
        return tuple(int(j) for j in self._adjacent[i])


class VoidDataset(SequenceFrames):
    """One split of a VOID-layout density root. See the module docstring for layout and adjacency.

    `load(i)` returns numpy arrays: rgb (H,W,3) float32 in [0,1], sparse (H,W,1) float32 metres
    (0 where the validity map is 0), validity (H,W,1) float32 {0,1}, gt (H,W,1) float32 metres
    (zeros without a ground-truth list), K (3,3) float32, cam_to_world (4,4) float64 or None.
    """

    def __init__(self, root: str | os.PathLike, split: str, adjacent_offsets: Sequence[int] = (-10, 10),
                 sparse_variant: str | None = None, val_scenes: int = 0):
        self.root = os.path.abspath(os.fspath(root))
        self.split = split
        self.adjacent_offsets = tuple(int(o) for o in adjacent_offsets)
        self.sparse_variant = sparse_variant
        if not os.path.isdir(self.root):
            raise InputDataError(self.root, "dataset root not found")
        variant = sparse_variant or None
        self._list_split = split_source(split, val_scenes, self.root)
        self._list_files: dict[str, str] = {}  # role -> list file actually read
        self._images = self._read_list(layout.IMAGE, required=True)
        self._sparse = self._read_list(layout.SPARSE_DEPTH, required=True, variant=variant)
        self._intrinsics = self._read_list(layout.INTRINSICS, required=True)
        self._validity = self._read_list(layout.VALIDITY_MAP, required=False, variant=variant)
        self._gt = self._read_list(layout.GROUND_TRUTH, required=False)
        self._poses = self._read_list(layout.ABSOLUTE_POSE, required=False)
        self._check_parallel()
        image_list = self._list_files[layout.IMAGE]
        if self._list_split == "train" and (split == "val" or val_scenes > 0):
            self._hold_out(validation_sequences([os.path.basename(_sequence_dir(p)) for p in self._images],
                                                val_scenes, image_list), keep=split == "val")
        sequence_dirs = [_sequence_dir(p) for p in self._images]
        sequences = [os.path.basename(d) for d in sequence_dirs]
        self._keys = [f"{seq}/{_stem(p)}" for seq, p in zip(sequences, self._images)]
        duplicates = [k for k, n in collections.Counter(self._keys).items() if n > 1]
        if duplicates:
            raise InputDataError(image_list, f"frame {duplicates[0]!r} is listed more than once")
        if self._poses is None:
            has_poses = {d: os.path.isdir(os.path.join(d, layout.ABSOLUTE_POSE)) for d in set(sequence_dirs)}
            self._poses = [os.path.join(d, layout.ABSOLUTE_POSE, _stem(p) + ".txt") if has_poses[d] else None
                           for d, p in zip(sequence_dirs, self._images)]
        self._adjacent = adjacent_table(sequences, self.adjacent_offsets, image_list)
        self._K_cache: dict[str, np.ndarray] = {}

    # -- list files ---------------------------------------------------------------------------------------

    def _read_list(self, role: str, required: bool, variant: str | None = None) -> list[str] | None:
        """Entries of the list `<root>/<split>_<role>[_<variant>].txt` as paths (the train lists for split
        "val"), or None if the optional list is absent."""
        path = os.path.join(self.root, layout.list_file_name(self._list_split, role, variant))
        if not os.path.isfile(path):
            if required:
                raise InputDataError(path, "list file not found (expected the VOID layout: "
                                           "<root>/<split>_{image,sparse_depth,intrinsics,...}.txt)")
            return None
        with open(path) as f:
            entries = [line.strip() for line in f if line.strip()]
        if not entries:
            raise InputDataError(path, "list file is empty")
        # Real VOID lists are relative to the release folder (the root's parent), synthetic ones to the root.
        bases = (self.root, os.path.dirname(self.root))
        base = next((b for b in bases if os.path.exists(os.path.join(b, entries[0]))), None)
        if base is None:
            raise InputDataError(path, f"first entry {entries[0]!r} exists neither under {bases[0]} "
                                       f"nor under {bases[1]}")
        self._list_files[role] = path
        return [os.path.join(base, e) for e in entries]

    def _check_parallel(self) -> None:
        """Every list has one entry per image, naming the same timestamp (K.txt excepted)."""
        count = len(self._images)
        for role, paths in ((layout.SPARSE_DEPTH, self._sparse), (layout.INTRINSICS, self._intrinsics),
                            (layout.VALIDITY_MAP, self._validity), (layout.GROUND_TRUTH, self._gt),
                            (layout.ABSOLUTE_POSE, self._poses)):
            if paths is None:
                continue
            list_path = self._list_files[role]
            if len(paths) != count:
                raise InputDataError(list_path, f"has {len(paths)} entries but {self._list_files[layout.IMAGE]} "
                                                f"has {count}")
            if role == layout.INTRINSICS:
                continue
            for k, (image, other) in enumerate(zip(self._images, paths)):
                if _stem(image) != _stem(other):
                    raise InputDataError(list_path, f"line {k + 1} ({other}) does not match the image list "
                                                    f"({image}): the lists must be parallel")

    def _hold_out(self, held: set[str], keep: bool) -> None:
        """Keeps the list entries of the `held` sequences (keep=True, split "val") or of the others (train)."""
        chosen = [k for k, p in enumerate(self._images) if (os.path.basename(_sequence_dir(p)) in held) == keep]
        for name in ("_images", "_sparse", "_intrinsics", "_validity", "_gt", "_poses"):
            paths = getattr(self, name)
            if paths is not None:
                setattr(self, name, [paths[k] for k in chosen])

    # -- public API (and SequenceFrames': len, frame_key, adjacent_index) ---------------------------------

    def image_path(self, i: int) -> str:
        """Path of frame i's image file (what error messages about frame i name)."""
        return self._images[i]

    def source_files(self, i: int) -> tuple[str, ...]:
        """The files a pose of frame i is computed from: image, sparse depth and (if listed) validity map."""
        return (self._images[i], self._sparse[i]) + ((self._validity[i],) if self._validity is not None else ())

    def intrinsics(self, i: int) -> np.ndarray:
        """K of frame i: (3,3) float32 (read once per K.txt)."""
        path = self._intrinsics[i]
        if path not in self._K_cache:
            self._K_cache[path] = io.read_intrinsics(path).astype(np.float32)
        return self._K_cache[path].copy()

    def load_rgb(self, i: int) -> np.ndarray:
        """Frame i's image only: (H,W,3) float32 in [0,1] (what an adjacent frame needs)."""
        return io.read_rgb(self._images[i])

    def load(self, i: int, rng: np.random.Generator | None = None) -> dict:
        """Frame i as numpy arrays (class docstring). `rng` is unused: VOID fixes its sparse points."""
        del rng
        rgb = io.read_rgb(self._images[i])
        shape = rgb.shape[:2]
        sparse = io.read_depth(self._sparse[i])
        validity = io.read_validity(self._validity[i]) if self._validity is not None else None
        gt = io.read_depth(self._gt[i]) if self._gt is not None else None
        _check_sizes({path: array.shape[:2] for path, array in ((self._images[i], rgb), (self._sparse[i], sparse),
                      (self._validity[i] if validity is not None else None, validity),
                      (self._gt[i] if gt is not None else None, gt)) if array is not None})
        sparse = io.check_depth(sparse, self._sparse[i])
        if validity is not None:
            sparse = sparse * validity  # a depth value the validity map rejects is not a measurement
        else:
            validity = (sparse > 0).astype(np.float32)
        gt = io.check_depth(gt, self._gt[i]) if gt is not None else np.zeros(shape, np.float32)
        pose_path = self._poses[i]
        return {
            "rgb": rgb,
            "sparse": sparse[..., None],
            "validity": validity[..., None],
            "gt": gt[..., None],
            "K": self.intrinsics(i),
            "cam_to_world": None if pose_path is None else io.read_pose(pose_path),
        }


def _sequence_dir(image_path: str) -> str:
    """<root>/data/<seq> for <root>/data/<seq>/image/<ts>.png (else the image's folder)."""
    folder = os.path.dirname(image_path)
    return os.path.dirname(folder) if os.path.basename(folder) == layout.IMAGE else folder


def _stem(path: str) -> str:
    return os.path.splitext(os.path.basename(path))[0]


def _check_sizes(sizes: dict[str, tuple[int, int]]) -> None:
    """InputDataError unless a frame's files (path -> (H, W), the image first) share one size.

    The file whose size differs from all the others is blamed; with only an image and a sparse map, or
    no majority, the image is named together with the file that disagrees with it.
    """
    counts = collections.Counter(sizes.values())
    if len(counts) == 1:
        return
    (common, count), = counts.most_common(1)
    odd = [path for path, size in sizes.items() if size != common]
    if count > 1 and len(odd) == 1:
        others = ", ".join(os.path.basename(os.path.dirname(p)) for p in sizes if p != odd[0])
        raise InputDataError(odd[0], f"is {sizes[odd[0]][0]}x{sizes[odd[0]][1]} pixels, but the frame's other "
                                     f"files ({others}) are {common[0]}x{common[1]}")
    image, (height, width) = next(iter(sizes.items()))
    other = next(path for path, size in sizes.items() if size != (height, width))
    raise InputDataError(image, f"image is {height}x{width} pixels, but {other} is "
                                f"{sizes[other][0]}x{sizes[other][1]} (a frame's files must match)")
