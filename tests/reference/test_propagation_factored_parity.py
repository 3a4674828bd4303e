"""The torch factored twin (`jaxdc.reference.propagation_factored`) vs the JAX factored form and the per-edge form."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from jaxdc.model.config import ModelConfig

# Small versions of the shipped propagations: the nyu/void one (3-layer MLPs) and the synthetic one (2 layers).
NYU_LIKE = ModelConfig(guidance_channels=8, mlp_hidden=16, mlp_layers=3, window_radius=2, num_neighbours=6)
CONFIGS = {
    "3-layer": NYU_LIKE,
    "2-layer": dataclasses.replace(NYU_LIKE, mlp_layers=2),
    "no attention": dataclasses.replace(NYU_LIKE, attention=False, replace_sparse=False),
    "2-D neighbours": dataclasses.replace(NYU_LIKE, perception_3d=False),
    "logit scale 3": dataclasses.replace(NYU_LIKE, attention_logit_scale=3.0),
}


def _relative(ours, theirs):
    from jaxdc.reference import parity
    return parity.relative(ours, theirs)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_one_step_matches_the_jax_factored_form(torch, name):
    from jaxdc.reference import parity

    (x, d), (ref_x, ref_d) = parity.case_propagation_step(parity.make_scene(0, 2, 24, 32), CONFIGS[name],
                                                          factored=True)
    assert np.abs(ref_x).max() > 0 and np.abs(ref_d).max() > 0
    assert _relative(x, ref_x) <= parity.RELATIVE_TOL
    assert _relative(d, ref_d) <= parity.RELATIVE_TOL


def test_steps_and_gradients_match_the_jax_factored_form(torch):
    from jaxdc.reference import parity

    config = dataclasses.replace(NYU_LIKE, propagation_steps=2)
    (depths, grads), (ref_depths, ref_grads) = parity.case_propagation(parity.make_scene(1, 2, 24, 32), config,
                                                                       factored=True)
    assert _relative(depths, ref_depths) <= parity.RELATIVE_TOL
    for grad, ref_grad in zip(grads, ref_grads):
        assert np.abs(ref_grad).max() > 0
        assert _relative(grad, ref_grad) <= parity.RELATIVE_TOL


def test_twin_equals_the_per_edge_reference_in_float64(torch):
    """Torch against torch, same parameters: the factoring changes the arithmetic's order, not its value."""
    from jaxdc.reference import parity
    from jaxdc.reference.convert import load_parameters
    from jaxdc.reference.propagation_factored import FactoredPropagation

    config = dataclasses.replace(NYU_LIKE, propagation_steps=3)
    module, per_edge = parity.make_propagation(config)
    twin = load_parameters(FactoredPropagation.from_config(config), module)
    scene = parity.make_scene(2, 1, 24, 32)
    inputs = [torch.tensor(a.astype(np.float64)) for a in parity.propagation_inputs(scene, config.guidance_channels)]
    depths, twin_depths = per_edge.double()(*inputs), twin.double()(*inputs)
    np.testing.assert_allclose(twin_depths.detach().numpy(), depths.detach().numpy(), rtol=1e-12, atol=0)
    # The last step computes no features in either module; the first step's features agree too.
    x, _ = per_edge.step(*inputs)
    twin_x, _ = twin.step(*inputs)
    np.testing.assert_allclose(twin_x.detach().numpy(), x.detach().numpy(), rtol=0, atol=1e-12 * x.abs().max().item())


def test_tolerance_fails_a_one_percent_error_in_one_weight_block(torch):
    """Negative control: the twin with psi's edge-position weights 1 % off (a wrong focal length would do
    this) is rejected by the parity tolerance, with a margin (it measures ~8e-4 against 1e-4)."""
    from jaxdc.reference import parity
    from jaxdc.reference.propagation_factored import FactoredPropagation

    config = NYU_LIKE
    module, twin = parity.make_propagation(config, factored=True)
    assert isinstance(twin, FactoredPropagation)
    with torch.no_grad():
        twin.psi.first.weight[:, 2 * config.guidance_channels:] *= 1.01
        twin.phi.first.weight[:, 2 * config.guidance_channels:] *= 1.01
    scene = parity.make_scene(0, 1, 24, 32)
    inputs = parity.propagation_inputs(scene, config.guidance_channels)
    x, _ = nnx.jit(lambda m, *a: m.step(*a))(module, *(jnp.asarray(a) for a in inputs))
    with torch.no_grad():
        ref_x, _ = twin.step(*(torch.tensor(a) for a in inputs))
    assert _relative(np.asarray(x), ref_x.numpy()) > 3 * parity.RELATIVE_TOL
