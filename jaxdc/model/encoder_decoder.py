"""ResNet-style encoder-decoder: RGB + sparse depth (+ optional scaffold) -> initial depth D0 and guidance features.

Layout (w = base_width, input H x W):

    rgb (3) ──stem──┐
    sparse (2) ─stem┼─ concat ─ 1x1 fuse ─ F0 (w, 1/1) ─ stage1 (w, 1/2) ─ stage2 (2w, 1/4) ─ stage3 (4w, 1/8)
    scaffold (1)stem┘                                                                       ─ stage4 (8w, 1/16)
    decoder: 1/16 ─up+concat F3─ 4w ─up+concat F2─ 2w ─up+concat F1─ w ─up+concat F0─ w (1/1) ─┬ D0 head (1)
                                                                                                └ guidance head (C)

Each stage is a list of BasicBlocks ([2, 2, 2, 2] for 18 layers, [3, 4, 6, 3] for 34; [1, 1, 1, 1] for a 10-layer
variant that keeps CPU tests and demos fast), the first with stride 2
and a 1x1 projection shortcut. Every decoder block is 2x bilinear upsampling, concatenation with the skip,
two 3x3 conv + norm + ReLU. With `d0_stride` = s > 1 (not the paper) the D0 head reads the decoder's 1/s level
instead (channels w at 1/2, 2w at 1/4, 4w at 1/8) and its output is upsampled bilinearly to 1/1, so D0 is smooth
across its depth edges (docs/model.md says why).

Normalisation: GroupNorm everywhere. It normalises per sample, so it behaves the same for batch 1 and 12 and
the network computes the same function in training and evaluation; there are no running statistics, so the
train step stays a pure function of (params, batch). Because GroupNorm would also remove a sample's absolute
depth scale, the depth inputs are divided by the sample's mean sparse depth `s` first and D0 is predicted
relative to a reference that carries the scale: D0 = ref * exp(r * tanh(o / r)), ref = scaffold (when
enabled) or s. The bounded exponent keeps D0 positive, makes the correction multiplicative (the same
relative freedom at 0.5 m and 5 m, as depth errors are), keeps gradients bounded (no exp blow-up early in
training), and with the zero-initialised head D0 starts exactly at the reference.

Sizes: the four stride-2 stages need H and W divisible by 16. Other sizes (NYU's 228 x 304 crop) are padded at
the bottom/right to the next multiple of 16 (RGB and scaffold by edge replication, sparse depth with zeros =
no measurement) and the outputs are cropped back, so any H, W >= 1 is accepted.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from jaxdc.errors import InputDataError
from jaxdc.model.config import ModelConfig

STAGE_BLOCKS = {10: (1, 1, 1, 1), 18: (2, 2, 2, 2), 34: (3, 4, 6, 3)}  # layers -> blocks per stage
LEVELS = 4  # stride-2 stages; inputs are padded to multiples of 2**LEVELS
EMPTY_SCALE = 1.0  # metres: depth scale of a sample without any sparse point (nothing better is known)


def _groups(channels: int, wanted: int) -> int:
    """Largest group count <= wanted that divides channels."""
    return max(g for g in range(1, min(wanted, channels) + 1) if channels % g == 0)


class ConvNormAct(nnx.Module):
    """conv (k x k) -> GroupNorm -> optional ReLU, NHWC."""

    def __init__(self, cin: int, cout: int, kernel: int, stride: int, groups: int, act: bool, *, rngs: nnx.Rngs):
        self.conv = nnx.Conv(cin, cout, (kernel, kernel), strides=stride, padding="SAME", use_bias=False, rngs=rngs)
        self.norm = nnx.GroupNorm(cout, num_groups=_groups(cout, groups), rngs=rngs)
        self.act = act

    def __call__(self, x: jax.Array) -> jax.Array:
        y = self.norm(self.conv(x))
        return jax.nn.relu(y) if self.act else y


class BasicBlock(nnx.Module):
    """ResNet basic block: two 3x3 conv + norm, identity (or strided 1x1 projection) shortcut, ReLU."""

    def __init__(self, cin: int, cout: int, stride: int, groups: int, *, rngs: nnx.Rngs):
        self.conv1 = ConvNormAct(cin, cout, 3, stride, groups, True, rngs=rngs)
        self.conv2 = ConvNormAct(cout, cout, 3, 1, groups, False, rngs=rngs)
        needs_projection = stride != 1 or cin != cout
        self.shortcut = ConvNormAct(cin, cout, 1, stride, groups, False, rngs=rngs) if needs_projection else None

    def __call__(self, x: jax.Array) -> jax.Array:
        skip = x if self.shortcut is None else self.shortcut(x)
        return jax.nn.relu(self.conv2(self.conv1(x)) + skip)


class UpBlock(nnx.Module):
    """2x bilinear upsampling, concatenation with the skip features, two 3x3 conv + norm + ReLU."""

    def __init__(self, cin: int, cskip: int, cout: int, groups: int, *, rngs: nnx.Rngs):
        self.conv1 = ConvNormAct(cin + cskip, cout, 3, 1, groups, True, rngs=rngs)
        self.conv2 = ConvNormAct(cout, cout, 3, 1, groups, True, rngs=rngs)

    def __call__(self, x: jax.Array, skip: jax.Array) -> jax.Array:
        n, h, w, c = skip.shape[0], skip.shape[1], skip.shape[2], x.shape[-1]
        up = jax.image.resize(x, (n, h, w, c), method="linear")
        return self.conv2(self.conv1(jnp.concatenate([up, skip], axis=-1)))


def sparse_scale(sparse: jax.Array) -> jax.Array:
    """Mean of the valid sparse depths per sample, (N, 1, 1, 1) metres (EMPTY_SCALE without any point)."""
    valid = (sparse > 0).astype(sparse.dtype)
    count = jnp.sum(valid, axis=(1, 2, 3), keepdims=True)
    total = jnp.sum(sparse * valid, axis=(1, 2, 3), keepdims=True)
    return jnp.where(count > 0, total / jnp.maximum(count, 1.0), EMPTY_SCALE)


def _pad_to_multiple(x: jax.Array, multiple: int, mode: str) -> jax.Array:
    _, h, w, _ = x.shape
    pad_h, pad_w = -h % multiple, -w % multiple
    if pad_h == 0 and pad_w == 0:
        return x
    return jnp.pad(x, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)), mode=mode)


class EncoderDecoder(nnx.Module):
    """The encoder-decoder of the network; see the module docstring for the layout and design choices."""

    def __init__(self, config: ModelConfig, *, rngs: nnx.Rngs):
        if config.encoder_depth not in STAGE_BLOCKS:
            raise ValueError(f"ModelConfig.encoder_depth must be one of {sorted(STAGE_BLOCKS)}, "
                             f"got {config.encoder_depth}")
        w, g = config.base_width, config.norm_groups
        self.log_range = config.d0_log_range
        self.rgb_stem = ConvNormAct(3, w, 3, 1, g, True, rngs=rngs)
        self.depth_stem = ConvNormAct(2, w, 3, 1, g, True, rngs=rngs)  # [sparse / s, validity]
        self.scaffold_stem = ConvNormAct(1, w, 3, 1, g, True, rngs=rngs) if config.scaffold else None
        self.fuse = ConvNormAct(w * (3 if config.scaffold else 2), w, 1, 1, g, True, rngs=rngs)
        widths = [w * 2**i for i in range(LEVELS)]  # w, 2w, 4w, 8w at 1/2 .. 1/16
        stages, cin = [], w
        for cout, blocks in zip(widths, STAGE_BLOCKS[config.encoder_depth]):
            stages.append(nnx.List([BasicBlock(cin if b == 0 else cout, cout, 2 if b == 0 else 1, g, rngs=rngs)
                                    for b in range(blocks)]))
            cin = cout
        self.stages = nnx.List(stages)
        skips = [w] + widths[:-1]  # channels of F0 .. F3
        ups, cin = [], widths[-1]
        for cskip in reversed(skips):
            ups.append(UpBlock(cin, cskip, cskip, g, rngs=rngs))
            cin = cskip
        self.ups = nnx.List(ups)
        # D0's head reads the output of up block `depth_level` (resolution 1 / d0_stride).
        self.depth_level = LEVELS - 1 - (config.d0_stride.bit_length() - 1)
        head_channels = list(reversed(skips))[self.depth_level]
        # Zero-initialised: D0 starts at the reference (scaffold or mean sparse depth), see the module docstring.
        self.depth_head = nnx.Conv(head_channels, 1, (3, 3), padding="SAME", kernel_init=nnx.initializers.zeros,
                                   rngs=rngs)
        self.guidance_head = nnx.Conv(w, config.guidance_channels, (3, 3), padding="SAME", rngs=rngs)

    def __call__(self, rgb: jax.Array, sparse: jax.Array, scaffold: jax.Array | None = None
                 ) -> tuple[jax.Array, jax.Array]:
        """Initial depth and guidance features.

        Args:
          rgb: (N, H, W, 3) float32 in [0, 1].
          sparse: (N, H, W, 1) float32 metres, 0 = no measurement.
          scaffold: (N, H, W, 1) float32 metres, > 0 everywhere; required iff the config enables it.
        Returns:
          d0: (N, H, W, 1) float32 metres, > 0.
          guidance: (N, H, W, C) float32 features.
        """
        if (scaffold is None) != (self.scaffold_stem is None):
            raise InputDataError("scaffold", "must be given exactly when ModelConfig.scaffold is enabled")
        n, h, w, _ = rgb.shape
        scale = sparse_scale(sparse)
        multiple = 2**LEVELS
        valid = (sparse > 0).astype(sparse.dtype)
        depth_in = jnp.concatenate([sparse / scale, valid], axis=-1)
        feats = [self.rgb_stem(_pad_to_multiple(rgb, multiple, "edge")),
                 self.depth_stem(_pad_to_multiple(depth_in, multiple, "constant"))]
        if scaffold is not None:
            feats.append(self.scaffold_stem(_pad_to_multiple(scaffold / scale, multiple, "edge")))
        x = self.fuse(jnp.concatenate(feats, axis=-1))
        skips = [x]
        for stage in self.stages:
            for block in stage:
                x = block(x)
            skips.append(x)
        skips.pop()  # the deepest stage output is the decoder input, not a skip
        for level, up in enumerate(self.ups):
            x = up(x, skips.pop())
            if level == self.depth_level:
                head_input = x
        padded, x = x.shape, x[:, :h, :w]
        if self.depth_level == len(self.ups) - 1:  # d0_stride 1: the head sees the cropped features, as the paper's
            o = self.depth_head(x)
        else:  # a coarse correction made smooth by the upsampling: D0 draws ramps across its edges
            o = jax.image.resize(self.depth_head(head_input), padded[:3] + (1,), method="linear")[:, :h, :w]
        reference = scale if scaffold is None else scaffold
        d0 = reference * jnp.exp(self.log_range * jnp.tanh(o / self.log_range))
        return d0, self.guidance_head(x)

