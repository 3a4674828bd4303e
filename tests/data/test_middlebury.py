"""jaxdc.data.middlebury on files the tests write: a stereo pair rendered by our furnished renderer from two
rectified cameras, stored in the Middlebury 2014 layout and in scikit-image's, read back; its depth, the right
view moved into the left camera and the crop-and-resize checked against the geometry, with wrong-pose controls;
clear errors for malformed files."""

import dataclasses

import cv2
import numpy as np
import pytest

from jaxdc.data import frame_resize, middlebury
from jaxdc.data.synth.furnished import make_furnished_scene, render_furnished_frame
from jaxdc.errors import InputDataError
from jaxdc.eval.photometric_contrast import photometric_contrast

CALIBRATION = middlebury.StereoCalibration(focal_px=120.0, cx_px=63.3, cy_px=47.6, doffs_px=8.8, baseline_m=0.12)
SHAPE = (96, 128)


def write_pfm(path, values, little_endian=True):
    scale = -1.0 if little_endian else 1.0
    body = np.flipud(np.asarray(values, np.float32)).astype("<f4" if little_endian else ">f4").tobytes()
    path.write_bytes(f"Pf\n{values.shape[1]} {values.shape[0]}\n{scale}\n".encode() + body)


def write_calibration(path, calibration=CALIBRATION, shape=SHAPE, cam1_cx=None):
    c = calibration
    cam1_cx = c.cx_px + c.doffs_px if cam1_cx is None else cam1_cx
    path.write_text(f"cam0=[{c.focal_px} 0 {c.cx_px}; 0 {c.focal_px} {c.cy_px}; 0 0 1]\n"
                    f"cam1=[{c.focal_px} 0 {cam1_cx}; 0 {c.focal_px} {c.cy_px}; 0 0 1]\n"
                    f"doffs={c.doffs_px}\nbaseline={c.baseline_m * 1000}\nwidth={shape[1]}\nheight={shape[0]}\n"
                    "ndisp=64\nvmin=2\nvmax=40\n")


@pytest.fixture(scope="module")
def rendered_pair():
    """(left rgb, right rgb, left depth) of one furnished scene seen by CALIBRATION's two cameras."""
    scene = make_furnished_scene(np.random.default_rng(4))
    left_pose = np.eye(4)
    left_pose[:3, 3] = [0.0, 0.25, -0.6]
    right_pose = left_pose.copy()
    right_pose[:3, 3] += left_pose[:3, :3] @ [CALIBRATION.baseline_m, 0.0, 0.0]
    K_right = CALIBRATION.K()
    K_right[0, 2] += CALIBRATION.doffs_px
    left, depth, _ = render_furnished_frame(scene, left_pose, CALIBRATION.K(), *SHAPE)
    right, _, _ = render_furnished_frame(scene, right_pose, K_right, *SHAPE)
    return left.astype(np.float64), right.astype(np.float64), depth.astype(np.float64)


def write_scene(folder, left, right, depth, calibration=CALIBRATION):
    """The pair in the Middlebury 2014 layout; depth 0 becomes an unknown (inf) disparity."""
    folder.mkdir(exist_ok=True)
    for name, image in (("im0.png", left), ("im1.png", right)):
        cv2.imwrite(str(folder / name), np.uint8(np.round(image * 255))[..., ::-1])
    with np.errstate(divide="ignore"):
        disparity = np.where(depth > 0, calibration.focal_px * calibration.baseline_m / depth - calibration.doffs_px,
                             np.inf)
    write_pfm(folder / "disp0.pfm", disparity)
    write_calibration(folder / "calib.txt", calibration, depth.shape)
    return folder


def test_depth_from_disparity_matches_two_projected_cameras():
    rng = np.random.default_rng(0)
    points = np.stack([rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50), rng.uniform(1.5, 5.0, 50)], -1)
    c = middlebury.SKIMAGE_MOTORCYCLE
    x_left = c.focal_px * points[:, 0] / points[:, 2] + c.cx_px
    x_right = c.focal_px * (points[:, 0] - c.baseline_m) / points[:, 2] + c.cx_px + c.doffs_px
    np.testing.assert_allclose(middlebury.disparity_to_depth(x_left - x_right, c), points[:, 2], rtol=1e-12)
    # Control: the same disparities read as if both principal points coincided give other depths.
    assert np.min(np.abs(c.baseline_m * c.focal_px / (x_left - x_right) / points[:, 2] - 1)) > 0.2
    holes = middlebury.disparity_to_depth(np.array([np.inf, np.nan, 50.0]), c)
    assert holes[0] == 0 and holes[1] == 0 and holes[2] > 0


@pytest.mark.parametrize("little_endian", [True, False])
def test_pfm_round_trip_keeps_the_top_row_first(tmp_path, little_endian):
    values = np.arange(12, dtype=np.float32).reshape(3, 4)
    values[0, 0] = np.inf
    write_pfm(tmp_path / "d.pfm", values, little_endian)
    np.testing.assert_array_equal(middlebury.read_pfm(tmp_path / "d.pfm"), values)


def test_the_rendered_pair_read_back_gives_its_depth_and_a_consistent_second_view(tmp_path, rendered_pair):
    left, right, depth = rendered_pair
    frame = middlebury.load_stereo_frame(write_scene(tmp_path / "scene", left, right, depth))
    assert frame.calibration == CALIBRATION
    np.testing.assert_allclose(frame.depth, depth, rtol=1e-5)  # float32 disparities
    np.testing.assert_allclose(frame.left, np.round(left * 255) / 255, atol=1e-12)
    image_left, image_right, sized, K = middlebury.pair_at_size(frame, 72, 96)
    T = middlebury.left_to_right(CALIBRATION)
    (true_sum, count), = photometric_contrast(image_left, image_right, [sized], K, T)
    assert count > 0.7 * 72 * 96
    true_error = true_sum / (3 * count)
    # Controls: a wrong baseline, and the right view without its principal-point offset, both explain it worse.
    wrong = middlebury.left_to_right(dataclasses.replace(CALIBRATION, baseline_m=1.5 * CALIBRATION.baseline_m))
    (wrong_sum, wrong_count), = photometric_contrast(image_left, image_right, [sized], K, wrong)
    (_, unshifted), _, _ = frame_resize.frame_at_size([frame.left, frame.right], frame.depth, CALIBRATION.K(), 72, 96,
                                                    right_margin=9)
    (raw_sum, raw_count), = photometric_contrast(image_left, unshifted, [sized], K, T)
    assert true_error < 8.0  # resampling and the 8-bit images only, on 0-255
    assert wrong_sum / (3 * wrong_count) > 1.5 * true_error and raw_sum / (3 * raw_count) > 1.5 * true_error


def test_crop_and_resize_keep_each_pixel_on_its_source_ray():
    h, w = 500, 741
    rgb = np.broadcast_to(np.arange(w, dtype=np.float64)[None, :, None] / w, (h, w, 3)).copy()  # colour = x / w
    depth = np.broadcast_to(1.0 + np.arange(w, dtype=np.float64)[None, :] / 100, (h, w)).copy()
    K = middlebury.SKIMAGE_MOTORCYCLE.K()
    for height, width, margin in ((96, 128, 0), (228, 304, 32), (60, 40, 0), (96, 128, 100)):
        (colour,), sized, K_new = frame_resize.frame_at_size([rgb], depth, K, height, width, right_margin=margin)
        assert colour.shape == (height, width, 3) and sized.shape == (height, width)
        y0, x0, crop_h, crop_w = frame_resize.crop_window((h, w), height, width, margin)
        assert x0 >= 0 and x0 + crop_w <= w - margin and abs(crop_w / crop_h - width / height) < 0.01
        u, v = np.meshgrid(np.arange(width), np.arange(height))
        source_u = (u + 0.5) * crop_w / width - 0.5 + x0
        source_v = (v + 0.5) * crop_h / height - 0.5 + y0
        rays_new = np.linalg.solve(K_new, np.stack([u, v, np.ones_like(u)], 0).reshape(3, -1))
        rays_source = np.linalg.solve(K, np.stack([source_u, source_v, np.ones_like(u)], 0).reshape(3, -1))
        np.testing.assert_allclose(rays_new, rays_source, atol=1e-12)
        # The ramp's area average is its value at the pixel's source centre (to 1e-4 of the ramp, 0.07 source
        # pixels: cv2's area weights are float32; one pixel over is 1.3e-3); depth is the nearest pixel's.
        np.testing.assert_allclose(colour[..., 0], source_u / w, atol=1e-4)
        assert np.min(np.abs(colour[..., 0] - (source_u + 1) / w)) > 1e-3
        assert np.max(np.abs((sized - 1.0) * 100 - source_u)) <= 0.5 + 1e-9
        # Control: K scaled without the shift of the crop and the pixel centres puts the rays elsewhere.
        unshifted = K_new.copy()
        unshifted[0, 2], unshifted[1, 2] = K[0, 2] * width / crop_w, K[1, 2] * height / crop_h
        off = np.linalg.solve(unshifted, np.stack([u, v, np.ones_like(u)], 0).reshape(3, -1))
        assert np.max(np.abs(off - rays_source)) > 1e-3


def write_skimage_copy(folder, disparity=None, image=None):
    folder.mkdir(exist_ok=True)
    h, w = middlebury.SKIMAGE_SHAPE
    image = np.full((h, w, 3), 90, np.uint8) if image is None else image
    disparity = np.full((h, w), 50.0) if disparity is None else disparity
    for name in middlebury.SKIMAGE_FILES[:2]:
        cv2.imwrite(str(folder / name), image)
    np.savez(folder / middlebury.SKIMAGE_FILES[2], np.float32(disparity))
    return folder


def test_skimage_copy_is_read_with_its_calibration(tmp_path):
    disparity = np.full(middlebury.SKIMAGE_SHAPE, 50.0)
    disparity[:10] = np.nan
    frame = middlebury.load_stereo_frame(write_skimage_copy(tmp_path / "data", disparity))
    c = middlebury.SKIMAGE_MOTORCYCLE
    assert frame.calibration == c and frame.left.shape == (*middlebury.SKIMAGE_SHAPE, 3)
    np.testing.assert_allclose(frame.depth[10:], c.focal_px * c.baseline_m / (50.0 + c.doffs_px))
    assert np.all(frame.depth[:10] == 0)


def test_bad_files_give_errors_naming_them(tmp_path):
    with pytest.raises(InputDataError, match="motorcycle_disp.npz.*file not found"):
        middlebury.load_stereo_frame(tmp_path)
    folder = write_skimage_copy(tmp_path / "small", image=np.zeros((50, 74, 3), np.uint8))
    with pytest.raises(InputDataError, match=r"motorcycle_left.png.*500x741 colour image, got shape \(50, 74\)"):
        middlebury.load_stereo_frame(folder)
    folder = write_skimage_copy(tmp_path / "shape", disparity=np.ones((50, 74)))
    with pytest.raises(InputDataError, match=r"motorcycle_disp.npz.*got shape \(50, 74\)"):
        middlebury.load_stereo_frame(folder)
    folder = write_skimage_copy(tmp_path / "negative", disparity=np.full(middlebury.SKIMAGE_SHAPE, -40.0))
    with pytest.raises(InputDataError, match="motorcycle_disp.npz.*must be positive"):
        middlebury.load_stereo_frame(folder)
    (folder / "motorcycle_disp.npz").write_text("not an archive")
    with pytest.raises(InputDataError, match="motorcycle_disp.npz.*not a disparity .npz"):
        middlebury.load_stereo_frame(folder)
    scene = write_scene(tmp_path / "scene", np.zeros((*SHAPE, 3)), np.zeros((*SHAPE, 3)), np.full(SHAPE, 2.0))
    (scene / "disp0.pfm").write_bytes(b"P6\n1 1\n255\n\x00\x00\x00")
    with pytest.raises(InputDataError, match="disp0.pfm.*not a one-channel PFM"):
        middlebury.load_stereo_frame(scene)
    (scene / "disp0.pfm").write_bytes(b"Pf\n4 3\n-1.0\n" + bytes(20))
    with pytest.raises(InputDataError, match="disp0.pfm.*20 bytes of pixels for 4x3"):
        middlebury.load_stereo_frame(scene)
    write_calibration(scene / "calib.txt", cam1_cx=CALIBRATION.cx_px + 9.0)
    with pytest.raises(InputDataError, match="calib.txt.*cam1 must be cam0 with its cx moved by doffs"):
        middlebury.load_stereo_frame(scene)
    (scene / "calib.txt").write_text("cam0=[1 0 1; 0 1 1; 0 0 1]\nwidth=4\n")
    with pytest.raises(InputDataError, match="calib.txt.*missing cam1, doffs, baseline, height"):
        middlebury.load_stereo_frame(scene)
    (scene / "calib.txt").write_text("cam0=[1 0 x]\ncam1=[1]\ndoffs=1\nbaseline=1\nwidth=4\nheight=3\n")
    with pytest.raises(InputDataError, match="calib.txt.*unreadable calibration"):
        middlebury.load_stereo_frame(scene)


def test_without_scikit_image_the_error_says_how_to_get_the_frame(monkeypatch):
    monkeypatch.setattr(middlebury.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(InputDataError, match="skimage: scikit-image is not installed: `pip install scikit-image`"):
        middlebury.skimage_data_folder()
