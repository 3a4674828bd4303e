"""The pose table: relative poses T_ij of (frame, adjacent frame) pairs, as one versioned .npz file.

File format (version 2), a NumPy .npz archive readable with `np.load(path, allow_pickle=False)`:

    header          0-d unicode string: JSON object (below)
    frame_keys      (P,) unicode   key of frame i, as the dataset reader names it ("<seq>/<ts>" for VOID)
    adjacent_keys   (P,) unicode   key of frame j
    T               (P,4,4) float64  T_ij, camera i -> camera j, metres; identity where valid is False
    valid           (P,) bool
    status          (P,) unicode   "ok" or why the pair failed (estimate.STATUSES)
    qc_<name>       (P,) float64   one array per QC field listed in the header (NaN = not reached)

Header: {"format": "jaxdc-pose-table", "version": 2, "dataset": {"name", "split", "num_frames",
"fingerprint", "sparse_variant", "content"}, "settings": {...what produced the poses: source, adjacent
offsets, PoseConfig...}, "qc_fields": [...], "created": ISO time, "software": {"jaxdc", "opencv", "numpy"}}.
The dataset `fingerprint` is the first 16 hex digits of the SHA-256 of the split's frame keys joined by
newlines; `content` is the same over every frame's source files (the reader's `source_files`: image,
sparse depth, validity map; NYU's .h5), each as its size and SHA-256. So a table made for another
dataset, split or frame list, or for files that have changed since (a re-render into the same folder),
is refused, not silently joined. Version 1 tables (no content digest) are refused: recompute them.

Loading also checks T (`check_poses`): finite everywhere (the training pipeline uses the identity for
an invalid pair, whatever is stored), and for every valid pair a proper rigid transform (orthonormal R
with det +1, last row 0 0 0 1) inside the translation and rotation limits of the PoseConfig it was
made with (the defaults for dataset poses).
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import os
import zipfile
import zlib
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from jaxdc.errors import InputDataError

FORMAT_NAME = "jaxdc-pose-table"
FORMAT_VERSION = 2
# |R^T R - I| and |det R - 1| allowed in a valid T. Dataset poses written with ~6 significant digits are
# orthonormal to ~1e-4 (jaxdc.data.io.check_pose), and T_ij composes two of them; a scaled or sheared
# matrix is far outside.
ROTATION_TOLERANCE = 1e-3
HASH_THREADS = 8  # files hashed at once (hashlib releases the GIL; reading is the cost)


class PoseTableMismatch(InputDataError):
    """A pose table of another format version, dataset or settings than the one asked for."""


class MissingPoseError(InputDataError, KeyError):
    """A (frame, adjacent frame) pair the table does not hold; also a KeyError for mapping-style callers."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return f"{self.source}: {self.problem}"


def _file_sha256(path: str) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def content_fingerprint(files_per_frame: Sequence[Sequence[str]]) -> str:
    """First 16 hex digits of a SHA-256 over every frame's files, in order, each as (size, SHA-256)."""
    paths = [path for files in files_per_frame for path in files]
    with ThreadPoolExecutor(HASH_THREADS) as pool:
        hashes = dict(zip(paths, pool.map(_file_sha256, paths)))
    digest = hashlib.sha256()
    for k, files in enumerate(files_per_frame):
        digest.update(f"frame {k}\n".encode())
        for path in files:
            digest.update(f"{os.path.getsize(path)} {hashes[path]}\n".encode())
    return digest.hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class DatasetId:
    """Which frames a table was made for: root folder name, split, frame count, fingerprint of the frame keys,
    the sparse-depth variant read (`data.sparse_variant`; "" = the plain lists), since the poses depend on
    the sparse depth and one synthetic root holds several variants, and the digest of the frames' files."""

    name: str
    split: str
    num_frames: int
    fingerprint: str
    sparse_variant: str = ""
    content: str = ""

    @classmethod
    def of(cls, root: str | os.PathLike, split: str, frame_keys: Sequence[str], sparse_variant: str = "",
           content: str = "") -> DatasetId:
        digest = hashlib.sha256("\n".join(frame_keys).encode("utf-8")).hexdigest()[:16]
        name = os.path.basename(os.path.normpath(os.path.abspath(os.fspath(root))))
        return cls(name=name, split=split, num_frames=len(frame_keys), fingerprint=digest,
                   sparse_variant=sparse_variant, content=content)

    @classmethod
    def of_reader(cls, reader, split: str, sparse_variant: str = "") -> DatasetId:
        """The id of a dataset reader's frames (len, frame_key, source_files, root), content digest included."""
        frames = range(len(reader))
        return cls.of(reader.root, split, [reader.frame_key(i) for i in frames], sparse_variant,
                      content_fingerprint([reader.source_files(i) for i in frames]))

    def differences(self, other: DatasetId) -> list[str]:
        """Human-readable 'field: mine vs other' lines for the fields that differ."""
        return [f"{f.name} {getattr(self, f.name)!r} vs {getattr(other, f.name)!r}"
                for f in dataclasses.fields(self) if getattr(self, f.name) != getattr(other, f.name)]


def _software() -> dict:
    import cv2

    from jaxdc import __version__ as jaxdc_version
    return {"jaxdc": jaxdc_version, "opencv": cv2.__version__, "numpy": np.__version__}


class PoseTable:
    """P rows of (frame key, adjacent key, T_ij (4,4) float64, valid, status, QC floats); immutable once built."""

    def __init__(self, dataset: DatasetId, settings: Mapping, frame_keys: Sequence[str],
                 adjacent_keys: Sequence[str], T: np.ndarray, valid: np.ndarray, status: Sequence[str],
                 qc: Mapping[str, np.ndarray], path: str | None = None, created: str | None = None,
                 software: Mapping | None = None):
        self.dataset = dataset
        self.settings = dict(settings)
        self.frame_keys = np.asarray(frame_keys, dtype=str).reshape(-1)
        self.adjacent_keys = np.asarray(adjacent_keys, dtype=str).reshape(-1)
        self.T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
        self.valid = np.asarray(valid, dtype=bool).reshape(-1)
        self.status = np.asarray(status, dtype=str).reshape(-1)
        self.qc = {name: np.asarray(values, dtype=np.float64).reshape(-1) for name, values in qc.items()}
        self.path = path
        self.created = created
        self.software = dict(software) if software is not None else None
        where = path or "pose table"
        count = len(self.frame_keys)
        for name, array in [("adjacent_keys", self.adjacent_keys), ("T", self.T), ("valid", self.valid),
                            ("status", self.status)] + [(f"qc_{n}", a) for n, a in self.qc.items()]:
            if len(array) != count:
                raise InputDataError(where, f"{name} has {len(array)} rows, frame_keys has {count}")
        self._index = {pair: row for row, pair in enumerate(zip(self.frame_keys.tolist(), self.adjacent_keys.tolist()))}
        if len(self._index) != count:
            raise InputDataError(where, "duplicate (frame, adjacent) pairs")

    @classmethod
    def from_rows(cls, dataset: DatasetId, settings: Mapping, qc_fields: Sequence[str],
                  rows: Iterable[tuple[str, str, np.ndarray, bool, Mapping]]) -> PoseTable:
        """A table from (frame key, adjacent key, T_ij, valid, qc dict with the qc_fields and "status") rows."""
        rows = list(rows)
        return cls(dataset, settings,
                   frame_keys=[r[0] for r in rows], adjacent_keys=[r[1] for r in rows],
                   T=np.array([r[2] for r in rows], dtype=np.float64).reshape(-1, 4, 4),
                   valid=[bool(r[3]) for r in rows], status=[str(r[4]["status"]) for r in rows],
                   qc={name: [float(r[4][name]) for r in rows] for name in qc_fields})

    def __len__(self) -> int:
        return len(self.frame_keys)

    def __contains__(self, pair: tuple[str, str]) -> bool:
        return tuple(pair) in self._index

    def row(self, frame_key: str, adjacent_key: str) -> tuple[str, str, np.ndarray, bool, dict]:
        """The stored row of a pair, in `from_rows` form (so tables can be merged row by row)."""
        r = self._row_index(frame_key, adjacent_key)
        qc = {name: float(values[r]) for name, values in self.qc.items()}
        qc["status"] = str(self.status[r])
        return str(self.frame_keys[r]), str(self.adjacent_keys[r]), self.T[r].copy(), bool(self.valid[r]), qc

    def _row_index(self, frame_key: str, adjacent_key: str) -> int:
        try:
            return self._index[(frame_key, adjacent_key)]
        except KeyError:
            raise MissingPoseError(self.path or "pose table",
                                   f"no pose for frame {frame_key!r} -> adjacent {adjacent_key!r} "
                                   f"({len(self)} pairs of dataset {self.dataset.name!r}, split "
                                   f"{self.dataset.split!r}; recompute with `jaxdc poses`)") from None

    def lookup(self, frame_key: str, adjacent_key: str) -> tuple[np.ndarray, bool]:
        """(T_ij (4,4) float32, valid) of a pair; MissingPoseError (a KeyError) if the table lacks it."""
        r = self._row_index(frame_key, adjacent_key)
        return self.T[r].astype(np.float32), bool(self.valid[r])

    def header(self) -> dict:
        return {"format": FORMAT_NAME, "version": FORMAT_VERSION, "dataset": dataclasses.asdict(self.dataset),
                "settings": self.settings, "qc_fields": list(self.qc),
                "created": self.created or datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                "software": self.software or _software()}

    def save(self, path: str | os.PathLike) -> str:
        """Writes the table atomically (temporary file + rename, so an interrupted run leaves the old one)."""
        path = os.fspath(path)
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        tmp = path + ".tmp.npz"
        arrays = {"header": np.array(json.dumps(self.header(), sort_keys=True)),
                  "frame_keys": self.frame_keys, "adjacent_keys": self.adjacent_keys, "T": self.T,
                  "valid": self.valid, "status": self.status}
        arrays.update({f"qc_{name}": values for name, values in self.qc.items()})
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
        self.path = path
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, expect_dataset: DatasetId | None = None) -> PoseTable:
        """Reads a table; PoseTableMismatch if its format version or (when given) its dataset differs."""
        path = os.fspath(path)
        if os.path.isdir(path):
            raise InputDataError(path, "is a folder, not a pose table file")
        if not os.path.isfile(path):
            raise InputDataError(path, "no such pose table (make one with `jaxdc poses`)")
        if not zipfile.is_zipfile(path):
            raise InputDataError(path, "not a pose table: not a NumPy .npz archive (no zip structure; truncated, "
                                       "or another kind of file)")
        try:
            with np.load(path, allow_pickle=False) as archive:
                if "header" not in archive.files:
                    raise InputDataError(path, f"not a jaxdc pose table (a .npz of {sorted(archive.files)[:5]}, "
                                               "without a header)")
                arrays = {name: archive[name] for name in archive.files}
            header = json.loads(str(arrays["header"]))
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as e:
            raise InputDataError(path, f"damaged pose table, cannot read it ({type(e).__name__}: {e}): recompute it "
                                       "with `jaxdc poses`") from None
        if not isinstance(header, dict):
            raise InputDataError(path, "not a jaxdc pose table (its header is not a JSON object)")
        if header.get("format") != FORMAT_NAME:
            raise InputDataError(path, f"not a jaxdc pose table (format {header.get('format')!r})")
        if header.get("version") != FORMAT_VERSION:
            raise PoseTableMismatch(path, f"pose table format version {header.get('version')!r}, this jaxdc reads "
                                          f"version {FORMAT_VERSION}: recompute it with `jaxdc poses`")
        try:
            dataset = DatasetId(**header["dataset"])
            table = cls(dataset, header["settings"], arrays["frame_keys"], arrays["adjacent_keys"], arrays["T"],
                        arrays["valid"], arrays["status"],
                        {name: arrays[f"qc_{name}"] for name in header["qc_fields"]},
                        path=path, created=header.get("created"), software=header.get("software"))
        except (KeyError, TypeError) as e:
            raise InputDataError(path, f"pose table lacks a field ({type(e).__name__}: {e})") from None
        check_poses(table)
        if expect_dataset is not None and dataset != expect_dataset:
            changed = "content" in [f.name for f in dataclasses.fields(dataset)
                                    if getattr(dataset, f.name) != getattr(expect_dataset, f.name)]
            raise PoseTableMismatch(path, ("pose table made for other files (the dataset changed since): "
                                           if changed else "pose table made for another dataset: ")
                                    + "; ".join(dataset.differences(expect_dataset))
                                    + " (table vs expected): recompute it with `jaxdc poses`")
        return table

    def summary(self) -> dict:
        """Success rate, failure reasons and QC distributions (quantiles over the valid pairs)."""
        counts = {str(s): int(n) for s, n in zip(*np.unique(self.status, return_counts=True))}
        qc = {}
        for name, values in self.qc.items():
            finite = values[self.valid & np.isfinite(values)]
            if len(finite):
                p10, p50, p90 = np.percentile(finite, [10, 50, 90])
                qc[name] = {"p10": float(p10), "median": float(p50), "p90": float(p90), "max": float(finite.max())}
        return {"pairs": len(self), "valid": int(self.valid.sum()),
                "success_rate": float(self.valid.mean()) if len(self) else float("nan"),
                "status_counts": counts, "qc_of_valid_pairs": qc}

    def format_summary(self) -> str:
        """The summary as text: one line per failure reason and per QC field."""
        s = self.summary()
        lines = [f"pose table {self.path or ''}: dataset {self.dataset.name!r} split {self.dataset.split!r}, "
                 f"source {self.settings.get('source')!r}",
                 f"pairs {s['pairs']}, valid {s['valid']} ({100 * s['success_rate']:.1f} %)"]
        lines += [f"  {status:<24} {count}" for status, count in sorted(s["status_counts"].items())]
        lines.append(f"  {'QC of valid pairs':<30} {'p10':>10} {'median':>10} {'p90':>10} {'max':>10}")
        lines += [f"  {name:<30} {v['p10']:>10.4g} {v['median']:>10.4g} {v['p90']:>10.4g} {v['max']:>10.4g}"
                  for name, v in s["qc_of_valid_pairs"].items()]
        return "\n".join(lines)


def pose_limits(settings: Mapping) -> tuple[float, float]:
    """(max translation m, max rotation deg) a valid pair of a table made with `settings` lies within."""
    from jaxdc.poses.config import PoseConfig

    limits = settings.get("pose_config") or {}
    default = PoseConfig()
    return (float(limits.get("max_translation_m", default.max_translation_m)),
            float(limits.get("max_rotation_deg", default.max_rotation_deg)))


def check_poses(table: PoseTable) -> None:
    """InputDataError naming the first bad pair unless every T is usable (module docstring)."""
    where = table.path or "pose table"
    max_translation, max_rotation = pose_limits(table.settings)

    def refuse(rows: np.ndarray, problem) -> None:
        """Raises for the first of `rows`; problem: text, or a function of the row giving it."""
        if len(rows):
            r = int(rows[0])
            text = problem(r) if callable(problem) else problem
            pair = f"{str(table.frame_keys[r])!r} -> {str(table.adjacent_keys[r])!r}"
            raise InputDataError(where, f"pair {pair} (row {r}, {len(rows)} such rows) {text}: recompute the table "
                                        "with `jaxdc poses`")

    T = table.T
    refuse(np.flatnonzero(~np.isfinite(T).all(axis=(1, 2))), "has a non-finite T")
    R, t = T[:, :3, :3], T[:, :3, 3]
    orthonormal = np.abs(np.einsum("pji,pjk->pik", R, R) - np.eye(3)).max(axis=(1, 2)) <= ROTATION_TOLERANCE
    proper = orthonormal & (np.abs(np.linalg.det(R) - 1.0) <= ROTATION_TOLERANCE)
    rigid = proper & (np.abs(T[:, 3] - (0, 0, 0, 1)) <= 1e-9).all(axis=1)
    refuse(np.flatnonzero(table.valid & ~rigid),
           "has a T that is not a rigid transform (R orthonormal with det +1, last row 0 0 0 1)")
    translation = np.linalg.norm(t, axis=1)
    refuse(np.flatnonzero(table.valid & (translation > max_translation)),
           lambda r: f"moves {translation[r]:.4g} m, beyond the table's limit of {max_translation:g} m")
    angle = np.degrees(np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)))
    refuse(np.flatnonzero(table.valid & (angle > max_rotation)),
           lambda r: f"turns {angle[r]:.4g} deg, beyond the table's limit of {max_rotation:g} deg")
