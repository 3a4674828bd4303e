"""File readers: exact round trips of the real formats, and a clear InputDataError for every bad file."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from jaxdc.data import io
from jaxdc.errors import InputDataError


def write_png(path, image: np.ndarray) -> str:
    """Writes uint8 (H,W[,3] RGB) or uint16 (H,W) the way the datasets store them (cv2: BGR order)."""
    if image.ndim == 3:
        image = image[..., ::-1]
    assert cv2.imwrite(str(path), np.ascontiguousarray(image))
    return str(path)


def test_rgb_png_round_trip_is_exact_and_rgb_ordered(tmp_path):
    rgb8 = np.random.default_rng(0).integers(0, 256, (6, 8, 3), dtype=np.uint8)
    rgb8[0, 0] = (255, 0, 0)  # pure red must come back in channel 0
    rgb = io.read_rgb(write_png(tmp_path / "a.png", rgb8))
    assert rgb.dtype == np.float32 and rgb.shape == (6, 8, 3)
    np.testing.assert_array_equal(rgb, rgb8.astype(np.float32) / 255.0)
    np.testing.assert_array_equal(rgb[0, 0], [1.0, 0.0, 0.0])


def test_rgb_jpeg_is_read(tmp_path):
    rgb8 = np.full((8, 8, 3), (200, 40, 90), np.uint8)
    path = tmp_path / "a.jpg"
    assert cv2.imwrite(str(path), rgb8[..., ::-1])
    np.testing.assert_allclose(io.read_rgb(path), rgb8 / 255.0, atol=3 / 255)


def test_depth_png_round_trip_is_exact(tmp_path):
    raw = np.random.default_rng(1).integers(0, 65536, (5, 7), dtype=np.uint16)
    raw[0, :3] = (0, 256, 65535)
    depth = io.read_depth(write_png(tmp_path / "d.png", raw))
    assert depth.dtype == np.float32 and depth.shape == (5, 7)
    np.testing.assert_array_equal(depth, raw.astype(np.float64) / 256.0)
    np.testing.assert_array_equal(depth[0, :3], [0.0, 1.0, 65535 / 256])


def test_validity_map_0_256_becomes_0_1(tmp_path):
    raw = np.zeros((4, 5), np.uint16)
    raw[1, 2] = raw[3, 4] = 256
    validity = io.read_validity(write_png(tmp_path / "v.png", raw))
    np.testing.assert_array_equal(validity, (raw > 0).astype(np.float32))


def test_non_binary_validity_map_is_refused(tmp_path):
    raw = np.array([[0, 256], [512, 0]], np.uint16)
    with pytest.raises(InputDataError, match="not binary"):
        io.read_validity(write_png(tmp_path / "v.png", raw))


def test_intrinsics_and_pose_round_trip(tmp_path):
    K = np.array([[259.43, 0, 154.79], [0, 259.73, 120.87], [0, 0, 1]])
    np.savetxt(tmp_path / "K.txt", K)
    np.testing.assert_array_equal(io.read_intrinsics(tmp_path / "K.txt"), K)
    angle = 0.3
    T = np.eye(4)
    T[:3, :3] = [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    T[:3, 3] = (0.1, -0.2, 1.5)
    np.savetxt(tmp_path / "pose4.txt", T)
    np.savetxt(tmp_path / "pose3.txt", T[:3])  # 3x4 without the last row
    np.testing.assert_array_equal(io.read_pose(tmp_path / "pose4.txt"), T)
    np.testing.assert_array_equal(io.read_pose(tmp_path / "pose3.txt"), T)


@pytest.mark.parametrize("K, problem", [
    ([[0, 0, 5], [0, 10, 5], [0, 0, 1]], "focal lengths must be positive"),
    ([[10, 0, 5], [0, -10, 5], [0, 0, 1]], "focal lengths must be positive"),
    ([[10, 0.5, 5], [0, 10, 5], [0, 0, 1]], "zero-skew"),
    ([[10, 0, 5], [0, 10, 5], [0, 0.1, 1]], "last row"),
    ([[10, 0, 5], [0, 10, 5], [0, 0, 2]], "last row"),
    ([[np.nan, 0, 5], [0, 10, 5], [0, 0, 1]], "NaN"),
    ([[10, 0, 5, 0], [0, 10, 5, 0]], "9 numbers"),
])
def test_invalid_intrinsics_are_refused(tmp_path, K, problem):
    np.savetxt(tmp_path / "K.txt", np.array(K, np.float64))
    with pytest.raises(InputDataError, match=problem) as info:
        io.read_intrinsics(tmp_path / "K.txt")
    assert "K.txt" in str(info.value)


def test_non_numeric_intrinsics_are_refused(tmp_path):
    (tmp_path / "K.txt").write_text("fx 0 cx\n0 fy cy\n0 0 1\n")
    with pytest.raises(InputDataError, match="cannot parse"):
        io.read_intrinsics(tmp_path / "K.txt")


@pytest.mark.parametrize("T, problem", [
    (np.diag([2.0, 1.0, 1.0, 1.0]), "proper rotation"),
    (np.diag([-1.0, 1.0, 1.0, 1.0]), "proper rotation"),  # a reflection, det -1
    (np.vstack([np.eye(4)[:3], [[0, 0, 1, 1]]]), "last row"),
    (np.full((4, 4), np.nan), "NaN"),
    (np.eye(3), "16 \\(4x4\\) or 12"),
])
def test_invalid_poses_are_refused(tmp_path, T, problem):
    np.savetxt(tmp_path / "pose.txt", T)
    with pytest.raises(InputDataError, match=problem):
        io.read_pose(tmp_path / "pose.txt")


def _png_bytes(image: np.ndarray) -> bytes:
    ok, buffer = cv2.imencode(".png", image)
    assert ok
    return buffer.tobytes()


@pytest.mark.parametrize("reader", [io.read_rgb, io.read_depth, io.read_validity])
def test_missing_and_empty_files(tmp_path, reader):
    with pytest.raises(InputDataError, match="file not found") as info:
        reader(tmp_path / "nope.png")
    assert "nope.png" in str(info.value)
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(InputDataError, match="empty file"):
        reader(tmp_path / "empty.png")


@pytest.mark.parametrize("keep", [0.5, -12])  # cut mid-file, or only the final IEND chunk missing
def test_truncated_png_is_refused(tmp_path, keep):
    data = _png_bytes(np.random.default_rng(2).integers(0, 65536, (16, 16), dtype=np.uint16))
    cut = int(len(data) * keep) if isinstance(keep, float) else len(data) + keep
    (tmp_path / "t.png").write_bytes(data[:cut])
    with pytest.raises(InputDataError, match="truncated PNG") as info:
        io.read_depth(tmp_path / "t.png")
    assert "t.png" in str(info.value)


def test_truncated_jpeg_and_corrupt_png_are_refused(tmp_path):
    ok, buffer = cv2.imencode(".jpg", np.full((16, 16, 3), 128, np.uint8))
    (tmp_path / "t.jpg").write_bytes(buffer.tobytes()[:-40])
    with pytest.raises(InputDataError, match="truncated JPEG"):
        io.read_rgb(tmp_path / "t.jpg")
    data = bytearray(_png_bytes(np.full((16, 16, 3), 7, np.uint8)))
    data[40:60] = b"\x00" * 20  # header intact, image data destroyed
    (tmp_path / "c.png").write_bytes(bytes(data))
    with pytest.raises(InputDataError, match="corrupt image"):
        io.read_rgb(tmp_path / "c.png")
    (tmp_path / "x.png").write_bytes(b"this is not an image")
    with pytest.raises(InputDataError, match="not a PNG or JPEG"):
        io.read_rgb(tmp_path / "x.png")


def test_wrong_dtype_and_channels_are_refused(tmp_path):
    rgb8 = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(InputDataError, match="16-bit"):
        io.read_depth(write_png(tmp_path / "d8.png", rgb8[..., 0]))
    with pytest.raises(InputDataError, match="single-channel"):
        io.read_depth(write_png(tmp_path / "d3.png", rgb8.astype(np.uint16)))
    with pytest.raises(InputDataError, match="3 colour channels"):
        io.read_rgb(write_png(tmp_path / "grey.png", rgb8[..., 0]))
    with pytest.raises(InputDataError, match="8-bit"):
        io.read_rgb(write_png(tmp_path / "rgb16.png", rgb8.astype(np.uint16)))


@pytest.mark.parametrize("value, problem", [(np.nan, "NaN"), (-0.5, "negative"), (np.inf, "NaN or infinite")])
def test_check_depth_refuses_nan_and_negative(value, problem):
    depth = np.ones((3, 3), np.float32)
    depth[1, 1] = value
    with pytest.raises(InputDataError, match=problem) as info:
        io.check_depth(depth, "some/depth.h5")
    assert "some/depth.h5" in str(info.value)


def test_check_depth_refuses_wrong_shape():
    with pytest.raises(InputDataError, match="expected \\(4, 4\\)"):
        io.check_depth(np.ones((3, 4)), "d", shape=(4, 4))
