"""JAX encoder-decoder vs its torch reference (NCHW, Flax padding and GroupNorm epsilon) with converted parameters."""

from __future__ import annotations

import numpy as np
import pytest

from jaxdc.model.config import ModelConfig


@pytest.mark.parametrize("scaffold", [False, True])
def test_encoder_decoder_matches_reference(torch, scaffold):
    from jaxdc.reference import parity

    # 20 x 28 is padded to 32 x 32 inside: the padding, the stride-2 "SAME" convs and the crop back all count.
    config = ModelConfig(encoder_depth=10, base_width=8, guidance_channels=8, norm_groups=4, scaffold=scaffold)
    (d0, guidance), (ref_d0, ref_guidance) = parity.case_encoder_decoder(parity.make_scene(0, 2, 20, 28), config)
    assert d0.shape == (2, 20, 28, 1) and guidance.shape == (2, 20, 28, 8)
    assert np.std(np.log(d0)) > 0.1  # the random D0 head really corrects the reference
    np.testing.assert_allclose(d0, ref_d0, rtol=parity.RELATIVE_TOL)
    np.testing.assert_allclose(guidance, ref_guidance, rtol=0, atol=parity.RELATIVE_TOL * np.abs(ref_guidance).max())


def test_converter_maps_every_encoder_decoder_parameter(torch):
    from flax import nnx

    from jaxdc.model.encoder_decoder import EncoderDecoder
    from jaxdc.reference.convert import torch_state_dict
    from jaxdc.reference.encoder_decoder import EncoderDecoder as RefEncoderDecoder

    config = ModelConfig(encoder_depth=18, base_width=8, guidance_channels=8, scaffold=True)
    converted = torch_state_dict(nnx.state(EncoderDecoder(config, rngs=nnx.Rngs(0)), nnx.Param))
    expected = RefEncoderDecoder(config).state_dict()
    assert sorted(converted) == sorted(expected)
    for name, value in converted.items():
        assert tuple(value.shape) == tuple(expected[name].shape), name
