"""PyTorch reference of the encoder-decoder (`jaxdc.model.encoder_decoder`), NCHW as torch code is written.

Same layout, same maths: separate stems for RGB, [sparse / s, validity] and the optional scaffold, a 1x1
fuse, four stride-2 stages of ResNet basic blocks, a skip-connected decoder of 2x bilinear upsampling and
two 3x3 convs, a zero-initialised D0 head D0 = ref * exp(r * tanh(o / r)) and a guidance head; GroupNorm
everywhere. Where torch's defaults differ from Flax's, this module follows Flax explicitly:
- "SAME" padding of a stride-2 3x3 conv on an even size pads 0 before and 1 after (torch's padding=1 pads
  1 on both sides, which shifts the sampling grid by a pixel): pad (0, 1) by hand, then convolve;
- GroupNorm epsilon 1e-6 (torch's default is 1e-5);
- inputs padded at the bottom/right to multiples of 16 (replicate for RGB and scaffold, zeros for depth).
Module names mirror the Flax attribute paths (`stages.<i>.<b>.conv1.conv`, `ups.<i>.conv2.norm`, ...) so
`jaxdc.reference.convert` loads a Flax state into it.

Shapes at the interface are those of the JAX module (NHWC): rgb (N, H, W, 3), sparse and scaffold
(N, H, W, 1) metres; returns d0 (N, H, W, 1) and guidance (N, H, W, C).
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from jaxdc.model.encoder_decoder import EMPTY_SCALE, LEVELS, STAGE_BLOCKS, _groups

NORM_EPS = 1e-6  # flax.nnx.GroupNorm's default epsilon


class ConvNormAct(nn.Module):
    """conv (k x k, no bias, Flax "SAME" padding) -> GroupNorm -> optional ReLU, NCHW."""

    def __init__(self, cin: int, cout: int, kernel: int, stride: int, groups: int, act: bool):
        super().__init__()
        self.kernel, self.stride, self.act = kernel, stride, act
        self.conv = nn.Conv2d(cin, cout, kernel, stride=stride, bias=False)
        self.norm = nn.GroupNorm(_groups(cout, groups), cout, eps=NORM_EPS)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.norm(self.conv(same_pad(x, self.kernel, self.stride)))
        return torch.relu(y) if self.act else y


def same_pad(x: torch.Tensor, kernel: int, stride: int) -> torch.Tensor:
    """XLA/Flax "SAME" padding of NCHW x: total max((ceil(n/s) - 1) s + k - n, 0), the smaller half first."""
    pads = []
    for size in (x.shape[-1], x.shape[-2]):  # F.pad order: last axis first
        total = max((-(-size // stride) - 1) * stride + kernel - size, 0)
        pads += [total // 2, total - total // 2]
    return F.pad(x, pads)


class BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int, groups: int):
        super().__init__()
        self.conv1 = ConvNormAct(cin, cout, 3, stride, groups, True)
        self.conv2 = ConvNormAct(cout, cout, 3, 1, groups, False)
        needs_projection = stride != 1 or cin != cout
        self.shortcut = ConvNormAct(cin, cout, 1, stride, groups, False) if needs_projection else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skip = x if self.shortcut is None else self.shortcut(x)
        return torch.relu(self.conv2(self.conv1(x)) + skip)


class UpBlock(nn.Module):
    def __init__(self, cin: int, cskip: int, cout: int, groups: int):
        super().__init__()
        self.conv1 = ConvNormAct(cin + cskip, cout, 3, 1, groups, True)
        self.conv2 = ConvNormAct(cout, cout, 3, 1, groups, True)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        up = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
        return self.conv2(self.conv1(torch.cat([up, skip], dim=1)))


def _pad_to_multiple(x: torch.Tensor, multiple: int, mode: str) -> torch.Tensor:
    pad_h, pad_w = -x.shape[-2] % multiple, -x.shape[-1] % multiple
    return F.pad(x, (0, pad_w, 0, pad_h), mode=mode) if pad_h or pad_w else x


class EncoderDecoder(nn.Module):
    """Reference for `jaxdc.model.encoder_decoder.EncoderDecoder` (module docstring)."""

    def __init__(self, config):
        super().__init__()
        w, g = config.base_width, config.norm_groups
        self.log_range = config.d0_log_range
        self.rgb_stem = ConvNormAct(3, w, 3, 1, g, True)
        self.depth_stem = ConvNormAct(2, w, 3, 1, g, True)
        self.scaffold_stem = ConvNormAct(1, w, 3, 1, g, True) if config.scaffold else None
        self.fuse = ConvNormAct(w * (3 if config.scaffold else 2), w, 1, 1, g, True)
        widths = [w * 2**i for i in range(LEVELS)]
        stages, cin = [], w
        for cout, blocks in zip(widths, STAGE_BLOCKS[config.encoder_depth]):
            stages.append(nn.ModuleList([BasicBlock(cin if b == 0 else cout, cout, 2 if b == 0 else 1, g)
                                         for b in range(blocks)]))
            cin = cout
        self.stages = nn.ModuleList(stages)
        ups, cin = [], widths[-1]
        for cskip in reversed([w] + widths[:-1]):
            ups.append(UpBlock(cin, cskip, cskip, g))
            cin = cskip
        self.ups = nn.ModuleList(ups)
        self.depth_head = nn.Conv2d(w, 1, 3, padding=1)
        self.guidance_head = nn.Conv2d(w, config.guidance_channels, 3, padding=1)

    def forward(self, rgb: torch.Tensor, sparse: torch.Tensor, scaffold: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """(d0 (N, H, W, 1) metres, guidance (N, H, W, C)) from NHWC inputs, as the JAX module."""
        height, width = rgb.shape[1:3]
        nchw = lambda a: a.permute(0, 3, 1, 2)  # noqa: E731
        valid = (sparse > 0).to(sparse.dtype)
        count = valid.sum(dim=(1, 2, 3), keepdim=True)
        total = (sparse * valid).sum(dim=(1, 2, 3), keepdim=True)
        scale = torch.where(count > 0, total / count.clamp(min=1.0), torch.full_like(count, EMPTY_SCALE))
        multiple = 2**LEVELS
        feats = [self.rgb_stem(_pad_to_multiple(nchw(rgb), multiple, "replicate")),
                 self.depth_stem(_pad_to_multiple(nchw(torch.cat([sparse / scale, valid], dim=-1)), multiple,
                                                  "constant"))]
        if scaffold is not None:
            feats.append(self.scaffold_stem(_pad_to_multiple(nchw(scaffold / scale), multiple, "replicate")))
        x = self.fuse(torch.cat(feats, dim=1))
        skips = [x]
        for stage in self.stages:
            for block in stage:
                x = block(x)
            skips.append(x)
        skips.pop()
        for up in self.ups:
            x = up(x, skips.pop())
        x = x[:, :, :height, :width]
        reference = nchw(scale if scaffold is None else scaffold)
        o = self.depth_head(x)
        d0 = reference * torch.exp(self.log_range * torch.tanh(o / self.log_range))
        return d0.permute(0, 2, 3, 1), self.guidance_head(x).permute(0, 2, 3, 1)
