"""jaxdc: self-supervised depth completion with 3-D perceptual attention propagation (JAX/Flax NNX)."""

__version__ = "0.1.0"
