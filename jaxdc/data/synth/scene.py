"""The random content of a synthetic scene: the room, its boxes, their textures' parameters, the camera path.

A scene is an axis-aligned room (floor, ceiling, four walls) with four to six boxes (most standing
on the floor, some raised), each turned about the vertical axis by its own angle. Coordinates: the
world frame is the OpenCV camera frame of an un-rotated camera (x right, y down, z forward into the
room); cameras look roughly along +z. Lengths are in metres.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxdc.data.nyu import CROP_SHAPE, NYU_CX, NYU_CY, NYU_FX, NYU_FY

# Room bounds (metres): x in [-ROOM_X, ROOM_X], y (down) in [-ROOM_Y, ROOM_Y], z in [ROOM_Z0, ROOM_Z1].
ROOM_X, ROOM_Y, ROOM_Z0, ROOM_Z1 = 2.2, 1.35, -1.5, 4.2
LIGHT = np.array([0.3, -1.1, 1.6])  # point light below the ceiling: shading depends on position only


@dataclasses.dataclass(frozen=True)
class Box:
    """One box of the scene, turned about the vertical axis."""

    centre: np.ndarray  # (3,) world position of the box centre
    half: np.ndarray  # (3,) half extents along its local axes
    rotation: np.ndarray  # (3,3) local-to-world rotation (about the vertical y axis)


@dataclasses.dataclass(frozen=True)
class Texture:
    """The parameters of one surface's procedural texture (evaluated by `textures.shade_texture`)."""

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


def rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Camera-to-world rotation: yaw about y (down), then pitch about x, then roll about z."""
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return ry @ rx @ rz


def make_scene(rng: np.random.Generator) -> tuple[list[Box], list[Texture]]:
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
        boxes.append(Box(centre, half, rotation(rng.uniform(-0.8, 0.8), 0.0, 0.0)))
    textures = []
    for surface in range(6 + len(boxes)):
        colours = rng.uniform(0.05, 0.95, (3, 3))
        colours[2] = np.where(colours[0] > 0.5, colours[2] * 0.4, 0.6 + colours[2] * 0.4)  # pattern contrasts base
        textures.append(Texture(colours=colours, frequency=rng.uniform(1.5, 3.0),
                                 pattern=int(rng.integers(0, 3)), pattern_size=rng.uniform(0.08, 0.25),
                                 angle=rng.uniform(0, np.pi), spot_size=rng.uniform(0.035, 0.06),
                                 salt=int(rng.integers(1, 2**31)) + surface))
    return boxes, textures


def trajectory(rng: np.random.Generator, frames: int, translation_per_frame: float,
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
        poses[k, :3, :3] = rotation(*angles[k])
        poses[k, :3, 3] = position[k]
    return poses
