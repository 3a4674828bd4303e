"""JAX propagation (efficient and per-edge forms) vs the per-edge PyTorch reference with converted parameters."""

from __future__ import annotations

import numpy as np
import pytest

from jaxdc.model.config import ModelConfig


@pytest.mark.parametrize("per_edge", [False, True])
def test_one_step_matches_reference(torch, per_edge):
    from jaxdc.reference import parity

    config = ModelConfig(guidance_channels=8, mlp_hidden=16)
    (x, d), (ref_x, ref_d) = parity.case_propagation_step(parity.make_scene(0, 2, 24, 32), config, per_edge)
    np.testing.assert_allclose(x, ref_x, rtol=0, atol=parity.RELATIVE_TOL * np.abs(ref_x).max())
    np.testing.assert_allclose(d, ref_d, rtol=parity.RELATIVE_TOL)


def test_steps_and_gradients_match_reference(torch):
    from jaxdc.reference import parity

    config = ModelConfig(guidance_channels=8, mlp_hidden=16, propagation_steps=2, num_neighbours=5,
                         window_radius=2)
    (depths, grads), (ref_depths, ref_grads) = parity.case_propagation(parity.make_scene(1, 2, 24, 32), config)
    np.testing.assert_allclose(depths, ref_depths, rtol=parity.RELATIVE_TOL)
    for grad, ref_grad in zip(grads, ref_grads):
        assert np.abs(ref_grad).max() > 0
        np.testing.assert_allclose(grad, ref_grad, rtol=0, atol=parity.RELATIVE_TOL * np.abs(ref_grad).max())


@pytest.mark.parametrize("per_edge", [False, True])
def test_attention_logit_scale_matches_reference(torch, per_edge):
    from jaxdc.reference import parity

    config = ModelConfig(guidance_channels=8, mlp_hidden=16, attention_logit_scale=3.0)
    (x, d), (ref_x, ref_d) = parity.case_propagation_step(parity.make_scene(0, 2, 24, 32), config, per_edge)
    np.testing.assert_allclose(x, ref_x, rtol=0, atol=parity.RELATIVE_TOL * np.abs(ref_x).max())
    np.testing.assert_allclose(d, ref_d, rtol=parity.RELATIVE_TOL)


def test_uniform_weights_ablation_matches_reference(torch):
    from jaxdc.reference import parity

    config = ModelConfig(guidance_channels=8, mlp_hidden=16, attention=False, replace_sparse=False)
    (x, d), (ref_x, ref_d) = parity.case_propagation_step(parity.make_scene(0, 1, 24, 32), config)
    np.testing.assert_allclose(d, ref_d, rtol=parity.RELATIVE_TOL)
    np.testing.assert_allclose(x, ref_x, rtol=0, atol=parity.RELATIVE_TOL * np.abs(ref_x).max())


def test_2d_neighbour_ablation_matches_reference(torch):
    from jaxdc.reference import parity

    # Border pixels have ties at the k-th image distance; both sides resolve them in raster order.
    config = ModelConfig(guidance_channels=8, mlp_hidden=16, perception_3d=False, propagation_steps=2)
    (depths, grads), (ref_depths, ref_grads) = parity.case_propagation(parity.make_scene(2, 1, 24, 32), config)
    np.testing.assert_allclose(depths, ref_depths, rtol=parity.RELATIVE_TOL)
    for grad, ref_grad in zip(grads, ref_grads):
        np.testing.assert_allclose(grad, ref_grad, rtol=0, atol=parity.RELATIVE_TOL * np.abs(ref_grad).max())


def test_converter_maps_every_parameter(torch):
    from flax import nnx

    from jaxdc.reference import parity

    module, reference = parity.make_propagation(ModelConfig(guidance_channels=8, mlp_hidden=16, mlp_layers=4))
    state = dict(reference.state_dict())
    flat = {path: np.asarray(leaf[...]) for path, leaf in nnx.to_flat_state(nnx.state(module, nnx.Param))}
    assert len(state) == len(flat) == 16  # psi and phi: 4 layers x (weight, bias)
    np.testing.assert_array_equal(state["phi.middle.1.weight"].numpy(), flat[("phi", "middle", 1, "kernel")].T)
    np.testing.assert_array_equal(state["psi.last.bias"].numpy(), flat[("psi", "last", "bias")])


def test_image_guidance_matches_reference(torch):
    # x^0 has C + 4 channels (the image and the sparse mask appended); the twin is built for them from the config.
    from jaxdc.reference import parity

    config = ModelConfig(guidance_channels=8, mlp_hidden=16, image_guidance=True)
    (x, d), (ref_x, ref_d) = parity.case_propagation_step(parity.make_scene(0, 2, 24, 32), config)
    assert x.shape[-1] == 12
    np.testing.assert_allclose(x, ref_x, rtol=0, atol=parity.RELATIVE_TOL * np.abs(ref_x).max())
    np.testing.assert_allclose(d, ref_d, rtol=parity.RELATIVE_TOL)
