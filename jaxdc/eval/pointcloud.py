"""Coloured point clouds (the paper shows its results as point clouds): depth + RGB + K -> .ply.

`write_ply` writes PLY 1.0 (binary little-endian by default, ASCII on request) with vertex
properties x, y, z (float32, metres, camera frame: x right, y down, z forward) and red, green,
blue (uint8). `read_ply` reads back exactly what `write_ply` writes (both encodings).
"""

from __future__ import annotations

import os

import numpy as np

from jaxdc.errors import InputDataError

_VERTEX_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                          ("red", "u1"), ("green", "u1"), ("blue", "u1")])


def depth_to_points(depth, rgb, K) -> tuple[np.ndarray, np.ndarray]:
    """Back-projects every pixel with depth > 0.

    Args:
      depth: (H,W) or (H,W,1) metres, 0 = no value.
      rgb: (H,W,3) float in [0,1].
      K: (3,3) intrinsics in pixels.
    Returns:
      points (P,3) float32 metres [X, Y, Z] in the camera frame and colours (P,3) uint8.
    """
    from jaxdc.geometry.camera import backproject  # the one implementation of the pixel convention

    depth = np.asarray(depth, np.float32).reshape(np.shape(depth)[:2])
    rgb = np.asarray(rgb, np.float32)
    if rgb.shape != depth.shape + (3,):
        raise InputDataError("rgb", f"shape {rgb.shape} does not match depth {depth.shape} (need (H,W,3))")
    points = np.asarray(backproject(depth[None, ..., None], np.asarray(K, np.float32)[None]))[0]
    valid = depth > 0
    colours = np.clip(np.round(rgb[valid] * 255.0), 0, 255).astype(np.uint8)
    return points[valid].astype(np.float32), colours


def write_ply(path: str | os.PathLike, points, colours, binary: bool = True) -> str:
    """Writes points (P,3) metres and colours (P,3) uint8 as a PLY file; returns the path."""
    points = np.asarray(points, np.float32)
    colours = np.asarray(colours)
    if points.ndim != 2 or points.shape[1] != 3 or colours.shape != points.shape:
        raise InputDataError("point cloud", f"need points (P,3) and colours (P,3), got {points.shape}, {colours.shape}")
    vertices = np.empty(len(points), _VERTEX_DTYPE)
    for i, axis in enumerate("xyz"):
        vertices[axis] = points[:, i]
    for i, channel in enumerate(("red", "green", "blue")):
        vertices[channel] = colours[:, i]
    encoding = "binary_little_endian" if binary else "ascii"
    header = (f"ply\nformat {encoding} 1.0\ncomment jaxdc depth completion, camera frame, metres\n"
              f"element vertex {len(points)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n")
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        if binary:
            f.write(vertices.tobytes())
        else:
            for v in vertices:
                f.write(f"{v['x']:.6g} {v['y']:.6g} {v['z']:.6g} {v['red']} {v['green']} {v['blue']}\n".encode())
    return os.fspath(path)


def read_ply(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Reads a PLY written by `write_ply`: (points (P,3) float32, colours (P,3) uint8)."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise InputDataError(path, "not a PLY file (missing 'ply' magic or 'end_header')")
    header = data[:end].decode("ascii").splitlines()
    count = next((int(line.split()[2]) for line in header if line.startswith("element vertex")), None)
    if count is None:
        raise InputDataError(path, "PLY header has no 'element vertex' line")
    body = data[end + len(b"end_header\n"):]
    if "format binary_little_endian 1.0" in header:
        if len(body) < count * _VERTEX_DTYPE.itemsize:
            raise InputDataError(path, f"truncated: expected {count} vertices")
        vertices = np.frombuffer(body, _VERTEX_DTYPE, count)
        points = np.stack([vertices[a] for a in "xyz"], axis=1)
        colours = np.stack([vertices[c] for c in ("red", "green", "blue")], axis=1)
    elif "format ascii 1.0" in header:
        table = np.loadtxt(body.decode("ascii").splitlines(), ndmin=2) if count else np.zeros((0, 6))
        if table.shape != (count, 6):
            raise InputDataError(path, f"expected {count} vertices of 6 values, got {table.shape}")
        points, colours = table[:, :3], table[:, 3:]
    else:
        raise InputDataError(path, "unsupported PLY format (write_ply writes binary_little_endian or ascii)")
    return points.astype(np.float32), colours.astype(np.uint8)
