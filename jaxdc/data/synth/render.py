"""Rendering a synthetic sequence: analytic ray casting of a scene of either style, `rooms` or `furnished`.

`render_sequence` renders a sequence of either style; this module renders the `rooms` style itself
(the `furnished` style's scene, camera path and frames are in furnished.py, its sensor in sensor.py).
In the `rooms` style every pixel's ray is intersected analytically with the room and the boxes (nearest
hit wins), so depth is exact at every pixel centre and every pixel is valid. Surfaces carry procedural
textures (textures.py) defined in their own 2-D surface coordinates (multi-scale value noise mixed with
checkers, stripes or blobs, plus spots of two sizes; a palette per surface), shaded by a view-independent
Lambertian term, so a surface point has (nearly) the same colour in every frame: warping one frame into
another with the true depth and pose reproduces it up to resampling. Texture detail finer than ~2 pixels
is faded out analytically (anti-aliasing), so small renders are smoother rather than aliased; that fade
is the only view-dependent part.

Pixels: u = column, v = row, centres at integers; depth is the z coordinate in the camera frame (metres).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxdc.data.synth.furnished import handheld_trajectory, make_furnished_scene, render_furnished_frame
from jaxdc.data.synth.primitives import TANGENT_AXES, intersect_box, intersect_room
from jaxdc.data.synth.scene import (LIGHT, ROOM_X, ROOM_Y, ROOM_Z0, ROOM_Z1, Box, Texture, make_scene,
                                    nyu_intrinsics, trajectory)
from jaxdc.data.synth.sensor import sensor_depth
from jaxdc.data.synth.textures import shade_texture
from jaxdc.errors import InputDataError


@dataclasses.dataclass(frozen=True)
class SyntheticSequence:
    """One rendered sequence of F frames of size H x W.

    rgb: (F,H,W,3) float32 in [0,1]; depth: (F,H,W) float32 metres, the true depth (z in the camera frame,
    all valid); K: (3,3) float64 pinhole intrinsics (pixel-centre convention); cam_to_world: (F,4,4) float64;
    sensor_depth: (F,H,W) float32 metres, what a Kinect-like sensor measures (noise, 0 = hole; `sensor.py`),
    or None for a style without a sensor model (`rooms`).
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    cam_to_world: np.ndarray
    sensor_depth: np.ndarray | None = None


def _render_frame(pose: np.ndarray, K: np.ndarray, height: int, width: int, boxes: list[Box],
                  textures: list[Texture]) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast one frame: rgb (H,W,3) float32 in [0,1], depth (H,W) float32 metres."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    rays_cam = np.stack([(u.ravel() - K[0, 2]) / K[0, 0], (v.ravel() - K[1, 2]) / K[1, 1],
                         np.ones(height * width)], axis=1)  # z = 1, so ray parameter t = camera depth
    dirs = rays_cam @ pose[:3, :3].T
    origin = pose[:3, 3]
    t, face = intersect_room(np.array([-ROOM_X, -ROOM_Y, ROOM_Z0]), np.array([ROOM_X, ROOM_Y, ROOM_Z1]), origin, dirs)
    surface = np.zeros_like(face)  # 0 = room (face 0..5 is the plane), k + 1 = box k
    for k, box in enumerate(boxes):
        t_box, face_box = intersect_box(box, origin, dirs)
        closer = t_box < t
        t = np.where(closer, t_box, t)
        face = np.where(closer, face_box, face)
        surface = np.where(closer, k + 1, surface)
    points = origin + t[:, None] * dirs
    # metres per pixel along the surface: ray length / focal length, stretched by the grazing angle
    ray_length = t * np.linalg.norm(dirs, axis=1)
    footprint_base = ray_length / np.sqrt(K[0, 0] * K[1, 1])
    unit_dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    albedo = np.zeros((height * width, 3))
    normals = np.zeros((height * width, 3))
    label = surface * 6 + face
    order = np.argsort(label, kind="stable")  # group the pixels of each (surface, face) once
    bounds = np.searchsorted(label[order], np.arange(6 * (len(boxes) + 1) + 1))
    for group in range(6 * (len(boxes) + 1)):
        index = order[bounds[group]:bounds[group + 1]]
        if index.size == 0:
            continue
        s, f = divmod(group, 6)
        axis, positive = divmod(f, 2)
        if s == 0:
            local, rotation, tex = points[index], np.eye(3), textures[f]
            normal_sign = -1.0 if positive else 1.0  # room normals point inward
        else:
            box = boxes[s - 1]
            local, rotation, tex = (points[index] - box.centre) @ box.rotation, box.rotation, textures[5 + s]
            normal_sign = 1.0 if positive else -1.0
        ta, tb = TANGENT_AXES[axis]
        offset = 3.7 * f  # distinct texture patches on the faces of one box
        normal = rotation[:, axis] * normal_sign
        footprint = footprint_base[index] / np.maximum(np.abs(unit_dirs[index] @ normal), 0.25)
        albedo[index] = shade_texture(tex, local[:, ta] + offset, local[:, tb] - offset, footprint)
        normals[index] = normal
    to_light = LIGHT - points
    to_light /= np.linalg.norm(to_light, axis=1, keepdims=True)
    lambert = np.clip(np.sum(normals * to_light, axis=1), 0, 1)
    rgb = albedo * (0.55 + 0.45 * lambert)[:, None]
    return (np.clip(rgb, 0, 1).reshape(height, width, 3).astype(np.float32),
            t.reshape(height, width).astype(np.float32))


STYLES = ("rooms", "furnished")  # scene styles; "rooms" is the default


def render_sequence(seed: int, frames: int, height: int, width: int, *, style: str = "rooms",
                    translation_per_frame: float = 0.04, rotation_deg: float = 8.0,
                    K: np.ndarray | None = None) -> SyntheticSequence:
    """Render one scene seen along a camera path (pure numpy, deterministic in `seed`).

    style "rooms": a room with boxes (scene.py), a smooth closed path, every pixel valid, no sensor model.
    style "furnished": furniture made of parts in a larger room (furnished.py), a hand-held path,
    supersampled colour, and `sensor_depth` from the Kinect-like sensor model (sensor.py).
    The camera moves about `translation_per_frame` metres per frame and turns up to `rotation_deg`
    degrees in yaw (half of that in pitch, a quarter in roll) over a long sequence. K (3,3) pixels defaults
    to NYU's half-resolution camera scaled to the image size (`nyu_intrinsics`). The true depth is valid (> 0)
    at every pixel. Tiny images (e.g. 24x32) render fast (rooms: ~10 ms a frame) with smoother textures,
    since detail below ~2 pixels is faded out rather than aliased.
    """
    if frames < 1 or height < 2 or width < 2:
        raise InputDataError("render_sequence", f"need frames >= 1 and an image of at least 2x2, got "
                             f"frames={frames}, height={height}, width={width}")
    if style not in STYLES:
        raise InputDataError("render_sequence", f"unknown style {style!r}; known: {', '.join(STYLES)}")
    rng = np.random.default_rng(seed)
    K = nyu_intrinsics(height, width) if K is None else np.asarray(K, np.float64)
    rgb = np.empty((frames, height, width, 3), np.float32)
    depth = np.empty((frames, height, width), np.float32)
    if style == "furnished":
        scene = make_furnished_scene(rng)
        poses = handheld_trajectory(rng, frames, translation_per_frame, rotation_deg)
        measured = np.empty((frames, height, width), np.float32)
        for k in range(frames):
            rgb[k], depth[k], cos_incidence = render_furnished_frame(scene, poses[k], K, height, width)
            measured[k] = sensor_depth(depth[k], cos_incidence, rgb[k], rng)
        return SyntheticSequence(rgb=rgb, depth=depth, K=K, cam_to_world=poses, sensor_depth=measured)
    boxes, textures = make_scene(rng)
    poses = trajectory(rng, frames, translation_per_frame, rotation_deg)
    for k in range(frames):
        rgb[k], depth[k] = _render_frame(poses[k], K, height, width, boxes, textures)
    return SyntheticSequence(rgb=rgb, depth=depth, K=K, cam_to_world=poses)
