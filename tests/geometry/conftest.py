"""Fixtures of the geometry tests: a trace counter for the compile-once checks, random rigid poses."""

from __future__ import annotations

import jax
import numpy as np
import pytest


@pytest.fixture
def assert_compiles_once():
    """Check that jit(fn) traces once for repeated calls with equal shapes but different values.

    Usage: assert_compiles_once(fn, args_a, args_b, static_argnames=...). A Python side effect in the
    traced function counts traces (it runs only while tracing).
    """

    def check(fn, *arg_sets, **jit_kwargs):
        traces = []

        def counted(*args, **kwargs):
            traces.append(1)
            return fn(*args, **kwargs)

        jitted = jax.jit(counted, **jit_kwargs)
        outs = [jax.block_until_ready(jitted(*args)) for args in arg_sets]
        assert len(traces) == 1, f"{fn.__name__} traced {len(traces)} times for {len(arg_sets)} equal-shape calls"
        return outs

    return check


def random_pose(rng: np.random.Generator, max_angle: float, max_translation: float) -> np.ndarray:
    """A random rigid 4x4 float64 (Rodrigues rotation about a random axis, uniform translation)."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(-max_angle, max_angle)
    cross = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    pose = np.eye(4)
    pose[:3, :3] = np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross
    pose[:3, 3] = rng.uniform(-max_translation, max_translation, size=3)
    return pose


@pytest.fixture
def make_pose():
    """`random_pose(rng, max_angle_rad, max_translation_m) -> (4, 4)` float64."""
    return random_pose


def random_intrinsics(rng: np.random.Generator, n: int, height: int, width: int) -> np.ndarray:
    """(n, 3, 3) float32 pinhole intrinsics with focal ~ width and the centre near the image middle."""
    K = np.zeros((n, 3, 3), np.float32)
    K[:, 0, 0] = rng.uniform(0.8, 1.2, n) * width
    K[:, 1, 1] = rng.uniform(0.8, 1.2, n) * width
    K[:, 0, 2] = (width - 1) / 2 + rng.uniform(-2, 2, n)
    K[:, 1, 2] = (height - 1) / 2 + rng.uniform(-2, 2, n)
    K[:, 2, 2] = 1
    return K


@pytest.fixture
def make_intrinsics():
    """`random_intrinsics(rng, n, height, width) -> (n, 3, 3)` float32."""
    return random_intrinsics
