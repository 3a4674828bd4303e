"""Analytic ray intersection of the renderer's primitives: room (inside of a box), box, cylinder, sphere.

All functions are vectorised over P rays that share one origin (a pinhole camera): origin (3,) and
dirs (P,3) in world coordinates (metres; dirs need not be unit length, t is in units of dirs). A miss is
t = inf. Boxes, cylinders and spheres are solids placed by a centre (3,) and a local-to-world rotation
(3,3): a box has half extents `half` (3,) along its local axes; a cylinder's axis is its local y axis,
radius half[0], half height half[1] (capped at both ends); a sphere has radius half[0].
"""

from __future__ import annotations

import dataclasses

import numpy as np

_EPS_T = 1e-6  # hits closer than this to the origin are ignored (the camera is never inside a solid)

BOX, CYLINDER, SPHERE = "box", "cylinder", "sphere"


@dataclasses.dataclass(frozen=True)
class Part:
    """One solid of a furnished scene: a box, a capped cylinder or a sphere (module docstring)."""

    kind: str  # BOX, CYLINDER or SPHERE
    centre: np.ndarray  # (3,) world position (metres)
    half: np.ndarray  # (3,) box half extents; cylinder (radius, half height, unused); sphere (radius, ...)
    rotation: np.ndarray  # (3,3) local-to-world
    texture: int  # index into the scene's textures


def bounding_radius(part: Part) -> float:
    """Distance (metres) from a part's centre to its farthest point."""
    if part.kind == BOX:
        return float(np.linalg.norm(part.half))
    if part.kind == CYLINDER:
        return float(np.hypot(part.half[0], part.half[1]))
    return float(part.half[0])


def intersect_room(lo: np.ndarray, hi: np.ndarray, origin: np.ndarray,
                   dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exit distance t (P,) and plane id 0..5 (axis * 2 + (direction > 0)) of rays from inside the
    axis-aligned room [lo, hi] (each (3,) metres)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_axes = np.where(dirs > 0, (hi - origin) / dirs, (lo - origin) / dirs)
    t_axes = np.where(np.abs(dirs) < 1e-12, np.inf, t_axes)
    axis = np.argmin(t_axes, axis=1)
    t = np.take_along_axis(t_axes, axis[:, None], axis=1)[:, 0]
    positive = np.take_along_axis(dirs, axis[:, None], axis=1)[:, 0] > 0
    return t, axis * 2 + positive


def intersect_box(box, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry distance t (P,) (inf on a miss) and hit face id 0..5 (axis * 2 + (normal > 0)), slab method.

    `box` is anything with centre (3,), half (3,) and rotation (3,3) (scene.Box or a BOX Part)."""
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
    hit = (t_near <= t_far) & (t_near > _EPS_T)
    return np.where(hit, t_near, np.inf), face


def _cylinder_local(o: np.ndarray, d: np.ndarray, radius: float, half_height: float) -> tuple[np.ndarray, np.ndarray]:
    """Entry t (P,) and local normal (P,3) of rays o (3,) + t d (P,3) with the capped cylinder about local y."""
    a = d[:, 0] ** 2 + d[:, 2] ** 2
    b = 2.0 * (o[0] * d[:, 0] + o[2] * d[:, 2])
    c = o[0] ** 2 + o[2] ** 2 - radius**2
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2.0 * a)  # the nearer root: entering the infinite cylinder
        y_side = o[1] + t_side * d[:, 1]
        side_ok = (disc >= 0) & (a > 1e-18) & (t_side > _EPS_T) & (np.abs(y_side) <= half_height)
        # caps: the plane y = -h or y = +h that the ray meets first, inside the disc
        cap_y = np.where(d[:, 1] > 0, -half_height, half_height)
        t_cap = (cap_y - o[1]) / d[:, 1]
        x_cap, z_cap = o[0] + t_cap * d[:, 0], o[2] + t_cap * d[:, 2]
    cap_ok = (np.abs(d[:, 1]) > 1e-18) & (t_cap > _EPS_T) & (x_cap**2 + z_cap**2 <= radius**2)
    t_side = np.where(side_ok, t_side, np.inf)
    t_cap = np.where(cap_ok, t_cap, np.inf)
    use_cap = t_cap < t_side
    t = np.minimum(t_side, t_cap)
    hit = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    side_normal = np.stack([hit[:, 0], np.zeros(len(d)), hit[:, 2]], axis=1) / radius
    cap_normal = np.zeros_like(hit)
    cap_normal[:, 1] = np.sign(cap_y)
    return t, np.where(use_cap[:, None], cap_normal, side_normal)


def _sphere_local(o: np.ndarray, d: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Entry t (P,) and local normal (P,3) of rays o (3,) + t d (P,3) with the sphere of `radius` at 0."""
    a = np.sum(d * d, axis=1)
    b = 2.0 * (d @ o)
    c = float(o @ o) - radius**2
    disc = b * b - 4.0 * a * c
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2.0 * a)
    t = np.where((disc >= 0) & (t > _EPS_T), t, np.inf)
    hit = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    return t, hit / radius


def intersect_part(part: Part, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Entry distance t (P,) (inf on a miss), hit point (P,3) and outward unit normal (P,3), both in the
    part's local frame (meaningless where t is inf)."""
    o = (origin - part.centre) @ part.rotation
    d = dirs @ part.rotation
    if part.kind == BOX:
        t, face = intersect_box(part, origin, dirs)
        normal = np.zeros((len(d), 3))
        normal[np.arange(len(d)), face // 2] = np.where(face % 2 == 1, 1.0, -1.0)
    elif part.kind == CYLINDER:
        t, normal = _cylinder_local(o, d, float(part.half[0]), float(part.half[1]))
    elif part.kind == SPHERE:
        t, normal = _sphere_local(o, d, float(part.half[0]))
    else:
        raise ValueError(f"unknown part kind {part.kind!r}")
    return t, o + np.where(np.isfinite(t), t, 0.0)[:, None] * d, normal


# For each axis, the two other axes used as texture coordinates on a face across it.
TANGENT_AXES = ((2, 1), (0, 2), (0, 1))


def surface_coordinates(part: Part, point: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Texture coordinates (a, b) (P,) metres on a part's surface, from local hit points and normals (P,3).

    Box faces and cylinder caps: the two local axes across the face, each face offset in texture space
    so that a box's faces differ; cylinder sides and spheres: arc length around local y, and height, so
    their textures wrap around (with one seam: a texture edge with no depth edge)."""
    rows = np.arange(len(point))
    axis = np.argmax(np.abs(normal), axis=1)
    tangent = np.array(TANGENT_AXES)[axis]
    offset = 3.7 * (axis * 2 + (normal[rows, axis] > 0))
    a, b = point[rows, tangent[:, 0]] + offset, point[rows, tangent[:, 1]] - offset
    if part.kind == BOX:
        return a, b
    around = float(part.half[0]) * np.arctan2(point[:, 0], point[:, 2])
    curved = axis != 1 if part.kind == CYLINDER else np.ones(len(point), bool)
    return np.where(curved, around, a), np.where(curved, point[:, 1], b)
