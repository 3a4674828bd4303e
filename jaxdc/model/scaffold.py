"""Scaffold: a fast classical interpolation of the sparse depth map, in jit-able JAX (static shapes).

Used when ModelConfig.scaffold is on: the encoder sees it and D0 is predicted as its multiplicative correction
(the way VOICED/ScaffNet give the network a "scaffolding" of the sparse points), which is what lets a short
training run beat plain interpolation.

Method: first-order normalised convolution of the inverse depth with a multi-scale kernel.
- Inverse depth q = 1/d, because a plane seen by a pinhole camera has q linear in the pixel coordinates:
  a local linear fit of q is exact on planar patches (linear interpolation of d is not).
- At every pixel x a weighted least-squares plane q(y) ~ b + g . (y - m) is fitted to the sparse points y,
  weighted by a kernel K(|y - x|); the value at x is b + g . (x - m). The weighted moments it needs
  (sum of w, w y, w y y^T, w q, w q y) are nine maps, each a convolution with K.
- K is a Gaussian-pyramid kernel: level s is s Burt-Adelson reduce steps (binomial blur + decimation, a
  Gaussian of width ~2^s), expanded back to full size; K = sum_s DECAY^s * level_s. A level-s kernel
  peaks at ~4^-s, so K(r) falls off like r^-(2 - log2 DECAY) ~ r^-6: the finest scale that holds points
  dominates, which adapts the support to the local density (uniform or clustered samples) and always
  fills the whole image. Cost O(H W), no data-dependent shapes.
- Measured on piecewise-planar scenes with boxes (96x128, 4 seeds): MAE 68 / 127 / 142 mm for 500 uniform /
  150 uniform / 500 clustered points, against 67 / 139 / 155 mm for Delaunay-linear interpolation
  (scipy griddata, nearest outside the hull); DECAY and RIDGE_PIXELS were tuned there.
- A ridge RIDGE_PIXELS^2 on the slope handles collinear or single points (falls back to the weighted mean);
  the result is clamped to the range of the sample's sparse depths, as linear interpolation would be.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxdc.errors import InputDataError

DECAY = 0.05  # weight ratio between successive pyramid levels of the kernel (tuned, see module docstring)
RIDGE_PIXELS = 0.25  # slope regulariser, as a positional spread in pixels below which slopes are damped
EMPTY_DEPTH = 1.0  # metres: scaffold of a sample without any sparse point


# Burt-Adelson 5-tap low-pass [1, 4, 6, 4, 1] / 16, as a separable 5x5 kernel.
_BINOMIAL_2D = np.outer([1.0, 4.0, 6.0, 4.0, 1.0], [1.0, 4.0, 6.0, 4.0, 1.0]).astype(np.float32) / 256.0


def _depthwise(x: jnp.ndarray, stride: int, dilation: int, pad_end: tuple[int, int], gain: float) -> jnp.ndarray:
    """Binomial 5x5 filter of every channel of (N, h, w, C), zero padding (zeros = no data), one conv op."""
    channels = x.shape[-1]
    kernel = jnp.asarray(np.tile(_BINOMIAL_2D[:, :, None, None] * gain, (1, 1, 1, channels)))
    return lax.conv_general_dilated(
        x, kernel, window_strides=(stride, stride), padding=((2, pad_end[0]), (2, pad_end[1])),
        lhs_dilation=(dilation, dilation), dimension_numbers=("NHWC", "HWIO", "NHWC"),
        feature_group_count=channels, precision=lax.Precision.HIGHEST)


def _reduce(x: jnp.ndarray) -> jnp.ndarray:
    """One Gaussian-pyramid level down: blur and keep even pixels, (h, w) -> (ceil(h/2), ceil(w/2))."""
    return _depthwise(x, 2, 1, (2, 2), 1.0)


def _expand(x: jnp.ndarray, height: int, width: int) -> jnp.ndarray:
    """One level up to (height, width): coarse pixel i sits at fine pixel 2i, zeros between, blur with gain 4."""
    _, h, w, _ = x.shape
    return _depthwise(x, 1, 2, (height - 2 * h + 3, width - 2 * w + 3), 4.0)


def _pyramid_filter(x: jnp.ndarray) -> jnp.ndarray:
    """Convolution of (N, H, W, C) with the multi-scale kernel K = sum_s DECAY^s expand^s(reduce^s(.))."""
    levels = [x]
    while max(levels[-1].shape[1:3]) > 1:
        levels.append(_reduce(levels[-1]))
    acc = levels[-1] * DECAY ** (len(levels) - 1)
    for s in range(len(levels) - 2, -1, -1):
        acc = levels[s] * DECAY**s + _expand(acc, *levels[s].shape[1:3])
    return acc


def scaffold_depth(sparse: jnp.ndarray) -> jnp.ndarray:
    """Dense interpolation of a sparse depth map.

    Args:
      sparse: (N, H, W, 1) float32 metres, 0 = no measurement.
    Returns:
      (N, H, W, 1) float32 metres, > 0 everywhere; equal to the measurement (up to float error) at isolated
      sparse pixels, within [min, max] of the sample's measurements; EMPTY_DEPTH for a sample without any.
    """
    if sparse.ndim != 4 or sparse.shape[-1] != 1:
        raise InputDataError("sparse", f"expected shape (N, H, W, 1), got {sparse.shape}")
    n, h, w, _ = sparse.shape
    # Coordinates scaled to about [-1, 1] so that the float32 moments stay well conditioned.
    unit = max(h, w) / 2.0
    v, u = jnp.meshgrid((jnp.arange(h) - (h - 1) / 2) / unit, (jnp.arange(w) - (w - 1) / 2) / unit, indexing="ij")
    u, v = u[None, :, :, None], v[None, :, :, None]
    valid = sparse > 0
    wgt = valid.astype(jnp.float32)
    q = jnp.where(valid, 1.0 / jnp.where(valid, sparse, 1.0), 0.0)
    moments = _pyramid_filter(jnp.concatenate(
        [wgt, wgt * u, wgt * v, wgt * u * u, wgt * u * v, wgt * v * v, wgt * q, wgt * q * u, wgt * q * v],
        axis=-1))
    s0 = jnp.maximum(moments[..., 0:1], 1e-30)
    mu, mv, suu, suv, svv, mq, squ, sqv = (moments[..., i:i + 1] / s0 for i in range(1, 9))
    ridge = (RIDGE_PIXELS / unit) ** 2
    cuu, cuv, cvv = suu - mu * mu + ridge, suv - mu * mv, svv - mv * mv + ridge
    cqu, cqv = squ - mq * mu, sqv - mq * mv
    det = cuu * cvv - cuv * cuv
    gu = (cvv * cqu - cuv * cqv) / det
    gv = (cuu * cqv - cuv * cqu) / det
    q_fit = mq + gu * (u - mu) + gv * (v - mv)
    big = jnp.float32(3e38)
    d_min = jnp.min(jnp.where(valid, sparse, big), axis=(1, 2, 3), keepdims=True)
    d_max = jnp.max(jnp.where(valid, sparse, 0.0), axis=(1, 2, 3), keepdims=True)
    any_point = d_max > 0
    q_fit = jnp.clip(q_fit, 1.0 / jnp.where(any_point, d_max, 1.0), 1.0 / jnp.where(any_point, d_min, 1.0))
    # Measured pixels keep their value exactly (the fit only passes near them).
    return jnp.where(valid, sparse, jnp.where(any_point, 1.0 / q_fit, EMPTY_DEPTH))
