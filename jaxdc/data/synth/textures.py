"""Procedural textures: multi-scale value noise mixed with checkers, stripes or blobs, plus spots of two sizes.

A texture is evaluated in a surface's own 2-D coordinates (metres), so a surface point has the same albedo
in every view. Detail finer than ~2 pixels is faded out analytically (`fade`), given each pixel's footprint
on the surface (metres per pixel), so small renders are smoother rather than aliased.
"""

from __future__ import annotations

import numpy as np

from jaxdc.data.synth.scene import Texture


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


def fade(period: float, footprint: np.ndarray) -> np.ndarray:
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
        weight = amp * fade(1.0 / scale, footprint)
        total += weight * _value_noise(a * scale, b * scale, salt + 7919 * k) + (amp - weight) * 0.5
        norm += amp
        amp *= 0.6
    return total / norm


def shade_texture(tex: Texture, a: np.ndarray, b: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Albedo (P,3) in [0,1] at surface coordinates a, b (metres), seen at `footprint` metres per pixel."""
    noise = np.clip((_fbm(a, b, tex.frequency, tex.salt, footprint) - 0.5) * 2.5 + 0.5, 0, 1)  # fbm sits near 0.5
    if tex.pattern == 0:  # soft-edged checker (sharp edges would alias)
        s = np.sin(np.pi * a / tex.pattern_size) * np.sin(np.pi * b / tex.pattern_size)
        pattern = np.clip(0.5 + 2.5 * s, 0, 1) * fade(2 * tex.pattern_size, footprint)
    elif tex.pattern == 1:  # stripes at an angle, wobbled and broken up by the noise (plain stripes have no corners)
        t = a * np.cos(tex.angle) + b * np.sin(tex.angle) + 0.15 * noise
        pattern = (np.clip(0.5 + 2.0 * np.sin(2 * np.pi * t / tex.pattern_size), 0, 1) * (noise > 0.35)
                   * fade(tex.pattern_size, footprint))
    else:  # blobs: thresholded noise at the pattern scale
        blob = _value_noise(a / tex.pattern_size, b / tex.pattern_size, tex.salt + 17)
        pattern = np.clip((blob - 0.55) * 8.0, 0, 1) * fade(tex.pattern_size, footprint)
    # spots of two sizes everywhere: blob-like structure at the scales SIFT detects best
    spots = np.maximum(
        np.clip((_value_noise(a / tex.spot_size, b / tex.spot_size, tex.salt + 31) - 0.7) * 10.0, 0, 1)
        * fade(tex.spot_size, footprint),
        np.clip((_value_noise(a / (3 * tex.spot_size), b / (3 * tex.spot_size), tex.salt + 37) - 0.75) * 10.0, 0, 1)
        * fade(3 * tex.spot_size, footprint))
    albedo = tex.colours[0] * (1 - noise[:, None]) + tex.colours[1] * noise[:, None]
    albedo = albedo * (1 - 0.7 * pattern[:, None]) + tex.colours[2] * (0.7 * pattern[:, None])
    return albedo * (1 - 0.8 * spots[:, None]) + (1 - tex.colours[2]) * (0.8 * spots[:, None])
