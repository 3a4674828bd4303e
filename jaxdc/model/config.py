"""Config of the network: encoder-decoder and 3-D perceptual propagation, with the ablation switches."""

from __future__ import annotations

import dataclasses

from jaxdc.field_checks import FieldChecks

D0_STRIDES = (1, 2, 4, 8)  # the decoder's output resolutions: 1/1 .. 1/8 of the (padded) input


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    encoder_depth: int = 18  # ResNet-style encoder: 18 or 34 layers (10: one block per stage, for CPU tests)
    base_width: int = 16  # channels of the first encoder stage (64 in the paper-sized configs)
    guidance_channels: int = 32  # C: channels of the guidance feature map fed to propagation
    norm_groups: int = 8  # GroupNorm groups per layer (fewer when a layer's width is not divisible)
    d0_log_range: float = 3.0  # D0 = reference * exp(r * tanh(o / r)): at most e^r times off the reference
    # D0's head reads the decoder at 1/d0_stride resolution and its correction o is upsampled bilinearly, so D0's
    # depth edges are ramps (mixed depths) rather than steps drawn in the wrong place; 1, 2, 4 or 8 (not the paper;
    # 1 = the paper; docs/model.md)
    d0_stride: int = 1
    propagation_steps: int = 6  # T: propagation iterations; the depth after each is returned
    num_neighbours: int = 8  # k: neighbours per pixel, re-estimated every step
    window_radius: int = 4  # r: candidates are the (2r+1)^2 pixels around each pixel (r = 4: 99.9 % exact 3-D kNN)
    window_dilation: int = 1  # spacing of the candidate window in pixels
    mlp_hidden: int = 32  # hidden width of the psi (attention) and phi (feature) MLPs
    mlp_layers: int = 3  # linear layers of psi and phi (the paper's "three-layer MLP"), >= 2
    attention: bool = True  # ablation: False -> uniform weights over self and neighbours
    # s: psi's logits times s before the softmax, psi's last layer initialised divided by s: the same attention
    # at initialisation, learning s times faster in logit space (1 = the paper; docs/model.md)
    attention_logit_scale: float = 1.0
    perception_3d: bool = True  # ablation: False -> neighbours by 2-D image distance
    # With perception_3d: this many of the k slots are the image-nearest window candidates whatever their 3-D
    # distance (4: the 4-ring), the others the 3-D nearest of the rest, so a pixel always sees across an edge drawn
    # in the wrong place (not the paper; 0 = the paper; docs/model.md)
    fixed_neighbours: int = 0
    # Append the RGB image and the sparse-measurement mask to the guidance, so the propagation's x^0 has C + 4
    # channels and psi sees colour differences between i and j directly (not the paper; docs/model.md)
    image_guidance: bool = False
    replace_sparse: bool = True  # re-insert the sparse measurements into every step's depth (d0 stays raw)
    scaffold: bool = False  # feed a classical interpolation of the sparse map and predict D0 as its correction
    remat: bool = False  # jax.checkpoint each propagation step (memory for 480x640 training)
    # Edge work in equal blocks of whole rows (of the whole batch), each of at most this many pixels: edge
    # memory is per block, and on CPU a block's edge tensors stay in cache (faster than one block and far less
    # memory; the measurements are in benchmarks/README.md). A GPU may prefer H * W.
    propagation_block_pixels: int = 4096

    def problems(self) -> list[str]:
        """Values no network can be built with (`jaxdc.field_checks`); [] when the section is usable."""
        checks = FieldChecks("model", self)
        checks.one_of("encoder_depth", (10, 18, 34))
        checks.one_of("d0_stride", D0_STRIDES)
        checks.at_least(1, "base_width", "guidance_channels", "norm_groups", "propagation_steps", "num_neighbours",
                        "window_radius", "window_dilation", "mlp_hidden", "propagation_block_pixels")
        checks.at_least(2, "mlp_layers")
        checks.positive("d0_log_range", "attention_logit_scale")
        checks.require("fixed_neighbours", 0 <= self.fixed_neighbours <= self.num_neighbours,
                       f"must lie in 0 .. num_neighbours = {self.num_neighbours}")
        return checks.problems
