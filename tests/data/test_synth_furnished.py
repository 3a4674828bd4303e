"""The `furnished` synthetic style: determinism, geometry, supersampled colour, the sensor model, the writer."""

from __future__ import annotations

import os

import cv2
import h5py
import numpy as np
import pytest

from jaxdc.cli import main
from jaxdc.data import synth
from jaxdc.data.synth import furnished, sensor
from jaxdc.data.nyu import RAW_SHAPE, raw_intrinsics
from jaxdc.data.synth import render_sequence, scene_seed
from jaxdc.data.synth.furniture import Item
from jaxdc.data.synth.primitives import BOX, Part
from jaxdc.data.synth.scene import Texture
from jaxdc.errors import InputDataError


def test_furnished_sequence_is_deterministic_and_plausible():
    a = synth.render_sequence(7, 2, 24, 32, style="furnished")
    b = synth.render_sequence(7, 2, 24, 32, style="furnished")
    c = synth.render_sequence(8, 2, 24, 32, style="furnished")
    for name in ("rgb", "depth", "K", "cam_to_world", "sensor_depth"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert np.abs(a.rgb - c.rgb).mean() > 0.02  # another seed is another scene
    assert a.sensor_depth.shape == a.depth.shape and a.sensor_depth.dtype == np.float32
    assert np.all(a.depth > 0.3) and a.depth.max() < 10
    measured = a.sensor_depth > 0
    assert 0.5 < measured.mean() < 1.0  # holes, but most pixels measured
    residual = (a.sensor_depth - a.depth)[measured]
    assert np.all(np.abs(residual) < 6 * sensor.noise_sigma(a.depth[measured]))
    assert np.any(residual != 0)  # noisy, not the truth
    with pytest.raises(InputDataError, match="unknown style"):
        synth.render_sequence(0, 1, 8, 8, style="attic")


def _textured(value: float, salt: int) -> Texture:
    # one flat albedo: equal palette rows, and noise, pattern and spots far below a pixel (faded out)
    return Texture(colours=np.full((3, 3), value), frequency=1e6, pattern=0, pattern_size=1e-6, angle=0.0,
                   spot_size=1e-6, salt=salt)


def _edge_scene():
    """A dark room and one bright board at z = 4.9 m whose left edge projects to u = 4.1 in an 8x8 image."""
    wall, board = _textured(0.1, 1), _textured(0.9, 2)
    left = 0.6 * 4.9 / 8  # (4.1 - 3.5) * z / f
    part = Part(BOX, np.array([left + 5.0, 0.0, 5.0]), np.array([5.0, 5.0, 0.1]), np.eye(3), texture=6)
    item = Item((part,), part.centre, float(np.linalg.norm(part.half)))
    return furnished.FurnishedScene(lo=np.array([-20.0, -20, -1]), hi=np.array([20.0, 20, 10]), items=(item,),
                                    textures=(wall,) * 6 + (board,), decals=(None,) * 6, light=np.zeros(3))


def test_supersampling_blends_an_edge_pixel_and_the_centre_ray_gives_its_depth():
    K = np.array([[8.0, 0, 3.5], [0, 8.0, 3.5], [0, 0, 1]])
    scene = _edge_scene()
    smooth, depth, _ = furnished.render_furnished_frame(scene, np.eye(4), K, 8, 8, supersample=True)
    sharp, depth_sharp, _ = furnished.render_furnished_frame(scene, np.eye(4), K, 8, 8, supersample=False)
    np.testing.assert_array_equal(depth, depth_sharp)
    row = 4
    dark, bright = smooth[row, 0, 0], smooth[row, 7, 0]
    assert bright > 5 * dark
    blend = (smooth[row, :, 0] - dark) / (bright - dark)
    # pixel 4: sub-rays at u = 3.75 (wall) and 4.25 (board), half and half; its centre ray (u = 4) sees the wall
    assert 0.3 < blend[4] < 0.7
    np.testing.assert_allclose(depth[row, 4], 10.0, rtol=1e-6)
    np.testing.assert_allclose(depth[row, 5], 4.9, rtol=1e-6)
    # negative control: with one ray per pixel every pixel is one surface's colour, never a blend
    sharp_fraction = (sharp[row, :, 0] - sharp[row, 0, 0]) / (sharp[row, 7, 0] - sharp[row, 0, 0])
    assert np.all((sharp_fraction < 0.1) | (sharp_fraction > 0.9))


def test_sensor_noise_grows_with_depth_as_the_model_says():
    rng = np.random.default_rng(0)
    facing, grey = np.ones((200, 200)), np.full((200, 200, 3), 0.5)
    spread = {}
    for z in (1.0, 4.0):
        measured = sensor.sensor_depth(np.full((200, 200), z), facing, grey, rng)
        spread[z] = float(np.std(measured - z))
    # 40000 samples: the standard deviation is estimated to within ~0.4 % (1 sigma); allow 3 %
    for z, s in spread.items():
        np.testing.assert_allclose(s, sensor.noise_sigma(np.array(z)), rtol=0.03)
    # negative control: a depth-independent noise (the 1 m value at 4 m) is far outside that tolerance
    assert abs(spread[4.0] - sensor.noise_sigma(np.array(1.0))) > 0.5 * spread[4.0]


def test_sensor_holes_at_grazing_angles_on_dark_surfaces_and_out_of_range():
    depth = np.array([[2.0, 2.0, 2.0, 2.0, 0.3, 12.0]])
    cos_incidence = np.array([[0.9, 0.19, 0.21, 0.9, 0.9, 0.9]])
    rgb = np.full((1, 6, 3), 0.5)
    rgb[0, 3] = 0.05  # dark
    holes = sensor.sensor_holes(depth, cos_incidence, rgb)
    np.testing.assert_array_equal(holes, [[False, True, False, True, True, True]])


def test_rendered_floor_has_holes_where_it_is_seen_at_grazing_angles():
    # an empty room seen level: the floor's incidence |cos| = |ray_y| / |ray| shrinks towards the horizon
    floor = _textured(0.6, 3)
    scene = furnished.FurnishedScene(lo=np.array([-3.0, -1.25, -1.5]), hi=np.array([3.0, 1.35, 8.0]), items=(),
                                     textures=(floor,) * 6, decals=(None,) * 6, light=np.array([0.0, -1.0, 2.0]))
    K = synth.nyu_intrinsics(48, 64)
    rgb, depth, cos_incidence = furnished.render_furnished_frame(scene, np.eye(4), K, 48, 64)
    v, u = np.mgrid[0:48, 0:64]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((48, 64))], axis=-1)
    on_floor = np.isclose(depth * rays[..., 1], 1.35, atol=1e-4)
    np.testing.assert_allclose(cos_incidence[on_floor], (rays[..., 1] / np.linalg.norm(rays, axis=-1))[on_floor],
                               atol=1e-5)
    measured = sensor.sensor_depth(depth, cos_incidence, rgb, np.random.default_rng(0))
    grazing = on_floor & (cos_incidence < sensor.GRAZING_COS)
    assert grazing.sum() > 20 and np.all(measured[grazing] == 0)
    facing = on_floor & (cos_incidence > 0.3)  # control: the near floor and the far wall are measured
    assert facing.sum() > 20 and np.all(measured[facing] > 0)
    assert np.all(measured[np.isclose(depth, 8.0)] > 0)


@pytest.mark.parametrize("seed", [0, 1])
def test_furnished_depth_and_pose_warp_consistently(seed, warp_numpy):
    seq = synth.render_sequence(seed, 3, 48, 64, style="furnished")
    T_ij = np.linalg.inv(seq.cam_to_world[2]) @ seq.cam_to_world[0]
    sampled, z_j, inside = warp_numpy(np.dstack([seq.rgb[2], seq.depth[2]]), seq.depth[0], seq.K, T_ij)
    depth_error = np.median(np.abs(sampled[..., 3] - z_j)[inside] / z_j[inside])
    assert inside.mean() > 0.7 and depth_error < 1e-3
    assert np.linalg.norm(T_ij[:3, 3]) > 0.03  # negative control: the frames really differ (parallax)


def test_handheld_trajectory_is_smooth_with_rotation_jitter():
    poses = furnished.handheld_trajectory(np.random.default_rng(3), 40, 0.04, 8.0)
    step = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    assert np.all(step > 0.005) and np.all(step < 0.12)
    assert np.all(poses[:, 2, 3] <= 0.0 + 0.06)  # drift box ends at z = 0, sways add <= 6 cm
    # jitter: the frame-to-frame rotation changes direction (a pure sinusoid would have smooth angles)
    angles = np.array([np.arctan2(p[0, 2], p[2, 2]) for p in poses[:, :3, :3]])
    second_difference = np.diff(angles, 2)
    assert np.mean(np.abs(second_difference)) > np.deg2rad(0.2)
    assert np.all(np.abs(np.diff(angles)) < np.deg2rad(4))


def test_furnished_dataset_samples_the_sensor_depth(tmp_path):
    args = dict(scenes=1, frames=1, height=24, width=32, seed=2, style="furnished")
    root = synth.render_dataset(tmp_path / "a", **args)
    synth.render_dataset(tmp_path / "b", **args)
    frame = os.path.join("data", "scene_000")
    gt16 = cv2.imread(os.path.join(root, frame, "ground_truth", "000000.png"), cv2.IMREAD_UNCHANGED)
    seq = synth.render_sequence(synth.scene_seed(2, 0), 1, 24, 32, style="furnished")
    np.testing.assert_array_equal(gt16, np.round(seq.depth[0] * 256).astype(np.uint16))  # the true depth
    for variant in ("uniform_200", "features_150"):
        path = os.path.join(root, frame, f"sparse_depth_{variant}", "000000.png")
        sparse16 = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        with open(os.path.join(tmp_path / "b", frame, f"sparse_depth_{variant}", "000000.png"), "rb") as f:
            assert f.read() == open(path, "rb").read()
        points = sparse16 > 0
        assert points.sum() > 100
        np.testing.assert_array_equal(sparse16[points], np.round(seq.sensor_depth[0] * 256).astype(np.uint16)[points])
        assert np.all(seq.sensor_depth[0][points] > 0)  # no point in a hole
        assert np.any(sparse16[points] != gt16[points])  # negative control: not the true depth


def test_cli_style_choice(tmp_path):
    assert main(["synth", "--out", str(tmp_path / "f"), "--style", "furnished", "--scenes", "1", "--frames", "1",
                 "--height", "16", "--width", "24"]) == 0
    assert (tmp_path / "f" / "data" / "scene_000" / "image" / "000000.png").exists()


def test_nyu_layout_holds_the_furnished_render(tmp_path):
    # One 480 x 640 frame (~3-6 s to render): the file holds the furnished scene's true depth and colour, bit for
    # bit (a writer that ignored the style would store the rooms scene of that seed instead and fail).
    assert main(["synth", "--out", str(tmp_path / "n"), "--style", "furnished", "--format", "nyu", "--scenes", "1",
                 "--frames", "1", "--test-scenes", "0", "--seed", "3"]) == 0
    with h5py.File(tmp_path / "n" / "train" / "scene_000" / "00000.h5", "r") as f:
        rgb, depth = f["rgb"][()], f["depth"][()]
    seq = render_sequence(scene_seed(3, 0), 1, *RAW_SHAPE, K=raw_intrinsics(), style="furnished")
    np.testing.assert_array_equal(depth, seq.depth[0])
    np.testing.assert_array_equal(rgb.transpose(1, 2, 0), np.clip(np.round(seq.rgb[0] * 255), 0, 255).astype(np.uint8))

