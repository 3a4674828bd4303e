"""A Kinect-like depth sensor applied to rendered depth: noise that grows with depth, and holes.

Noise: Gaussian along the ray with standard deviation sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 metres, a
published fit of the first Kinect's axial noise (about 1.5 mm at 0.8 m, 6 mm at 2 m, 2.5 cm at 4 m; this
renderer extrapolates it to 8 m, about 11 cm). Holes (depth 0, no value): outside the working range
[MIN_RANGE, MAX_RANGE] metres, where the surface is seen at a grazing angle (|cos| of the angle between
the ray and the normal below GRAZING_COS, about 78 degrees), and on dark surfaces (pixel luminance below
DARK_LUMINANCE on [0, 1]), which return too little of the projected infrared pattern.
"""

from __future__ import annotations

import numpy as np

MIN_RANGE, MAX_RANGE = 0.5, 10.0  # metres: the Kinect's working range
GRAZING_COS = 0.2  # |cos(incidence)| below this: no return
DARK_LUMINANCE = 0.06  # Rec. 601 luminance of the rendered colour below this: no return


def noise_sigma(depth: np.ndarray) -> np.ndarray:
    """Standard deviation (metres) of the sensor's depth noise at depth (metres), same shape."""
    return 0.0012 + 0.0019 * (depth - 0.4) ** 2


def sensor_holes(depth: np.ndarray, cos_incidence: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """Where the sensor returns nothing: bool (H,W) from depth (H,W) metres, |cos| of the incidence angle
    (H,W) and colour rgb (H,W,3) in [0,1]."""
    luminance = rgb @ np.array([0.299, 0.587, 0.114])
    return ((depth < MIN_RANGE) | (depth > MAX_RANGE) | (cos_incidence < GRAZING_COS)
            | (luminance < DARK_LUMINANCE))


def sensor_depth(depth: np.ndarray, cos_incidence: np.ndarray, rgb: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
    """The sensor's depth map (H,W) float32 metres, 0 = hole, from the true depth (H,W) metres.

    Noise is drawn from `rng` (deterministic in its state); a noisy value is kept positive."""
    noisy = depth + noise_sigma(depth) * rng.standard_normal(depth.shape)
    holes = sensor_holes(depth, cos_incidence, rgb)
    return np.where(holes, 0.0, np.maximum(noisy, 1e-3)).astype(np.float32)
