"""Rendering a synthetic sequence: procedural textures and analytic ray casting of the scene.

Every pixel's ray is intersected analytically with the room and the boxes (nearest hit wins), so depth
is exact at every pixel centre and every pixel is valid. Surfaces carry procedural textures defined in
their own 2-D surface coordinates (multi-scale value noise mixed with checkers, stripes or blobs, plus
spots of two sizes; a palette per surface), shaded by a view-independent Lambertian term, so a surface
point has (nearly) the same colour in every frame: warping one frame into another with the true depth
and pose reproduces it up to resampling. Texture detail finer than ~2 pixels is faded out analytically
(anti-aliasing), so small renders are smoother rather than aliased; that fade is the only
view-dependent part.

Pixels: u = column, v = row, centres at integers; depth is the z coordinate in the camera frame (metres).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxdc.data.synth.scene import (LIGHT, ROOM_X, ROOM_Y, ROOM_Z0, ROOM_Z1, Box, Texture, make_scene,
                                    nyu_intrinsics, trajectory)
from jaxdc.errors import InputDataError


@dataclasses.dataclass(frozen=True)
class SyntheticSequence:
    """One rendered sequence of F frames of size H x W.

    rgb: (F,H,W,3) float32 in [0,1]; depth: (F,H,W) float32 metres (z in the camera frame, all valid);
    K: (3,3) float64 pinhole intrinsics (pixel-centre convention); cam_to_world: (F,4,4) float64.
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    cam_to_world: np.ndarray



def _hash01(ix: np.ndarray, iy: np.ndarray, salt: int) -> np.ndarray:
    """Deterministic integer hash of lattice points -> [0,1) (uint64 arithmetic wraps by design)."""
    h = ix.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15) ^ iy.astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)
    h ^= np.uint64((salt * 0x165667B19E3779F9) % 2**64)
    h ^= h >> np.uint64(29)
    h *= np.uint64(0xBF58476D1CE4E5B9)
    h ^= h >> np.uint64(32)
    return (h >> np.uint64(11)).astype(np.float64) / float(2**53)


def _value_noise(a: np.ndarray, b: np.ndarray, salt: int) -> np.ndarray:
    """Smooth value noise in [0,1] on a unit lattice (bilinear with a smoothstep fade)."""
    ia, ib = np.floor(a), np.floor(b)
    fa, fb = a - ia, b - ib
    fa, fb = fa * fa * (3 - 2 * fa), fb * fb * (3 - 2 * fb)
    ia, ib = ia.astype(np.int64), ib.astype(np.int64)
    v00, v10 = _hash01(ia, ib, salt), _hash01(ia + 1, ib, salt)
    v01, v11 = _hash01(ia, ib + 1, salt), _hash01(ia + 1, ib + 1, salt)
    return (v00 * (1 - fa) + v10 * fa) * (1 - fb) + (v01 * (1 - fa) + v11 * fa) * fb


def _fade(period: float, footprint: np.ndarray) -> np.ndarray:
    """Weight of a texture component of `period` metres seen with `footprint` metres per pixel.

    1 where the period spans >= 3 pixels, 0 below 1.5 pixels (about the Nyquist limit): analytic
    anti-aliasing, so small renders stay consistent between views instead of aliasing.
    """
    return np.clip((period / footprint - 1.5) / 1.5, 0.0, 1.0)


def _fbm(a: np.ndarray, b: np.ndarray, frequency: float, salt: int, footprint: np.ndarray,
         octaves: int = 5) -> np.ndarray:
    """Multi-scale value noise in [0,1]: octaves at frequency * 2**k with gain 0.6, unresolved ones -> 0.5."""
    total, norm, amp = np.zeros_like(a), 0.0, 1.0
    for k in range(octaves):
        scale = frequency * 2.0**k
        weight = amp * _fade(1.0 / scale, footprint)
        total += weight * _value_noise(a * scale, b * scale, salt + 7919 * k) + (amp - weight) * 0.5
        norm += amp
        amp *= 0.6
    return total / norm


def _shade_texture(tex: Texture, a: np.ndarray, b: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Albedo (P,3) in [0,1] at surface coordinates a, b (metres), seen at `footprint` metres per pixel."""
    noise = np.clip((_fbm(a, b, tex.frequency, tex.salt, footprint) - 0.5) * 2.5 + 0.5, 0, 1)  # fbm sits near 0.5
    if tex.pattern == 0:  # soft-edged checker (sharp edges would alias)
        s = np.sin(np.pi * a / tex.pattern_size) * np.sin(np.pi * b / tex.pattern_size)
        pattern = np.clip(0.5 + 2.5 * s, 0, 1) * _fade(2 * tex.pattern_size, footprint)
    elif tex.pattern == 1:  # stripes at an angle, wobbled and broken up by the noise (plain stripes have no corners)
        t = a * np.cos(tex.angle) + b * np.sin(tex.angle) + 0.15 * noise
        pattern = (np.clip(0.5 + 2.0 * np.sin(2 * np.pi * t / tex.pattern_size), 0, 1) * (noise > 0.35)
                   * _fade(tex.pattern_size, footprint))
    else:  # blobs: thresholded noise at the pattern scale
        blob = _value_noise(a / tex.pattern_size, b / tex.pattern_size, tex.salt + 17)
        pattern = np.clip((blob - 0.55) * 8.0, 0, 1) * _fade(tex.pattern_size, footprint)
    # spots of two sizes everywhere: blob-like structure at the scales SIFT detects best
    spots = np.maximum(
        np.clip((_value_noise(a / tex.spot_size, b / tex.spot_size, tex.salt + 31) - 0.7) * 10.0, 0, 1)
        * _fade(tex.spot_size, footprint),
        np.clip((_value_noise(a / (3 * tex.spot_size), b / (3 * tex.spot_size), tex.salt + 37) - 0.75) * 10.0, 0, 1)
        * _fade(3 * tex.spot_size, footprint))
    albedo = tex.colours[0] * (1 - noise[:, None]) + tex.colours[1] * noise[:, None]
    albedo = albedo * (1 - 0.7 * pattern[:, None]) + tex.colours[2] * (0.7 * pattern[:, None])
    return albedo * (1 - 0.8 * spots[:, None]) + (1 - tex.colours[2]) * (0.8 * spots[:, None])


# For each axis, the two other axes used as texture coordinates.
_TANGENT_AXES = ((2, 1), (0, 2), (0, 1))


def _intersect_room(origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exit distance t (P,) and plane id 0..5 (axis * 2 + (direction > 0)) of rays from inside the room."""
    lo = np.array([-ROOM_X, -ROOM_Y, ROOM_Z0])
    hi = np.array([ROOM_X, ROOM_Y, ROOM_Z1])
    with np.errstate(divide="ignore", invalid="ignore"):
        t_axes = np.where(dirs > 0, (hi - origin) / dirs, (lo - origin) / dirs)
    t_axes = np.where(np.abs(dirs) < 1e-12, np.inf, t_axes)
    axis = np.argmin(t_axes, axis=1)
    t = np.take_along_axis(t_axes, axis[:, None], axis=1)[:, 0]
    positive = np.take_along_axis(dirs, axis[:, None], axis=1)[:, 0] > 0
    return t, axis * 2 + positive


def _intersect_box(box: Box, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry distance t (P,) (inf on a miss) and hit face id 0..5 (axis * 2 + (normal > 0)), slab method."""
    o = (origin - box.centre) @ box.rotation  # world -> box-local (rotation is orthonormal)
    d = dirs @ box.rotation
    t_near = np.full(len(dirs), -np.inf)
    t_far = np.full(len(dirs), np.inf)
    face = np.zeros(len(dirs), np.int64)
    for axis in range(3):
        da = d[:, axis]
        parallel = np.abs(da) < 1e-12
        with np.errstate(divide="ignore"):
            inv = 1.0 / np.where(parallel, 1.0, da)
        t1, t2 = (-box.half[axis] - o[axis]) * inv, (box.half[axis] - o[axis]) * inv
        lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
        # a ray parallel to the slab is inside it for all t, or never
        inside = abs(o[axis]) <= box.half[axis]
        lo = np.where(parallel, -np.inf if inside else np.inf, lo)
        hi = np.where(parallel, np.inf if inside else -np.inf, hi)
        later = lo > t_near
        t_near = np.where(later, lo, t_near)
        face = np.where(later, axis * 2 + (da < 0), face)  # entry face's outward normal opposes the ray
        t_far = np.minimum(t_far, hi)
    hit = (t_near <= t_far) & (t_near > 1e-6)
    return np.where(hit, t_near, np.inf), face


def _render_frame(pose: np.ndarray, K: np.ndarray, height: int, width: int, boxes: list[Box],
                  textures: list[Texture]) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast one frame: rgb (H,W,3) float32 in [0,1], depth (H,W) float32 metres."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    rays_cam = np.stack([(u.ravel() - K[0, 2]) / K[0, 0], (v.ravel() - K[1, 2]) / K[1, 1],
                         np.ones(height * width)], axis=1)  # z = 1, so ray parameter t = camera depth
    dirs = rays_cam @ pose[:3, :3].T
    origin = pose[:3, 3]
    t, face = _intersect_room(origin, dirs)
    surface = np.zeros_like(face)  # 0 = room (face 0..5 is the plane), k + 1 = box k
    for k, box in enumerate(boxes):
        t_box, face_box = _intersect_box(box, origin, dirs)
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
        ta, tb = _TANGENT_AXES[axis]
        offset = 3.7 * f  # distinct texture patches on the faces of one box
        normal = rotation[:, axis] * normal_sign
        footprint = footprint_base[index] / np.maximum(np.abs(unit_dirs[index] @ normal), 0.25)
        albedo[index] = _shade_texture(tex, local[:, ta] + offset, local[:, tb] - offset, footprint)
        normals[index] = normal
    to_light = LIGHT - points
    to_light /= np.linalg.norm(to_light, axis=1, keepdims=True)
    lambert = np.clip(np.sum(normals * to_light, axis=1), 0, 1)
    rgb = albedo * (0.55 + 0.45 * lambert)[:, None]
    return (np.clip(rgb, 0, 1).reshape(height, width, 3).astype(np.float32),
            t.reshape(height, width).astype(np.float32))


def render_sequence(seed: int, frames: int, height: int, width: int, *, translation_per_frame: float = 0.04,
                    rotation_deg: float = 8.0, K: np.ndarray | None = None) -> SyntheticSequence:
    """Render one scene seen along a smooth trajectory (pure numpy, deterministic in `seed`).

    The camera moves about `translation_per_frame` metres per frame and turns up to `rotation_deg`
    degrees in yaw (half of that in pitch, a quarter in roll) over a long sequence. K (3,3) pixels defaults
    to NYU's half-resolution camera scaled to the image size (`nyu_intrinsics`). Depth is valid (> 0) at every
    pixel. Tiny images (e.g. 24x32) render fast (~10 ms a frame) with smoother textures, since detail
    below ~2 pixels is faded out rather than aliased.
    """
    if frames < 1 or height < 2 or width < 2:
        raise InputDataError("render_sequence", f"need frames >= 1 and an image of at least 2x2, got "
                             f"frames={frames}, height={height}, width={width}")
    rng = np.random.default_rng(seed)
    boxes, textures = make_scene(rng)
    poses = trajectory(rng, frames, translation_per_frame, rotation_deg)
    K = nyu_intrinsics(height, width) if K is None else np.asarray(K, np.float64)
    rgb = np.empty((frames, height, width, 3), np.float32)
    depth = np.empty((frames, height, width), np.float32)
    for k in range(frames):
        rgb[k], depth[k] = _render_frame(poses[k], K, height, width, boxes, textures)
    return SyntheticSequence(rgb=rgb, depth=depth, K=K, cam_to_world=poses)

