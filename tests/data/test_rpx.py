"""jaxdc.data.rpx on files the tests write in the layout of RPX's documentation frame: depth encoded with the colour
map exactly as RPX's documentation script does, read back to within half a level (and a decode one level off fails
that tolerance); clear errors for a lossy copy, a wrong size, a missing file and a missing package."""

import importlib.util

import cv2
import matplotlib
import numpy as np
import pytest

from jaxdc.data import rpx
from jaxdc.errors import InputDataError

LEVEL_M = (rpx.FAR_M - rpx.NEAR_M) / 256  # one colour level of the depth image, 1.84 cm


def test_the_encoder_is_rpx_mapping():
    """RPX's documentation script renders depth as (viridis(scaled)[..., :3] * 255).astype(uint8) (matplotlib
    picks level int(scaled * 256)); our encoder, which the tests below write frames with, gives the same bytes."""
    depth = true_depth()
    scaled = (np.clip(depth, rpx.NEAR_M, rpx.FAR_M) - rpx.NEAR_M) / (rpx.FAR_M - rpx.NEAR_M)
    expected = (matplotlib.colormaps["viridis"](scaled)[..., :3] * 255).astype(np.uint8)
    expected[(depth < rpx.NEAR_M) | (depth > rpx.FAR_M)] = 0
    np.testing.assert_array_equal(rpx.encode_colour_depth(depth), expected)


def true_depth():
    """A slanted plane over the whole range, with a hole (0) and a patch beyond FAR_M."""
    h, w = rpx.SHAPE
    depth = rpx.NEAR_M + (rpx.FAR_M - rpx.NEAR_M) * (np.arange(w)[None, :] + 0.37 * np.arange(h)[:, None]) / (
        w + 0.37 * h)
    depth[100:140, 200:260] = 0.0
    depth[300:320, 10:40] = 7.5
    return depth


def write_frame(folder, depth=None, jpeg_depth=False):
    folder.mkdir()
    h, w = rpx.SHAPE
    rng = np.random.default_rng(0)
    for name in rpx.FILES[:2]:
        cv2.imwrite(str(folder / name), rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
    colour = rpx.encode_colour_depth(true_depth() if depth is None else depth)[..., ::-1]
    if jpeg_depth:
        ok, data = cv2.imencode(".jpg", colour, [cv2.IMWRITE_JPEG_QUALITY, 95])
        (folder / rpx.FILES[2]).write_bytes(data.tobytes())
    else:
        cv2.imwrite(str(folder / rpx.FILES[2]), colour)
    return folder


def test_depth_comes_back_within_half_a_level(tmp_path):
    truth = true_depth()
    frame = rpx.load_rpx_frame(write_frame(tmp_path / "frame"))
    measured = (truth >= rpx.NEAR_M) & (truth <= rpx.FAR_M)
    assert np.all(frame.depth[~measured] == 0) and np.all(frame.depth[measured] > 0)
    error = np.abs(frame.depth - truth)[measured]
    # Two pairs of viridis levels share a colour at 8 bits and decode to their mean, half a level further.
    shared = np.isin(np.floor((truth[measured] - rpx.NEAR_M) / LEVEL_M), (104, 105, 137, 138))
    np.testing.assert_array_less(error[~shared], LEVEL_M / 2 + 1e-9)
    np.testing.assert_array_less(error[shared], LEVEL_M + 1e-9)
    # The tolerance separates a right decode from one a level off (e.g. a level counted from 1).
    assert np.max(np.abs(frame.depth + LEVEL_M - truth)[measured][~shared]) > LEVEL_M / 2 + 1e-9
    assert np.sqrt(np.mean(error ** 2)) < 0.6e-2
    np.testing.assert_array_equal(frame.K, rpx.RPX_K)
    assert frame.rgb.shape == frame.next_rgb.shape == rpx.SHAPE + (3,)
    written = cv2.imread(str(tmp_path / "frame" / rpx.FILES[1]))[..., ::-1]
    np.testing.assert_array_equal(np.round(frame.next_rgb * 255), written)
    assert not np.array_equal(frame.rgb, frame.next_rgb)


def test_a_lossy_copy_of_the_depth_image_is_refused(tmp_path):
    folder = write_frame(tmp_path / "frame", jpeg_depth=True)
    with pytest.raises(InputDataError, match=r"scene049-depth\.png: \d+ pixels are neither black nor a viridis"):
        rpx.load_rpx_frame(folder)


def test_a_resized_frame_is_refused(tmp_path):
    folder = write_frame(tmp_path / "frame")
    image = cv2.imread(str(folder / rpx.FILES[1]))
    cv2.imwrite(str(folder / rpx.FILES[1]), cv2.resize(image, (320, 240)))
    with pytest.raises(InputDataError, match=r"scene049-next\.png: expected 640x480 pixels .* got 320x240"):
        rpx.load_rpx_frame(folder)


def test_a_missing_file_is_named(tmp_path):
    folder = write_frame(tmp_path / "frame")
    (folder / rpx.FILES[0]).unlink()
    with pytest.raises(InputDataError, match=r"scene049-rgb\.png: file not found"):
        rpx.load_rpx_frame(folder)


def test_without_the_package_the_error_says_how_to_get_the_frame(monkeypatch):
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "rpx_benchmark" else real_find_spec(name, *a))
    with pytest.raises(InputDataError, match=r"pip install --no-deps rpx-benchmark==0\.3\.7"):
        rpx.rpx_assets_folder()
