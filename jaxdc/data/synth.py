"""Procedural synthetic RGB-D sequences: exact depth, exact poses, SIFT-friendly textures.

A scene is an axis-aligned room (floor, ceiling, four walls) with four to six boxes (most standing
on the floor, some raised), each turned about the vertical axis by its own angle. Every pixel's ray
is intersected analytically with the room and the boxes (nearest hit wins), so depth is exact at
every pixel centre and every pixel is valid. Surfaces carry procedural textures defined in their own 2-D surface coordinates
(multi-scale value noise mixed with checkers, stripes or blobs, plus spots of two sizes; a palette
per surface), shaded by a view-independent Lambertian term, so a surface point has (nearly) the same
colour in every frame: warping one frame into another with the true depth and pose reproduces it up
to resampling. Texture detail finer than ~2 pixels is faded out analytically (anti-aliasing), so
small renders are smoother rather than aliased; that fade is the only view-dependent part.

Coordinates: the world frame is the OpenCV camera frame of an un-rotated camera (x right, y down,
z forward into the room); cameras look roughly along +z. Pixels: u = column, v = row, centres at
integers; depth is the z coordinate in the camera frame (metres).

Dataset layout written by `render_dataset` (the VOID layout of DESIGN.md, one root for all densities):

    <root>/data/<seq>/image/<ts>.png                      8-bit RGB
    <root>/data/<seq>/ground_truth/<ts>.png               16-bit, metres * 256, 0 = invalid (all valid here)
    <root>/data/<seq>/sparse_depth/<ts>.png               16-bit, default variant = uniform_500
    <root>/data/<seq>/validity_map/<ts>.png               16-bit, 256 where sparse depth is valid, else 0
    <root>/data/<seq>/sparse_depth_<variant>/<ts>.png     the other variants (see SPARSE_VARIANTS)
    <root>/data/<seq>/validity_map_<variant>/<ts>.png
    <root>/data/<seq>/absolute_pose/<ts>.txt              4x4 camera-to-world
    <root>/data/<seq>/K.txt                               3x3 intrinsics
    <root>/{train,test}_{image,sparse_depth,validity_map,ground_truth,intrinsics}.txt
    <root>/{train,test}_{sparse_depth,validity_map}_<variant>.txt

`<seq>` is `scene_NNN`, `<ts>` the zero-padded frame number (`000000`). List files hold one path per
line relative to `<root>`; the lists of one split are parallel (line k of each names frame k), and
intrinsics lines point at the sequence's K.txt. The plain `sparse_depth`/`validity_map` lists are the
default variant; `<split>_sparse_depth_uniform_500.txt` names the same files. A reader picks a variant
by name with `variant_list_name(split, kind, variant)`. Test scenes are the last `test_scenes` scenes.
"""

from __future__ import annotations

import dataclasses
import os

import cv2
import numpy as np

from jaxdc.data import sparse as sparse_sampling
from jaxdc.data.io import DEPTH_SCALE
from jaxdc.data.nyu import CROP_SHAPE, NYU_CX, NYU_CY, NYU_FX, NYU_FY
from jaxdc.errors import InputDataError

# variant name -> (sampler, number of points); "uniform" = sparse.sample_uniform, "features" = sparse.sample_features.
SPARSE_VARIANTS: dict[str, tuple[str, int]] = {
    "uniform_200": ("uniform", 200),
    "uniform_500": ("uniform", 500),
    "uniform_800": ("uniform", 800),
    "features_150": ("features", 150),
    "features_500": ("features", 500),
    "features_1500": ("features", 1500),
}
DEFAULT_VARIANT = "uniform_500"  # stored in the plain sparse_depth/ and validity_map/ folders

VALIDITY_VALUE = 256  # VOID validity maps hold 0 or 256

# Room bounds (metres): x in [-ROOM_X, ROOM_X], y (down) in [-ROOM_Y, ROOM_Y], z in [ROOM_Z0, ROOM_Z1].
ROOM_X, ROOM_Y, ROOM_Z0, ROOM_Z1 = 2.2, 1.35, -1.5, 4.2
LIGHT = np.array([0.3, -1.1, 1.6])  # point light below the ceiling: shading depends on position only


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


@dataclasses.dataclass(frozen=True)
class _Box:
    centre: np.ndarray  # (3,) world position of the box centre
    half: np.ndarray  # (3,) half extents along its local axes
    rotation: np.ndarray  # (3,3) local-to-world rotation (about the vertical y axis)


@dataclasses.dataclass(frozen=True)
class _Texture:
    colours: np.ndarray  # (3,3) three RGB albedos mixed by noise and pattern
    frequency: float  # base frequency of the value noise (cycles per metre)
    pattern: int  # 0 checker, 1 stripes, 2 blobs
    pattern_size: float  # checker cell / stripe period / blob scale (metres)
    angle: float  # stripe orientation (radians)
    spot_size: float  # lattice size of the small spots (metres); larger spots use 3x
    salt: int  # hash salt: a different noise field per surface


def nyu_intrinsics(height: int, width: int) -> np.ndarray:
    """NYU's half-resolution K (for the 228x304 crop) scaled to (height, width), pixel-centre convention.

    Returns (3,3) float64 in pixels (float64 from the protocol's decimal numbers, not nyu.NYU_K's float32).
    """
    sx, sy = width / CROP_SHAPE[1], height / CROP_SHAPE[0]
    return np.array([[NYU_FX * sx, 0.0, (NYU_CX + 0.5) * sx - 0.5],
                     [0.0, NYU_FY * sy, (NYU_CY + 0.5) * sy - 0.5],
                     [0.0, 0.0, 1.0]])


def _rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Camera-to-world rotation: yaw about y (down), then pitch about x, then roll about z."""
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return ry @ rx @ rz


def _make_scene(rng: np.random.Generator) -> tuple[list[_Box], list[_Texture]]:
    """Boxes (most on the floor) at z 1.2-4.2 m, in front of the trajectory, and one texture per surface.

    Surfaces 0..5 are the room planes (x-, x+, y-, y+, z-, z+), then one per box (its six faces share
    the texture, each face offset in texture space).
    """
    boxes = []
    for _ in range(int(rng.integers(4, 7))):
        half = np.array([rng.uniform(0.15, 0.5), rng.uniform(0.15, 0.6), rng.uniform(0.15, 0.5)])
        radius = float(np.hypot(half[0], half[2]))
        centre = np.array([rng.uniform(-ROOM_X + radius, ROOM_X - radius),
                           ROOM_Y - half[1] - (0.0 if rng.random() < 0.7 else rng.uniform(0.0, 0.6)),
                           rng.uniform(1.2 + radius, ROOM_Z1 - radius)])
        boxes.append(_Box(centre, half, _rotation(rng.uniform(-0.8, 0.8), 0.0, 0.0)))
    textures = []
    for surface in range(6 + len(boxes)):
        colours = rng.uniform(0.05, 0.95, (3, 3))
        colours[2] = np.where(colours[0] > 0.5, colours[2] * 0.4, 0.6 + colours[2] * 0.4)  # pattern contrasts base
        textures.append(_Texture(colours=colours, frequency=rng.uniform(1.5, 3.0),
                                 pattern=int(rng.integers(0, 3)), pattern_size=rng.uniform(0.08, 0.25),
                                 angle=rng.uniform(0, np.pi), spot_size=rng.uniform(0.035, 0.06),
                                 salt=int(rng.integers(1, 2**31)) + surface))
    return boxes, textures


def _trajectory(rng: np.random.Generator, frames: int, translation_per_frame: float,
                rotation_deg: float) -> np.ndarray:
    """Smooth bounded camera-to-world poses (F,4,4): an ellipse in x-z with a vertical bob, sinusoidal angles.

    The camera runs along an ellipse (semi-axes 0.5-0.9 m across, 0.25-0.45 m in depth) at a constant
    angular rate, so it never stops: it moves about `translation_per_frame` metres per frame (between
    0.4x and 1.6x of it), stays between z = -0.65 and 0.25 (in front of the boxes) and never leaves
    the room, however long the sequence.
    """
    f = np.arange(frames, dtype=np.float64)
    radius_x, radius_z = rng.uniform(0.5, 0.9), rng.uniform(0.25, 0.45)
    rate = translation_per_frame / (0.5 * (radius_x + radius_z)) * rng.choice([-1.0, 1.0])
    theta = rng.uniform(0, 2 * np.pi) + rate * f
    position = np.stack([rng.uniform(-0.4, 0.4) + radius_x * np.cos(theta),
                         rng.uniform(-0.2, 0.1) + rng.uniform(0.05, 0.15) * np.sin(1.7 * theta + rng.uniform(0, 6)),
                         -0.2 + radius_z * np.sin(theta)], axis=1)
    angle_amp = np.deg2rad(rotation_deg) * np.array([1.0, 0.5, 0.25])
    angle_phase = rng.uniform(0, 2 * np.pi, 3)
    angle_base = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.05, 0.1), 0.0])
    angles = angle_base + angle_amp * np.sin(0.7 * np.abs(rate) * f[:, None] + angle_phase)
    poses = np.tile(np.eye(4), (frames, 1, 1))
    for k in range(frames):
        poses[k, :3, :3] = _rotation(*angles[k])
        poses[k, :3, 3] = position[k]
    return poses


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


def _shade_texture(tex: _Texture, a: np.ndarray, b: np.ndarray, footprint: np.ndarray) -> np.ndarray:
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


def _intersect_box(box: _Box, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def _render_frame(pose: np.ndarray, K: np.ndarray, height: int, width: int, boxes: list[_Box],
                  textures: list[_Texture]) -> tuple[np.ndarray, np.ndarray]:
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
    boxes, textures = _make_scene(rng)
    poses = _trajectory(rng, frames, translation_per_frame, rotation_deg)
    K = nyu_intrinsics(height, width) if K is None else np.asarray(K, np.float64)
    rgb = np.empty((frames, height, width, 3), np.float32)
    depth = np.empty((frames, height, width), np.float32)
    for k in range(frames):
        rgb[k], depth[k] = _render_frame(poses[k], K, height, width, boxes, textures)
    return SyntheticSequence(rgb=rgb, depth=depth, K=K, cam_to_world=poses)


def variant_list_name(split: str, kind: str, variant: str | None = None) -> str:
    """Name of a list file at the dataset root, e.g. ("test", "sparse_depth", "features_500")
    -> "test_sparse_depth_features_500.txt"; variant None -> the plain (default-variant) list."""
    if variant is not None and variant not in SPARSE_VARIANTS:
        raise InputDataError("sparse variant", f"unknown variant {variant!r}; known: {sorted(SPARSE_VARIANTS)}")
    return f"{split}_{kind}.txt" if variant is None else f"{split}_{kind}_{variant}.txt"


def _variant_folders(variant: str) -> tuple[str, str]:
    """(sparse depth folder, validity folder) of a variant inside data/<seq>/."""
    if variant == DEFAULT_VARIANT:
        return "sparse_depth", "validity_map"
    return f"sparse_depth_{variant}", f"validity_map_{variant}"


def _write_png(path: str, image: np.ndarray) -> None:
    if not cv2.imwrite(path, image):
        raise InputDataError(path, "cv2.imwrite could not write the PNG")


def _write_matrix(path: str, matrix: np.ndarray) -> None:
    """A matrix as text, one row per line, with enough digits to round-trip float64 exactly."""
    with open(path, "w") as f:
        for row in matrix:
            f.write(" ".join(f"{x:.17g}" for x in row) + "\n")


def scene_seed(seed: int, scene: int) -> int:
    """The `render_sequence` seed of scene number `scene` in a dataset rendered with `seed`."""
    return int(np.random.SeedSequence((seed, scene)).generate_state(1)[0])


def default_test_scenes(scenes: int) -> int:
    """About a quarter of the scenes, at least one when there are two or more (one scene: train only)."""
    return 0 if scenes < 2 else max(1, round(scenes / 4))


# (kind, variant) of every list file of a split; variant None = the plain list (default variant for sparse).
_LIST_KEYS = ([(kind, None) for kind in ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics")]
              + [(kind, variant) for kind in ("sparse_depth", "validity_map") for variant in SPARSE_VARIANTS])


def _write_frame(seq_dir: str, rel: str, ts: str, rgb: np.ndarray, depth: np.ndarray, pose: np.ndarray,
                 seeds: tuple[int, int, int]) -> dict[tuple[str, str | None], str]:
    """Write one frame's image, ground truth, pose and sparse variants; return (kind, variant) -> path.

    rgb (H,W,3) float32 [0,1], depth (H,W) float32 metres, pose (4,4) camera-to-world;
    seeds = (dataset seed, scene, frame) seed the sparse draws; paths are relative to the dataset root.
    """
    rgb8 = np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)
    gt16 = np.clip(np.round(depth * DEPTH_SCALE), 0, 65535).astype(np.uint16)
    gt = gt16.astype(np.float32) / DEPTH_SCALE
    _write_png(os.path.join(seq_dir, "image", f"{ts}.png"), rgb8[..., ::-1])  # cv2 writes BGR
    _write_png(os.path.join(seq_dir, "ground_truth", f"{ts}.png"), gt16)
    _write_matrix(os.path.join(seq_dir, "absolute_pose", f"{ts}.txt"), pose)
    entries = {("image", None): f"{rel}/image/{ts}.png", ("ground_truth", None): f"{rel}/ground_truth/{ts}.png",
               ("intrinsics", None): f"{rel}/K.txt"}
    for variant_id, (variant, (sampler, count)) in enumerate(SPARSE_VARIANTS.items()):
        rng = np.random.default_rng(np.random.SeedSequence(seeds + (variant_id,)))
        source = f"{rel}/{ts}"
        if sampler == "uniform":
            sparse = sparse_sampling.sample_uniform(gt, count, rng, source=source)
        else:
            sparse = sparse_sampling.sample_features(rgb8, gt, count, rng, source=source)
        sparse16 = np.round(sparse * DEPTH_SCALE).astype(np.uint16)
        validity16 = np.where(sparse16 > 0, VALIDITY_VALUE, 0).astype(np.uint16)
        sparse_dir, validity_dir = _variant_folders(variant)
        _write_png(os.path.join(seq_dir, sparse_dir, f"{ts}.png"), sparse16)
        _write_png(os.path.join(seq_dir, validity_dir, f"{ts}.png"), validity16)
        entries[("sparse_depth", variant)] = f"{rel}/{sparse_dir}/{ts}.png"
        entries[("validity_map", variant)] = f"{rel}/{validity_dir}/{ts}.png"
    entries[("sparse_depth", None)] = entries[("sparse_depth", DEFAULT_VARIANT)]
    entries[("validity_map", None)] = entries[("validity_map", DEFAULT_VARIANT)]
    return entries


def render_dataset(out: str | os.PathLike, scenes: int, frames: int, height: int, width: int, seed: int,
                   test_scenes: int | None = None) -> str:
    """Render `scenes` sequences of `frames` frames and write them in the VOID layout (module docstring).

    Scene k is rendered with `scene_seed(seed, k)`; every sparse map draws from a Generator seeded by
    (seed, scene, frame, variant), so the output is byte-identical for the same arguments. Sparse
    samples are taken from the 16-bit-quantised ground truth, so sparse and ground-truth PNGs agree
    exactly at sampled pixels. The last `test_scenes` scenes (default `default_test_scenes`) form the
    test split. Existing files under `out` are overwritten, others left alone. Returns `out` as a str.
    """
    if scenes < 1 or frames < 1:
        raise InputDataError("render_dataset", f"need scenes >= 1 and frames >= 1, got {scenes} and {frames}")
    test_scenes = default_test_scenes(scenes) if test_scenes is None else test_scenes
    if not 0 <= test_scenes <= scenes:
        raise InputDataError("render_dataset", f"test_scenes must be in [0, {scenes}], got {test_scenes}")
    root = os.fspath(out)
    lists = {(split, key): [] for split in ("train", "test") for key in _LIST_KEYS}
    for scene in range(scenes):
        split = "train" if scene < scenes - test_scenes else "test"
        rel = f"data/scene_{scene:03d}"
        seq_dir = os.path.join(root, *rel.split("/"))
        for folder in ["image", "ground_truth", "absolute_pose"] + [
                name for variant in SPARSE_VARIANTS for name in _variant_folders(variant)]:
            os.makedirs(os.path.join(seq_dir, folder), exist_ok=True)
        sequence = render_sequence(scene_seed(seed, scene), frames, height, width)
        _write_matrix(os.path.join(seq_dir, "K.txt"), sequence.K)
        for k in range(frames):
            entries = _write_frame(seq_dir, rel, f"{k:06d}", sequence.rgb[k], sequence.depth[k],
                                   sequence.cam_to_world[k], (seed, scene, k))
            for key, path in entries.items():
                lists[(split, key)].append(path)
    for (split, (kind, variant)), lines in lists.items():
        with open(os.path.join(root, variant_list_name(split, kind, variant)), "w") as f:
            f.write("".join(line + "\n" for line in lines))
    return root
