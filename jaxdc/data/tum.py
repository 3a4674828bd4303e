"""Reader (and writer) for RGB-D sequences in the TUM RGB-D benchmark format.

Layout of one sequence folder (as the benchmark ships it, plus an optional K.txt):

    <seq>/rgb.txt            "timestamp filename" per line, '#' comments (filename relative to <seq>)
    <seq>/depth.txt          the same for the depth images
    <seq>/groundtruth.txt    optional: "timestamp tx ty tz qx qy qz qw", camera-to-world, metres
    <seq>/rgb/*.png          8-bit colour
    <seq>/depth/*.png        16-bit, metres = value / 5000 (`depth_scale`), 0 = no value
    <seq>/K.txt              optional 3x3 intrinsics; without it the camera is taken from the folder name
                             ("freiburg1/2/3" in it: the benchmark's published colour-camera intrinsics)

A dataset root is either one such folder, or a folder of them; when `<root>/<split>/` exists, the
sequences of that split are the ones under it, otherwise every split reads all sequences of the root (a
user's own unlabelled sequence for fine-tuning has no split). Validation (`val_scenes` = V > 0): split
"val" is the last V sequences (by folder name) of the train sequences, which "train" then leaves out.

Association (the benchmark's own rule): each colour frame takes the depth frame nearest in time, kept
only if within `max_time_difference` seconds (0.02 s) and not already taken by a nearer colour frame;
its pose is the ground-truth sample nearest in time within the same limit, else the frame has no pose.

The depth is dense: it is the ground truth `gt`, and the sparse input is `num_sparse` pixels drawn
uniformly from it, per image from `np.random.default_rng((seed, i))` unless the caller passes a
Generator (as for NYU). Frames are served at their stored size; K is the stored one.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import cv2
import numpy as np

from jaxdc.data import io
from jaxdc.data.sparse import sample_uniform
from jaxdc.data.void import SequenceFrames, adjacent_table, split_source, validation_sequences
from jaxdc.errors import InputDataError

TUM_DEPTH_SCALE = 5000.0  # 16-bit depth value = metres * 5000
MAX_TIME_DIFFERENCE = 0.02  # seconds between associated colour, depth and pose samples
# The benchmark's published colour-camera intrinsics (fx, fy, cx, cy) of its three Kinect-type sensors.
TUM_CAMERAS = {"freiburg1": (517.3, 516.5, 318.6, 255.3), "freiburg2": (520.9, 521.0, 325.1, 249.7),
               "freiburg3": (535.4, 539.2, 320.1, 247.6)}
LIST_FILES = ("rgb.txt", "depth.txt")
GROUNDTRUTH_FILE = "groundtruth.txt"


def read_timestamps(path: str, fields: int) -> list[tuple[float, list[str]]]:
    """Lines of a TUM text file as (timestamp, the other fields); '#' lines and blank lines skipped.

    `fields` counts the fields after the timestamp. Raises InputDataError naming the file and line for a
    line of another length, a timestamp that is not a number, or timestamps out of order.
    """
    if not os.path.isfile(path):
        raise InputDataError(path, "file not found")
    rows, last = [], -np.inf
    with open(path) as f:
        for number, line in enumerate(f, start=1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.split()
            if len(parts) != fields + 1:
                raise InputDataError(path, f"line {number}: expected {fields + 1} fields, got {len(parts)}")
            try:
                stamp = float(parts[0])
            except ValueError:
                raise InputDataError(path, f"line {number}: timestamp {parts[0]!r} is not a number") from None
            if not np.isfinite(stamp) or stamp < last:
                raise InputDataError(path, f"line {number}: timestamp {parts[0]} is not finite and increasing")
            last = stamp
            rows.append((stamp, parts[1:]))
    if not rows:
        raise InputDataError(path, "no entries")
    return rows


def associate(first: Sequence[float], second: Sequence[float], max_difference: float) -> list[tuple[int, int]]:
    """Index pairs (i, j) matching first[i] to second[j], nearest in time first, each index used once."""
    second = np.asarray(second, np.float64)
    candidates = []
    for i, stamp in enumerate(first):
        gaps = np.abs(second - stamp)
        for j in np.flatnonzero(gaps <= max_difference):
            candidates.append((gaps[j], i, int(j)))
    pairs, used_i, used_j = [], set(), set()
    for _, i, j in sorted(candidates):
        if i not in used_i and j not in used_j:
            pairs.append((i, j))
            used_i.add(i)
            used_j.add(j)
    return sorted(pairs)


def quaternion_pose(values: Sequence[str], source: str) -> np.ndarray:
    """"tx ty tz qx qy qz qw" -> (4,4) float64 camera-to-world; the quaternion is normalised."""
    try:
        t = np.array(values[:3], np.float64)
        x, y, z, w = np.array(values[3:], np.float64)
    except ValueError:
        raise InputDataError(source, f"pose {' '.join(values)!r} is not numbers") from None
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    if not (np.isfinite(norm) and norm > 1e-6 and np.all(np.isfinite(t))):
        raise InputDataError(source, f"pose {' '.join(values)!r} has a non-finite value or a zero quaternion")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    T[:3, 3] = t
    return T


def sequence_intrinsics(folder: str) -> np.ndarray:
    """K of a sequence: its K.txt, else the benchmark camera its name contains; (3,3) float32."""
    path = os.path.join(folder, "K.txt")
    if os.path.isfile(path):
        return io.read_intrinsics(path).astype(np.float32)
    for camera, (fx, fy, cx, cy) in TUM_CAMERAS.items():
        if camera in os.path.basename(os.path.normpath(folder)):
            return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float32)
    raise InputDataError(folder, "no K.txt, and the folder name names no known camera "
                                 f"({', '.join(TUM_CAMERAS)}): write the 3x3 intrinsics to K.txt")


def find_sequences(root: str, split: str) -> list[str]:
    """Sequence folders of a split: under <root>/<split>/ when it exists, else the root itself or its children."""
    base = os.path.join(root, split) if os.path.isdir(os.path.join(root, split)) else root
    if os.path.isfile(os.path.join(base, LIST_FILES[0])):
        return [base]
    found = sorted(os.path.join(base, d) for d in os.listdir(base)
                   if os.path.isfile(os.path.join(base, d, LIST_FILES[0])))
    if not found:
        raise InputDataError(base, "no TUM sequence found (a folder with rgb.txt and depth.txt, or folders of them)")
    return found


class TumDataset(SequenceFrames):
    """One split of TUM-format sequences (module docstring: layout, association, sparse draws).

    `load(i)` returns rgb (H,W,3) float32 in [0,1], sparse (H,W,1) float32 metres with num_sparse points,
    validity (H,W,1) = sparse > 0, gt (H,W,1) float32 metres (the dense depth), K (3,3) float32 and
    cam_to_world (4,4) float64, or None where the sequence has no ground-truth pose at that time.
    """

    def __init__(self, root: str | os.PathLike, split: str, num_sparse: int = 500, seed: int = 0,
                 adjacent_offsets: Sequence[int] = (-1, 1), depth_scale: float = TUM_DEPTH_SCALE,
                 max_time_difference: float = MAX_TIME_DIFFERENCE, val_scenes: int = 0):
        self.root = os.path.abspath(os.fspath(root))
        self.split = split
        self.num_sparse = int(num_sparse)
        self.seed = int(seed)
        self.adjacent_offsets = tuple(int(o) for o in adjacent_offsets)
        self.depth_scale = float(depth_scale)
        if not os.path.isdir(self.root):
            raise InputDataError(self.root, "dataset root not found")
        self._rgb, self._depth, self._poses, self._K, self._keys = [], [], [], [], []
        sequence_of = []
        source = split_source(split, val_scenes, self.root)
        folders = find_sequences(self.root, source)
        if source == "train" and (split == "val" or val_scenes > 0):
            held = validation_sequences([os.path.basename(f) for f in folders], val_scenes, self.root)
            folders = [f for f in folders if (os.path.basename(f) in held) == (split == "val")]
        for folder in folders:
            name = os.path.basename(os.path.normpath(folder))
            rgb = read_timestamps(os.path.join(folder, "rgb.txt"), 1)
            depth = read_timestamps(os.path.join(folder, "depth.txt"), 1)
            pairs = associate([s for s, _ in rgb], [s for s, _ in depth], max_time_difference)
            if not pairs:
                raise InputDataError(os.path.join(folder, "depth.txt"), "no depth frame within "
                                     f"{max_time_difference} s of any colour frame of rgb.txt")
            truth_path = os.path.join(folder, GROUNDTRUTH_FILE)
            truth = read_timestamps(truth_path, 7) if os.path.isfile(truth_path) else []
            pose_of = dict(associate([rgb[i][0] for i, _ in pairs], [s for s, _ in truth], max_time_difference))
            K = sequence_intrinsics(folder)
            for n, (i, j) in enumerate(pairs):
                self._rgb.append(os.path.join(folder, rgb[i][1][0]))
                self._depth.append(os.path.join(folder, depth[j][1][0]))
                self._poses.append(quaternion_pose(truth[pose_of[n]][1], truth_path) if n in pose_of else None)
                self._K.append(K)
                self._keys.append(f"{name}/{rgb[i][0]:.6f}")
                sequence_of.append(name)
        self._adjacent = adjacent_table(sequence_of, self.adjacent_offsets, self.root)

    def image_path(self, i: int) -> str:
        """Path of frame i's colour image (what error messages about frame i name)."""
        return self._rgb[i]

    def source_files(self, i: int) -> tuple[str, ...]:
        """The files a pose of frame i is computed from: its image and the depth its sparse points come from."""
        return (self._rgb[i], self._depth[i])

    def intrinsics(self, i: int) -> np.ndarray:
        """K of frame i: (3,3) float32."""
        return self._K[i].copy()

    def load_rgb(self, i: int) -> np.ndarray:
        """Frame i's image only: (H,W,3) float32 in [0,1]."""
        return io.read_rgb(self._rgb[i])

    def load(self, i: int, rng: np.random.Generator | None = None) -> dict:
        """Frame i as numpy arrays (class docstring); sparse draws from `rng` or the per-image seed."""
        rgb = io.read_rgb(self._rgb[i])
        gt = io.check_depth(io.read_depth(self._depth[i], self.depth_scale), self._depth[i], rgb.shape[:2])
        if rng is None:
            rng = np.random.default_rng((self.seed, i))
        sparse = sample_uniform(gt, self.num_sparse, rng, source=self._depth[i])
        return {"rgb": rgb, "sparse": sparse[..., None], "validity": (sparse > 0).astype(np.float32)[..., None],
                "gt": gt[..., None], "K": self.intrinsics(i), "cam_to_world": self._poses[i]}


def rotation_quaternion(R: np.ndarray) -> np.ndarray:
    """(3,3) rotation -> (qx, qy, qz, qw) with qw >= 0 (the inverse of `quaternion_pose`'s rotation)."""
    w = np.sqrt(max(0.0, 1.0 + np.trace(R))) / 2.0
    if w > 1e-3:
        q = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (4.0 * w)
        return np.append(q, w)
    axis = int(np.argmax(np.diag(R)))  # a rotation by about 180 degrees: start from the largest diagonal
    a, b = (axis + 1) % 3, (axis + 2) % 3
    q = np.zeros(4)
    q[axis] = np.sqrt(max(0.0, 1.0 + R[axis, axis] - R[a, a] - R[b, b])) / 2.0
    q[a] = (R[a, axis] + R[axis, a]) / (4.0 * q[axis])
    q[b] = (R[b, axis] + R[axis, b]) / (4.0 * q[axis])
    q[3] = (R[b, a] - R[a, b]) / (4.0 * q[axis])
    return q if q[3] >= 0 else -q


def write_sequence(folder: str | os.PathLike, rgb: Sequence[np.ndarray], depth: Sequence[np.ndarray],
                   cam_to_world: Sequence[np.ndarray] | None, K: np.ndarray, frame_seconds: float = 1 / 30,
                   depth_offset_seconds: float = 0.005) -> None:
    """Writes frames as one TUM-format sequence (module docstring), with K.txt.

    rgb: per frame (H,W,3) float in [0,1]; depth: per frame (H,W) metres (0 = none); cam_to_world: per
    frame (4,4) or None for no groundtruth.txt. Depth timestamps lag the colour ones by
    `depth_offset_seconds`, as a real sensor's do, so that the association is exercised.
    """
    folder = os.fspath(folder)
    for sub in ("rgb", "depth"):
        os.makedirs(os.path.join(folder, sub), exist_ok=True)
    lines = {"rgb": ["# colour images"], "depth": ["# depth images"], "truth": ["# timestamp tx ty tz qx qy qz qw"]}
    for n, (image, metres) in enumerate(zip(rgb, depth)):
        stamp = 1000.0 + n * frame_seconds
        name = f"{stamp:.6f}.png"
        colour = np.clip(np.round(np.asarray(image) * 255.0), 0, 255).astype(np.uint8)
        cv2.imwrite(os.path.join(folder, "rgb", name), cv2.cvtColor(colour, cv2.COLOR_RGB2BGR))
        stored = np.clip(np.round(np.asarray(metres) * TUM_DEPTH_SCALE), 0, 65535).astype(np.uint16)
        depth_name = f"{stamp + depth_offset_seconds:.6f}.png"
        cv2.imwrite(os.path.join(folder, "depth", depth_name), stored)
        lines["rgb"].append(f"{stamp:.6f} rgb/{name}")
        lines["depth"].append(f"{stamp + depth_offset_seconds:.6f} depth/{depth_name}")
        if cam_to_world is not None:
            T = np.asarray(cam_to_world[n], np.float64)
            values = list(T[:3, 3]) + list(rotation_quaternion(T[:3, :3]))
            lines["truth"].append(f"{stamp:.6f} " + " ".join(f"{v:.9f}" for v in values))
    files = {"rgb": "rgb.txt", "depth": "depth.txt"}
    if cam_to_world is not None:
        files["truth"] = GROUNDTRUTH_FILE
    for key, name in files.items():
        with open(os.path.join(folder, name), "w") as f:
            f.write("\n".join(lines[key]) + "\n")
    np.savetxt(os.path.join(folder, "K.txt"), np.asarray(K, np.float64))
