"""Reading the files of the real datasets: 8-bit RGB images, 16-bit depth PNGs, K.txt, pose text files.

Every reader checks what it reads and raises `InputDataError(path, problem)` for a missing file, an
empty, truncated or undecodable image, a wrong dtype or shape, NaN or negative depth, or a matrix
that is not what it claims to be. Nothing here returns a sample that is silently wrong.

Formats (VOID, and the synthetic data written in the VOID layout):
- RGB: 8-bit PNG or JPEG, 3 channels; returned as float32 (H,W,3) RGB in [0,1].
- depth: 16-bit single-channel PNG, metres = value / 256, 0 = no value; returned as float32 (H,W) metres.
- validity map: 8- or 16-bit single-channel PNG, 0 = invalid and one nonzero level (VOID: 256) = valid;
  returned as float32 (H,W) in {0,1}.
- K.txt: 3x3 numbers (numpy text); a pinhole matrix [[fx,0,cx],[0,fy,cy],[0,0,1]], fx, fy > 0.
- pose: 4x4 or 3x4 numbers (numpy text), camera-to-world rigid transform; returned as (4,4) float64.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from jaxdc.errors import InputDataError

DEPTH_SCALE = 256.0  # 16-bit depth PNG value = metres * 256 (VOID / KITTI convention)

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_END = b"IEND\xaeB`\x82"  # the IEND chunk type and its CRC: the last 8 bytes of a complete PNG
_JPEG_START, _JPEG_END = b"\xff\xd8", b"\xff\xd9"


def read_bytes(path: str | os.PathLike) -> bytes:
    """The whole file; InputDataError if it is missing or empty."""
    if not os.path.isfile(path):
        raise InputDataError(path, "file not found")
    with open(path, "rb") as f:
        data = f.read()
    if not data:
        raise InputDataError(path, "empty file")
    return data


def _decode_image(path: str | os.PathLike) -> np.ndarray:
    """Decodes a PNG or JPEG at its stored bit depth and channel count (cv2 order: BGR)."""
    data = read_bytes(path)
    # A truncated PNG/JPEG may still decode to a partly grey image, so check the end markers first.
    if data.startswith(_PNG_SIGNATURE):
        if not data.endswith(_PNG_END):
            raise InputDataError(path, "truncated PNG (no IEND chunk at the end of the file)")
    elif data.startswith(_JPEG_START):
        if not data.rstrip(b"\x00").endswith(_JPEG_END):
            raise InputDataError(path, "truncated JPEG (no end-of-image marker)")
    else:
        raise InputDataError(path, "not a PNG or JPEG file (unknown signature)")
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputDataError(path, "corrupt image (OpenCV could not decode it)")
    return image


def read_rgb(path: str | os.PathLike) -> np.ndarray:
    """8-bit RGB PNG/JPEG -> (H,W,3) float32 RGB in [0,1]."""
    image = _decode_image(path)
    if image.dtype != np.uint8:
        raise InputDataError(path, f"expected an 8-bit RGB image, got dtype {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3:
        channels = 1 if image.ndim == 2 else image.shape[2]
        raise InputDataError(path, f"expected 3 colour channels, got {channels}")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0


def read_depth(path: str | os.PathLike, scale: float = DEPTH_SCALE) -> np.ndarray:
    """16-bit depth PNG -> (H,W) float32 metres (value / scale: 256 for VOID, 5000 for TUM; 0 = no value)."""
    image = _decode_image(path)
    if image.dtype != np.uint16:
        raise InputDataError(path, f"expected a 16-bit depth PNG, got dtype {image.dtype}")
    if image.ndim != 2:
        raise InputDataError(path, f"expected a single-channel depth PNG, got shape {image.shape}")
    return image.astype(np.float32) / np.float32(scale)


def read_validity(path: str | os.PathLike) -> np.ndarray:
    """Validity-map PNG (0 = invalid, one nonzero level = valid; VOID uses 256) -> (H,W) float32 in {0,1}."""
    image = _decode_image(path)
    if image.dtype not in (np.uint8, np.uint16) or image.ndim != 2:
        raise InputDataError(path, f"expected a single-channel 8/16-bit validity map, got {image.dtype} "
                                   f"{image.shape}")
    levels = np.unique(image[image > 0])
    if levels.size > 1:
        # A depth map passed as a validity map would pass a "> 0" test: a binary map has one level.
        raise InputDataError(path, f"validity map is not binary: nonzero values {levels[:5].tolist()}...")
    return (image > 0).astype(np.float32)


def check_depth(depth: np.ndarray, source: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Checks a depth array (metres): finite, >= 0, and (H,W) == `shape` when given. Returns it as float32."""
    depth = np.asarray(depth)
    if not np.issubdtype(depth.dtype, np.number):
        raise InputDataError(source, f"depth must be numeric, got dtype {depth.dtype}")
    if shape is not None and depth.shape[:2] != tuple(shape):
        raise InputDataError(source, f"depth has shape {depth.shape[:2]}, expected {tuple(shape)} (the image's)")
    depth = depth.astype(np.float32)  # before the checks: a float64 value beyond float32's range becomes inf
    if not np.all(np.isfinite(depth)):
        raise InputDataError(source, "depth contains NaN or infinite values")
    if np.any(depth < 0):
        raise InputDataError(source, "depth contains negative values")
    return depth


def _read_matrix(path: str | os.PathLike, what: str) -> np.ndarray:
    if not os.path.isfile(path):
        raise InputDataError(path, "file not found")
    try:
        values = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as e:  # non-numeric text or ragged rows
        raise InputDataError(path, f"cannot parse {what} as numbers: {e}") from e
    return values


def check_intrinsics(K: np.ndarray, source: str) -> np.ndarray:
    """Checks that K is a pinhole matrix [[fx,0,cx],[0,fy,cy],[0,0,1]] with finite entries and fx, fy > 0."""
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise InputDataError(source, f"intrinsics must be 3x3, got shape {K.shape}")
    if not np.all(np.isfinite(K)):
        raise InputDataError(source, "intrinsics contain NaN or infinite values")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise InputDataError(source, f"focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
    if abs(K[0, 1]) > 1e-6 or abs(K[1, 0]) > 1e-6:
        raise InputDataError(source, f"not a zero-skew pinhole matrix: K[0,1]={K[0, 1]}, K[1,0]={K[1, 0]}")
    if not np.allclose(K[2], [0.0, 0.0, 1.0], atol=1e-6):
        raise InputDataError(source, f"last row of K must be [0, 0, 1], got {K[2].tolist()}")
    return K


def read_intrinsics(path: str | os.PathLike) -> np.ndarray:
    """K.txt (3 rows of 3 numbers, or 9 numbers) -> validated (3,3) float64 pinhole matrix."""
    values = _read_matrix(path, "intrinsics")
    if values.size != 9:
        raise InputDataError(path, f"intrinsics must hold 9 numbers (3x3), got shape {values.shape}")
    return check_intrinsics(values.reshape(3, 3), str(path))


def check_pose(T: np.ndarray, source: str) -> np.ndarray:
    """Checks a (4,4) rigid transform: finite, last row [0,0,0,1], rotation orthonormal with det +1."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise InputDataError(source, f"pose must be 4x4, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InputDataError(source, "pose contains NaN or infinite values")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise InputDataError(source, f"last row of the pose must be [0, 0, 0, 1], got {T[3].tolist()}")
    R = T[:3, :3]
    # 1e-4 admits poses written with ~6 significant digits; a scaled or sheared matrix is far outside.
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise InputDataError(source, "rotation part of the pose is not a proper rotation (R^T R != I or det < 0)")
    return T


def read_pose(path: str | os.PathLike) -> np.ndarray:
    """Pose text file (4x4, or 3x4 without the last row; 16 or 12 numbers) -> validated (4,4) float64."""
    values = _read_matrix(path, "pose")
    if values.size == 12:
        values = np.concatenate([values.reshape(3, 4), [[0.0, 0.0, 0.0, 1.0]]])
    elif values.size != 16:
        raise InputDataError(path, f"pose must hold 16 (4x4) or 12 (3x4) numbers, got shape {values.shape}")
    return check_pose(values.reshape(4, 4), str(path))
