"""Model layer (Flax NNX): encoder-decoder, scaffold interpolation, 3-D perceptual propagation, the network."""

from jaxdc.model.config import ModelConfig
from jaxdc.model.network import DepthCompletionNet, check_inputs
from jaxdc.model.scaffold import scaffold_depth

__all__ = ["DepthCompletionNet", "ModelConfig", "check_inputs", "scaffold_depth"]
