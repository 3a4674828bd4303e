"""The whole network: encoder-decoder (D0, guidance) followed by T steps of 3-D perceptual propagation."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from jaxdc.errors import InputDataError
from jaxdc.model.config import ModelConfig
from jaxdc.model.encoder_decoder import EncoderDecoder
from jaxdc.model.propagation import Propagation
from jaxdc.model.scaffold import scaffold_depth


def check_inputs(rgb: jax.Array, sparse: jax.Array, K: jax.Array) -> None:
    """Raises InputDataError naming the array unless rgb (N,H,W,3), sparse (N,H,W,1), K (N,3,3) agree.

    Shapes are static, so this also runs (once, at trace time) under jit.
    """
    if rgb.ndim != 4 or rgb.shape[-1] != 3:
        raise InputDataError("rgb", f"expected shape (N, H, W, 3), got {tuple(rgb.shape)}")
    n, h, w, _ = rgb.shape
    if sparse.shape != (n, h, w, 1):
        raise InputDataError("sparse", f"expected shape {(n, h, w, 1)} to match rgb {tuple(rgb.shape)}, "
                             f"got {tuple(sparse.shape)}")
    if K.shape != (n, 3, 3):
        raise InputDataError("K", f"expected shape {(n, 3, 3)} (one per sample), got {tuple(K.shape)}")


class DepthCompletionNet(nnx.Module):
    """RGB + sparse depth + K -> initial depth, guidance features and the depth after every propagation step.

    Any H, W >= 1 is accepted (the encoder-decoder pads internally to multiples of 16; propagation runs at
    the input size with the given K). With `scaffold`, a classical interpolation of the sparse map
    (`scaffold_depth`, computed here in JAX, so the API stays (rgb, sparse, K)) feeds the encoder and is
    the reference D0 corrects.
    """

    def __init__(self, config: ModelConfig, rngs: nnx.Rngs):
        self.config = config
        self.encoder_decoder = EncoderDecoder(config, rngs=rngs)
        self.propagation = Propagation(config, rngs=rngs)

    def initial_depth_and_guidance(self, rgb: jax.Array, sparse: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(D0 (N, H, W, 1) metres, raw; the propagation's x^0 (N, H, W, C), or C + 4 with image_guidance:
        the decoder's guidance, then the image and the sparse mask) from rgb (N,H,W,3), sparse (N,H,W,1)."""
        scaffold = scaffold_depth(sparse) if self.config.scaffold else None
        d0, guidance = self.encoder_decoder(rgb, sparse, scaffold)
        if self.config.image_guidance:
            guidance = jnp.concatenate([guidance, rgb, (sparse > 0).astype(guidance.dtype)], axis=-1)
        return d0, guidance

    def __call__(self, rgb: jax.Array, sparse: jax.Array, K: jax.Array) -> dict:
        """Forward pass.

        Args:
          rgb: (N, H, W, 3) float32 in [0, 1].
          sparse: (N, H, W, 1) float32 metres, 0 = no measurement.
          K: (N, 3, 3) float32 intrinsics of these images (pixels).
        Returns:
          dict with d0 (N, H, W, 1) metres: the encoder-decoder's raw initial depth (> 0; sparse values NOT
          re-inserted, so a sparse loss on it is informative); depths (T, N, H, W, 1) metres: the depth
          after each step (sparse values re-inserted when replace_sparse), depths[-1] is the prediction;
          guidance (N, H, W, C) (C + 4 with image_guidance): the propagation's initial node features x^0.
        """
        check_inputs(rgb, sparse, K)
        d0, guidance = self.initial_depth_and_guidance(rgb, sparse)
        depths = self.propagation(guidance, d0, sparse, K)
        return {"d0": d0, "depths": depths, "guidance": guidance}
