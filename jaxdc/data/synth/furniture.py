"""Furniture made of parts (boxes, capped cylinders, spheres) for the `furnished` scene style.

Every builder takes the numpy Generator, the floor height `floor_y` (world y of the floor; y points down),
the object's floor position (x, z), its turn about the vertical axis (yaw, radians) and texture ids
(`body` for the main material, `trim` for legs, poles and small items), and returns an `Item`: its parts in
world coordinates and a bounding sphere (so the renderer intersects its parts only with the rays that can
hit it). Sizes are in metres, roughly those of real furniture; legs and poles are 1-3 cm thick.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxdc.data.synth.primitives import BOX, CYLINDER, SPHERE, Part, bounding_radius
from jaxdc.data.synth.scene import rotation


@dataclasses.dataclass(frozen=True)
class Item:
    """One piece of furniture: its parts and the sphere (centre (3,), radius) that bounds them all."""

    parts: tuple[Part, ...]
    centre: np.ndarray
    radius: float


def _item(local: list[tuple[str, tuple, tuple, np.ndarray, int]], floor_y: float, x: float, z: float,
          yaw: float) -> Item:
    """Parts given in the object's frame (origin on the floor, y down, heights negative) -> world Item.

    local: (kind, centre (3,), half (3,), local rotation (3,3), texture id) per part."""
    turn = rotation(yaw, 0.0, 0.0)
    base = np.array([x, floor_y, z])
    parts = tuple(Part(kind, base + turn @ np.asarray(centre, float), np.asarray(half, float), turn @ spin, texture)
                  for kind, centre, half, spin, texture in local)
    centres = np.array([p.centre for p in parts])
    centre = centres.mean(axis=0)
    radius = max(float(np.linalg.norm(p.centre - centre)) + bounding_radius(p) for p in parts)
    return Item(parts, centre, radius)


_UP = np.eye(3)  # parts that are not turned inside their object


def _legs(half_w: float, half_d: float, height: float, inset: float, radius: float, round_legs: bool,
          texture: int) -> list:
    """Four legs from the floor to `height` at the corners of a (2 half_w) x (2 half_d) top, inset."""
    kind = CYLINDER if round_legs else BOX
    half = (radius, height / 2, 0.0) if round_legs else (radius, height / 2, radius)
    return [(kind, (sx * (half_w - inset), -height / 2, sz * (half_d - inset)), half, _UP, texture)
            for sx in (-1, 1) for sz in (-1, 1)]


def table(rng: np.random.Generator, floor_y: float, x: float, z: float, yaw: float, body: int, trim: int) -> Item:
    """A rectangular table on four thin legs, or a round one on a central pole and a base disc."""
    height, thickness = rng.uniform(0.68, 0.78), rng.uniform(0.025, 0.045)
    if rng.random() < 0.3:
        radius = rng.uniform(0.35, 0.6)
        local = [(CYLINDER, (0, -height + thickness / 2, 0), (radius, thickness / 2, 0), _UP, body),
                 (CYLINDER, (0, -height / 2, 0), (rng.uniform(0.02, 0.04), height / 2, 0), _UP, trim),
                 (CYLINDER, (0, -0.015, 0), (rng.uniform(0.2, 0.3), 0.015, 0), _UP, trim)]
        return _item(local, floor_y, x, z, yaw)
    half_w, half_d = rng.uniform(0.35, 0.7), rng.uniform(0.25, 0.45)
    local = [(BOX, (0, -height + thickness / 2, 0), (half_w, thickness / 2, half_d), _UP, body)]
    local += _legs(half_w, half_d, height - thickness, rng.uniform(0.03, 0.08), rng.uniform(0.012, 0.03),
                   rng.random() < 0.5, trim)
    return _item(local, floor_y, x, z, yaw)


def chair(rng: np.random.Generator, floor_y: float, x: float, z: float, yaw: float, body: int, trim: int) -> Item:
    """A seat on four thin legs with a back rest leaning back by 5-18 degrees (a slanted surface)."""
    seat_height, half = rng.uniform(0.42, 0.5), rng.uniform(0.2, 0.25)
    back_height, lean = rng.uniform(0.35, 0.5), np.deg2rad(rng.uniform(5, 18))
    local = [(BOX, (0, -seat_height, 0), (half, 0.02, half), _UP, body)]
    local += _legs(half, half, seat_height - 0.02, 0.02, rng.uniform(0.01, 0.02), rng.random() < 0.6, trim)
    # back rest: a thin board above the seat's back edge (local +z), its top leaning further back
    back_centre = (0, -seat_height - back_height / 2, half + np.sin(lean) * back_height / 2)
    local.append((BOX, back_centre, (half, back_height / 2, 0.015), rotation(0.0, -lean, 0.0), body))
    return _item(local, floor_y, x, z, yaw)


def shelf(rng: np.random.Generator, floor_y: float, x: float, z: float, yaw: float, body: int, trim: int) -> Item:
    """An open shelf (two sides, a back, 3-5 boards) with small boxes, cylinders and balls on the boards."""
    height, half_w, half_d = rng.uniform(1.1, 2.0), rng.uniform(0.3, 0.6), rng.uniform(0.15, 0.2)
    board = 0.012
    local = [(BOX, (sx * half_w, -height / 2, 0), (board, height / 2, half_d), _UP, body) for sx in (-1, 1)]
    local.append((BOX, (0, -height / 2, half_d - board), (half_w, height / 2, board), _UP, body))
    levels = int(rng.integers(3, 6))
    for level in range(levels):
        top = -height * (level + 0.1) / levels  # board heights from near the floor to near the top
        local.append((BOX, (0, top, 0), (half_w, board, half_d), _UP, body))
        for _ in range(int(rng.integers(0, 4))):  # clutter on the board
            size = rng.uniform(0.03, 0.09)
            centre_x, centre_z = rng.uniform(-half_w + 0.1, half_w - 0.1), rng.uniform(-half_d + 0.06, half_d - 0.06)
            kind = (BOX, CYLINDER, SPHERE)[int(rng.integers(0, 3))]
            half = (size, size, size) if kind != CYLINDER else (size, rng.uniform(0.04, 0.12), 0)
            lift = half[1] if kind != SPHERE else size
            local.append((kind, (centre_x, top - board - lift, centre_z), half, _UP, trim))
    return _item(local, floor_y, x, z, yaw)


def lamp(rng: np.random.Generator, floor_y: float, x: float, z: float, yaw: float, body: int, trim: int) -> Item:
    """A floor lamp: a base disc, a pole 1-1.5 cm thick and 1.2-1.7 m tall, a cylindrical or round shade."""
    height = rng.uniform(1.2, 1.7)
    local = [(CYLINDER, (0, -0.015, 0), (rng.uniform(0.12, 0.18), 0.015, 0), _UP, trim),
             (CYLINDER, (0, -height / 2, 0), (rng.uniform(0.01, 0.015), height / 2, 0), _UP, trim)]
    if rng.random() < 0.5:
        shade_half = rng.uniform(0.1, 0.15)
        local.append((CYLINDER, (0, -height - shade_half, 0), (rng.uniform(0.14, 0.22), shade_half, 0), _UP, body))
    else:
        radius = rng.uniform(0.12, 0.2)
        local.append((SPHERE, (0, -height - radius, 0), (radius, 0, 0), _UP, body))
    return _item(local, floor_y, x, z, yaw)


def solid(rng: np.random.Generator, floor_y: float, x: float, z: float, yaw: float, body: int, trim: int) -> Item:
    """One standalone object: a ball, a bin or barrel (cylinder), or a crate tilted against the floor."""
    choice = rng.random()
    if choice < 0.35:
        radius = rng.uniform(0.1, 0.35)
        return _item([(SPHERE, (0, -radius, 0), (radius, 0, 0), _UP, body)], floor_y, x, z, yaw)
    if choice < 0.7:
        radius, half_height = rng.uniform(0.12, 0.3), rng.uniform(0.15, 0.45)
        return _item([(CYLINDER, (0, -half_height, 0), (radius, half_height, 0), _UP, body)], floor_y, x, z, yaw)
    half = rng.uniform(0.12, 0.4, 3)
    tilt = rotation(0.0, rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5))  # slanted faces; it sinks into the floor
    return _item([(BOX, (0, -half[1] * 0.8, 0), tuple(half), tilt, body)], floor_y, x, z, yaw)


BUILDERS = (table, chair, shelf, lamp, solid)  # sampled by the scene in this order of kinds
