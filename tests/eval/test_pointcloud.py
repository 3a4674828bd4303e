import numpy as np
import pytest

from jaxdc.errors import InputDataError
from jaxdc.eval.pointcloud import depth_to_points, read_ply, write_ply


def test_depth_to_points_uses_the_pixel_centre_convention():
    depth = np.zeros((2, 3), np.float32)
    depth[1, 2] = 2.0  # u = 2, v = 1
    depth[0, 0] = 1.0
    rgb = np.zeros((2, 3, 3), np.float32)
    rgb[1, 2] = (1.0, 0.5, 0.0)
    K = np.array([[4.0, 0, 1.0], [0, 5.0, 0.5], [0, 0, 1]])
    points, colours = depth_to_points(depth, rgb, K)
    # Row-major order: (v=0, u=0) first. X = (u - cx) / fx * Z, Y = (v - cy) / fy * Z.
    np.testing.assert_allclose(points, [[(0 - 1) / 4 * 1, (0 - 0.5) / 5 * 1, 1.0],
                                        [(2 - 1) / 4 * 2, (1 - 0.5) / 5 * 2, 2.0]], rtol=1e-6)
    np.testing.assert_array_equal(colours, [[0, 0, 0], [255, 128, 0]])


@pytest.mark.parametrize("binary", [True, False])
def test_ply_round_trip(tmp_path, binary):
    rng = np.random.default_rng(0)
    points = rng.normal(size=(17, 3)).astype(np.float32)
    colours = rng.integers(0, 256, size=(17, 3)).astype(np.uint8)
    path = write_ply(tmp_path / "cloud.ply", points, colours, binary=binary)
    with open(path, "rb") as f:
        assert f.read(3) == b"ply"
    back_points, back_colours = read_ply(path)
    np.testing.assert_allclose(back_points, points, rtol=1e-5 if not binary else 0)
    np.testing.assert_array_equal(back_colours, colours)


def test_bad_ply_and_shapes(tmp_path):
    bad = tmp_path / "x.ply"
    bad.write_bytes(b"not a ply")
    with pytest.raises(InputDataError, match="not a PLY"):
        read_ply(bad)
    with pytest.raises(InputDataError, match="colours"):
        write_ply(tmp_path / "y.ply", np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(InputDataError, match="rgb"):
        depth_to_points(np.ones((2, 2)), np.ones((3, 2, 3)), np.eye(3))
