"""Ray intersection of the renderer's primitives against hand computations (hits at known depths, misses)."""

from __future__ import annotations

import numpy as np
import pytest

from jaxdc.data.synth import primitives
from jaxdc.data.synth.scene import rotation

ORIGIN = np.zeros(3)


def _part(kind, centre, half, turn=np.eye(3)):
    return primitives.Part(kind, np.asarray(centre, float), np.asarray(half, float), turn, texture=0)


def test_cylinder_side_cap_and_miss():
    # axis along world y through (0, 0, 3), radius 0.5, half height 1: the ray along +z enters the side at
    # z = 2.5; the ray along (0.1, 0, 1) meets x^2 + (z-3)^2 = 0.25 at the smaller t of
    # (0.1 t)^2 + (t-3)^2 = 0.25.
    cylinder = _part(primitives.CYLINDER, [0, 0, 3], [0.5, 1.0, 0])
    dirs = np.array([[0, 0, 1.0], [0.1, 0, 1.0], [0.5, 0, 1.0], [0, 0.5, 1.0], [0, 1.0, 1.0]])
    t, point, normal = primitives.intersect_part(cylinder, ORIGIN, dirs)
    roots = np.roots([0.01 + 1, -6, 9 - 0.25]).real
    np.testing.assert_allclose(t[:2], [2.5, roots.min()], rtol=1e-12)
    np.testing.assert_allclose(normal[0], [0, 0, -1], atol=1e-12)  # local frame = world frame here
    assert np.isinf(t[2])  # passes beside it: (0.5 t)^2 + (t-3)^2 = 0.25 has no real root
    assert 6**2 - 4 * 1.25 * 8.75 < 0
    # (0, 0.5, 1) reaches y = 1 at z = 2, outside the disc: it passes over the top (miss) ...
    assert np.isinf(t[3])
    # ... while a ray from above the cap hits it: origin (0, -2, 3) straight down (+y) meets y = -1 at t = 1
    t_cap, _, normal_cap = primitives.intersect_part(cylinder, np.array([0, -2.0, 3]), np.array([[0, 1.0, 0]]))
    np.testing.assert_allclose(t_cap, [1.0])
    np.testing.assert_allclose(normal_cap[0], [0, -1, 0])
    assert np.isinf(t[4])  # reaches y = 1 at z = 1, far outside the disc


def test_turned_cylinder_is_hit_in_its_own_frame():
    # a cylinder lying along world x (local y turned by 90 deg about z): the ray along +z meets it at z = 2.8
    lying = _part(primitives.CYLINDER, [0, 0, 3], [0.2, 1.0, 0], rotation(0.0, 0.0, np.pi / 2))
    t, _, _ = primitives.intersect_part(lying, ORIGIN, np.array([[0, 0, 1.0], [0.9 / 3, 0, 1.0], [1.2 / 3, 0, 1.0]]))
    np.testing.assert_allclose(t[:2], [2.8, 2.8], rtol=1e-12)
    assert np.isinf(t[2])  # beyond the end: x = 1.12 > 1 at z = 2.8, and its end cap is met at z = 2.5, outside


def test_sphere_hit_depth_normal_and_miss():
    # sphere of radius 1 at (0, 0, 4): the axis ray enters at z = 3; the ray at angle a with sin a = 0.5 / 4
    # from the centre direction meets it at t = 4 cos a - sqrt(1 - 16 sin^2 a).
    sphere = _part(primitives.SPHERE, [0, 0, 4], [1.0, 0, 0])
    angle = np.arcsin(0.5 / 4)
    dirs = np.array([[0, 0, 1.0], [np.sin(angle), 0, np.cos(angle)], [0.3, 0, 1.0]])
    t, point, normal = primitives.intersect_part(sphere, ORIGIN, dirs)
    np.testing.assert_allclose(t[:2], [3.0, 4 * np.cos(angle) - np.sqrt(1 - 16 * np.sin(angle) ** 2)], rtol=1e-12)
    np.testing.assert_allclose(normal[0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(normal[:2], axis=1), 1.0, rtol=1e-12)
    assert np.isinf(t[2])  # the ray's closest approach 4 * 0.3 / sqrt(1.09) = 1.15 m > 1 m
    assert 4 * 0.3 / np.sqrt(1.09) > 1


@pytest.mark.parametrize("kind", [primitives.BOX, primitives.CYLINDER, primitives.SPHERE])
def test_solids_behind_the_camera_are_missed(kind):
    solid = _part(kind, [0, 0, -3], [0.5, 0.5, 0.5])
    t, _, _ = primitives.intersect_part(solid, ORIGIN, np.array([[0, 0, 1.0]]))
    assert np.isinf(t[0])
    t_front, _, _ = primitives.intersect_part(solid, ORIGIN, np.array([[0, 0, -1.0]]))  # control: facing it
    np.testing.assert_allclose(t_front, [2.5])


def test_box_part_normal_and_surface_coordinates():
    box = _part(primitives.BOX, [0, 0, 2], [0.5, 0.5, 0.5])
    t, point, normal = primitives.intersect_part(box, ORIGIN, np.array([[0.1, 0.05, 1.0]]))
    np.testing.assert_allclose(t, [1.5])
    np.testing.assert_allclose(normal, [[0, 0, -1]])
    a, b = primitives.surface_coordinates(box, point, normal)
    # face across z with negative normal: id 4, texture offset 3.7 * 4, coordinates (x, y) of the hit point
    np.testing.assert_allclose([a[0], b[0]], [0.15 + 14.8, 0.075 - 14.8])
