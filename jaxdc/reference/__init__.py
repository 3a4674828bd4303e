"""Plain PyTorch versions of jaxdc's maths, for numerics parity (optional extra `reference`: torch).

geometry (back-projection, unfold + topk window neighbours, grid_sample warp, pyramids), propagation (the
per-edge attention propagation), propagation_factored (its twin in the JAX module's factored form),
encoder_decoder (the NCHW ResNet encoder-decoder), losses, metrics, convert (Flax NNX parameters -> torch
state_dict) and parity (the JAX-vs-torch cases shared by tests/reference and `jaxdc bench --parity`) import
torch; scene (random test inputs) is numpy only. Of the rest of jaxdc only the benchmarks (`jaxdc.bench`)
import from here.
"""
