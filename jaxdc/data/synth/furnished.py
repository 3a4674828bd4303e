"""The `furnished` scene style: a larger room with furniture made of parts, rendered with supersampled colour.

Scene (`make_furnished_scene`): a room 5-7 m wide with its far wall 6.5-8.5 m away, holding 8-14 items
(`furniture.BUILDERS`: tables and chairs on thin legs, shelves with clutter, lamps on poles, balls, bins,
tilted crates) from 0.5 m in front of the camera path to the far wall, so occlusion edges come with every
depth gap and the floor, walls, leaning backs and tilted crates are seen at slanted and grazing angles.
Textures (`textures.shade_texture`) are chosen so that colour is no depth-edge oracle: some items take
the texture of the floor or far wall behind them (a depth edge with little colour edge), and room planes
carry decals (rugs, posters, paint fields: colour edges with no depth edge); some items and most legs and
poles are dark (where a Kinect-like sensor returns nothing, see `sensor.py`). Shading: one point light
below the ceiling with a mild fall-off, plus ambient light; no shadows, so a surface point keeps its
colour in every view.

Camera (`handheld_trajectory`): smooth translation (a slow drift plus low-frequency sways) with a slow pan
and small random rotation jitter every frame, like a hand-held sensor.

Rendering (`render_furnished_frame`): per pixel, four rays on a 2x2 grid (offsets +-1/4 px) give the
colour as their mean, so occlusion edges, decal edges and box edges are anti-aliased; texture detail
below ~1.5 px of the pixel's footprint is faded out analytically as in the rooms style. The centre ray
gives the depth, so the ground truth is the exact depth of one surface at the pixel centre, never a blend
of two surfaces across an occlusion edge (which would invent points in mid-air). Coordinates and units as in `scene.py`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxdc.data.synth.furniture import BUILDERS, Item
from jaxdc.data.synth.primitives import (TANGENT_AXES, bounding_radius, intersect_part, intersect_room,
                                         surface_coordinates)
from jaxdc.data.synth.scene import Texture, rotation
from jaxdc.data.synth.textures import shade_texture

FLOOR_Y, CEILING_Y, NEAR_WALL_Z = 1.35, -1.25, -1.5  # metres (y points down)
SUBPIXEL_OFFSETS = ((-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25))  # (du, dv) of the colour rays
_CLEAR_Z = 0.3  # metres: every item lies beyond this z; the camera path stays below z = 0.0 (+ sway)
_NEAR_ITEMS = 2  # the first items of a scene stand right in front of the camera path
_PLANES = 6  # room planes x-, x+, y-, y+, z-, z+ (ids axis * 2 + (outward direction > 0))


@dataclasses.dataclass(frozen=True)
class Decal:
    """A rectangle [a0, a1] x [b0, b1] (metres, in a room plane's texture coordinates) with its own texture."""

    bounds: tuple[float, float, float, float]
    texture: int


@dataclasses.dataclass(frozen=True)
class FurnishedScene:
    """A furnished room: bounds lo, hi (3,) metres; items; textures (room planes are 0..5); one decal or
    None per plane; the light's position (3,) metres."""

    lo: np.ndarray
    hi: np.ndarray
    items: tuple[Item, ...]
    textures: tuple[Texture, ...]
    decals: tuple[Decal | None, ...]
    light: np.ndarray


def _texture(rng: np.random.Generator, salt: int, dark: bool) -> Texture:
    """A random texture (as the rooms style's, with smaller patterns); dark: albedos scaled to 5-15 %."""
    colours = rng.uniform(0.05, 0.95, (3, 3))
    colours[2] = np.where(colours[0] > 0.5, colours[2] * 0.4, 0.6 + colours[2] * 0.4)  # pattern contrasts base
    if dark:  # black plastic, dark metal: little light reflected
        colours *= rng.uniform(0.05, 0.15)
    return Texture(colours=colours, frequency=rng.uniform(1.5, 3.0), pattern=int(rng.integers(0, 3)),
                   pattern_size=rng.uniform(0.05, 0.25), angle=rng.uniform(0, np.pi),
                   spot_size=rng.uniform(0.03, 0.06), salt=int(rng.integers(1, 2**31)) + salt)


def _shifted(item: Item, dz: float) -> Item:
    """The item moved by dz metres along z."""
    shift = np.array([0.0, 0.0, dz])
    return Item(tuple(dataclasses.replace(part, centre=part.centre + shift) for part in item.parts),
                item.centre + shift, item.radius)


def make_furnished_scene(rng: np.random.Generator) -> FurnishedScene:
    """Sample a furnished room (module docstring); deterministic in the Generator's state."""
    half_x, far_z = rng.uniform(2.5, 3.5), rng.uniform(6.5, 8.5)
    lo, hi = np.array([-half_x, CEILING_Y, NEAR_WALL_Z]), np.array([half_x, FLOOR_Y, far_z])
    textures = [_texture(rng, k, dark=False) for k in range(_PLANES)]
    decals = []
    for plane in range(_PLANES):
        if rng.random() < 0.6:
            a0, b0 = rng.uniform(-2.0, 1.0, 2)
            a1, b1 = a0 + rng.uniform(0.5, 2.5), b0 + rng.uniform(0.4, 2.0)
            textures.append(_texture(rng, len(textures), dark=rng.random() < 0.15))
            decals.append(Decal((a0, a1, b0, b1), len(textures) - 1))
        else:
            decals.append(None)
    items, footprints = [], []
    for number in range(int(rng.integers(8, 15))):
        builder = BUILDERS[int(rng.choice(len(BUILDERS), p=[0.25, 0.25, 0.15, 0.15, 0.2]))]
        if rng.random() < 0.2:  # camouflage: the texture of the floor (3) or the far wall (5) behind it
            body = 3 if rng.random() < 0.5 else 5
        else:
            textures.append(_texture(rng, len(textures), dark=rng.random() < 0.15))
            body = len(textures) - 1
        textures.append(_texture(rng, len(textures), dark=rng.random() < 0.6))
        trim = len(textures) - 1
        for _attempt in range(10):  # a free spot on the floor, in front of the camera path
            if number < _NEAR_ITEMS:  # right in front of the camera path: clutter at 0.5-1.5 m
                x, z = rng.uniform(-1.0, 1.0), rng.uniform(_CLEAR_Z, 1.2)
            else:  # z biased towards the camera, so that near clutter occludes far clutter
                x, z = rng.uniform(-half_x + 0.4, half_x - 0.4), _CLEAR_Z + (far_z - 0.8) * rng.random() ** 1.5
            if all(np.hypot(x - fx, z - fz) > 0.9 for fx, fz in footprints):
                break
        item = builder(rng, FLOOR_Y, x, z, rng.uniform(-np.pi, np.pi), body, trim)
        reach = max(np.hypot(*(part.centre - (x, 0, z))[[0, 2]]) + bounding_radius(part) for part in item.parts)
        if z - reach < _CLEAR_Z:  # too close to the camera path: move it back (the camera is never inside it)
            item = _shifted(item, _CLEAR_Z + reach - z)
        footprints.append((x, item.centre[2]))
        items.append(item)
    light = np.array([rng.uniform(-1.5, 1.5), CEILING_Y + 0.3, rng.uniform(1.0, 4.0)])
    return FurnishedScene(lo, hi, tuple(items), tuple(textures), tuple(decals), light)


def handheld_trajectory(rng: np.random.Generator, frames: int, translation_per_frame: float,
                        rotation_deg: float) -> np.ndarray:
    """Camera-to-world poses (F,4,4) of a hand-held camera near the room's near end (z in [-1.1, 0.0]).

    Translation: a drift of `translation_per_frame` metres per frame (a random direction in x-z, reversed
    when it would leave the allowed box) plus sways of 1-3 cm at two low frequencies per axis. Rotation:
    a pan of up to `rotation_deg` degrees in yaw (half in pitch, a quarter in roll) changing slowly, plus
    a random jitter of 0.3 degrees (standard deviation) per angle and frame.
    """
    heading = rng.uniform(-np.pi, np.pi)
    velocity = translation_per_frame * np.array([np.cos(heading), 0.0, np.sin(heading)])
    # eye height 1.0-1.3 m (y = 0.05-0.35 above a floor at y = 1.35), below the tallest items
    position = np.array([rng.uniform(-0.8, 0.8), rng.uniform(0.05, 0.35), rng.uniform(-0.9, -0.2)])
    lower, upper = np.array([-1.5, 0.0, -1.1]), np.array([1.5, 0.4, 0.0])
    drift = np.empty((frames, 3))
    for k in range(frames):
        drift[k] = position
        step = position + velocity
        velocity = np.where((step < lower) | (step > upper), -velocity, velocity)  # bounce off the box
        position = position + velocity
    f = np.arange(frames, dtype=np.float64)[:, None]
    sway = sum(rng.uniform(0.01, 0.03, 3) * np.sin(2 * np.pi * f / rng.uniform(6, 30, 3) + rng.uniform(0, 6, 3))
               for _ in range(2))
    pan = np.deg2rad(rotation_deg) * np.array([1.0, 0.5, 0.25]) * np.sin(
        2 * np.pi * f / rng.uniform(20, 60, 3) + rng.uniform(0, 2 * np.pi, 3))
    # looking slightly down (negative pitch) from eye height, as one films a room
    angles = (np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.55, -0.15), 0.0]) + pan
              + np.deg2rad(0.3) * rng.standard_normal((frames, 3)))
    poses = np.tile(np.eye(4), (frames, 1, 1))
    for k in range(frames):
        poses[k, :3, :3] = rotation(*angles[k])
        poses[k, :3, 3] = drift[k] + sway[k]
    return poses


def _cast(scene: FurnishedScene, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit t (P,) and surface id (P,): 0..5 a room plane, 6 + n the n-th part over all items."""
    t, surface = intersect_room(scene.lo, scene.hi, origin, dirs)
    first = _PLANES
    unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)

    def passing(rays: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
        """The rays (indices) whose line passes within `radius` of `centre`: the only ones that can hit."""
        offset = centre - origin
        along = unit[rays] @ offset
        return rays[offset @ offset - along**2 <= radius**2]

    every = np.arange(len(dirs))
    for item in scene.items:
        near = passing(every, item.centre, item.radius)
        for n, part in enumerate(item.parts):
            rays = passing(near, part.centre, bounding_radius(part)) if near.size else near
            if rays.size:
                t_part = intersect_part(part, origin, dirs[rays])[0]
                closer = t_part < t[rays]
                t[rays[closer]] = t_part[closer]
                surface[rays[closer]] = first + n
        first += len(item.parts)
    return t, surface


def _room_albedo(scene: FurnishedScene, plane: int, points: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Albedo (P,3) of hits on room plane `plane`, its decal included."""
    ta, tb = TANGENT_AXES[plane // 2]
    a, b = points[:, ta], points[:, tb]
    albedo = shade_texture(scene.textures[plane], a, b, footprint)
    decal = scene.decals[plane]
    if decal is not None:
        a0, a1, b0, b1 = decal.bounds
        inside = (a >= a0) & (a <= a1) & (b >= b0) & (b <= b1)
        if inside.any():
            albedo[inside] = shade_texture(scene.textures[decal.texture], a[inside], b[inside], footprint[inside])
    return albedo


def _shade(scene: FurnishedScene, origin: np.ndarray, dirs: np.ndarray, t: np.ndarray, surface: np.ndarray,
           focal: float, coloured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Colour (P,3) in [0,1] (0 where `coloured` (P,) bool is False: not needed) and |cos| of the incidence
    angle (P,) of every ray's hit."""
    parts = [part for item in scene.items for part in item.parts]
    points = origin + t[:, None] * dirs
    unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    # metres per pixel along the surface: ray length / focal length, stretched by the angle. The pixel's
    # footprint, not a sub-ray's: texture detail a warp cannot resample (below ~1.5 px) is faded out
    footprint_base = t * np.linalg.norm(dirs, axis=1) / focal
    albedo, normals = np.zeros_like(points), np.zeros_like(points)
    for s in np.unique(surface):
        index = np.flatnonzero(surface == s)
        if s < _PLANES:
            normals[index, s // 2] = -1.0 if s % 2 else 1.0  # room normals point inward
            index = index[coloured[index]]
            footprint = footprint_base[index] / np.maximum(np.abs(unit[index, s // 2]), 0.25)
            albedo[index] = _room_albedo(scene, int(s), points[index], footprint)
            continue
        part = parts[s - _PLANES]
        _, local_point, local_normal = intersect_part(part, origin, dirs[index])
        normals[index] = local_normal @ part.rotation.T
        keep = coloured[index]
        index = index[keep]
        footprint = footprint_base[index] / np.maximum(np.abs(np.sum(unit[index] * normals[index], axis=1)), 0.25)
        a, b = surface_coordinates(part, local_point[keep], local_normal[keep])
        albedo[index] = shade_texture(scene.textures[part.texture], a, b, footprint)
    to_light = scene.light - points
    distance = np.linalg.norm(to_light, axis=1)
    lambert = np.clip(np.sum(normals * to_light, axis=1) / distance, 0, 1)
    light = 0.35 + 0.75 * lambert / (1.0 + (distance / 5.0) ** 2)
    cos_incidence = np.abs(np.sum(normals * unit, axis=1))
    return np.clip(albedo * light[:, None], 0, 1), cos_incidence


def render_furnished_frame(scene: FurnishedScene, pose: np.ndarray, K: np.ndarray, height: int, width: int,
                           supersample: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray-cast one frame: rgb (H,W,3) float32 in [0,1], depth (H,W) float32 metres (the centre ray's), and
    |cos| of the incidence angle at the centre ray (H,W) float32 (1 = facing the camera, 0 = grazing).

    supersample: colour is the mean of the four SUBPIXEL_OFFSETS rays (True) or the centre ray's (False).
    """
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    offsets = ((0.0, 0.0),) + (SUBPIXEL_OFFSETS if supersample else ())
    rays = np.concatenate([np.stack([(u.ravel() + du - K[0, 2]) / K[0, 0], (v.ravel() + dv - K[1, 2]) / K[1, 1],
                                     np.ones(height * width)], axis=1) for du, dv in offsets])
    dirs = rays @ pose[:3, :3].T  # camera z = 1 on every ray, so the parameter t is the camera depth
    origin = pose[:3, 3]
    t, surface = _cast(scene, origin, dirs)
    pixels = height * width
    coloured = np.arange(len(dirs)) >= (pixels if supersample else 0)  # the centre rays' colour is not used
    colour, cos_incidence = _shade(scene, origin, dirs, t, surface, float(np.sqrt(K[0, 0] * K[1, 1])), coloured)
    colour = colour.reshape(len(offsets), pixels, 3)
    rgb = colour[1:].mean(axis=0) if supersample else colour[0]
    return (rgb.reshape(height, width, 3).astype(np.float32), t[:pixels].reshape(height, width).astype(np.float32),
            cos_incidence[:pixels].reshape(height, width).astype(np.float32))
