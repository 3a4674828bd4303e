"""Propagation diagnostics: re-run steps equal the network's own, and the weight statistics by hand."""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from jaxdc.model import DepthCompletionNet, ModelConfig
from jaxdc.model.diagnostics import DIAGNOSTIC_NAMES, diagnose, log_record, propagation_diagnostics, propagation_input

N, H, W, T = 2, 8, 12, 2
CONFIG = ModelConfig(encoder_depth=10, base_width=8, guidance_channels=8, mlp_hidden=8, mlp_layers=2,
                     propagation_steps=T, num_neighbours=8, window_radius=1, scaffold=True)
# With window radius 1 and k = 8 every window pixel is a neighbour, so the valid slots (self included) of a
# 3 x 3 image are 4 at a corner, 6 on a side and 9 at the centre: uniform weights give beta_ii = 1/slots.
CORNER_SIDE_CENTRE = (4, 4, 1)  # how many pixels of each kind a 3 x 3 image has
SLOTS = (4, 6, 9)


def _batch(height=H, width=W, seed=0):
    rng = np.random.default_rng(seed)
    rgb = rng.uniform(size=(N, height, width, 3)).astype(np.float32)
    gt = rng.uniform(1.0, 4.0, size=(N, height, width, 1)).astype(np.float32)
    sparse = np.where(rng.random((N, height, width, 1)) < 0.2, gt, 0.0).astype(np.float32)
    K = np.tile(np.array([[10.0, 0, (width - 1) / 2], [0, 10.0, (height - 1) / 2], [0, 0, 1]], np.float32),
                (N, 1, 1))
    return jnp.asarray(rgb), jnp.asarray(sparse), jnp.asarray(K)


def _model(**changes):
    return DepthCompletionNet(dataclasses.replace(CONFIG, **changes), rngs=nnx.Rngs(0))


@functools.partial(jax.jit, static_argnums=0)
def _run(graphdef, state, rgb, sparse, K):
    """The network's outputs, the diagnostics with their re-run depths and step 1's weights: one compilation
    (eagerly these take ~10x longer)."""
    model = nnx.merge(graphdef, state)
    outputs = model(rgb, sparse, K)
    beta, mask = model.propagation.attention_weights(*propagation_input(model, rgb, sparse), K)
    return {"d0": outputs["d0"], "depths": outputs["depths"], "beta": beta, "mask": mask,
            "diagnostics": propagation_diagnostics(model, rgb, sparse, K)}


@pytest.fixture(scope="module", params=[False, True], ids=["guidance", "image_guidance"])
def run(request):
    rgb, sparse, K = _batch()
    return sparse, jax.device_get(_run(*nnx.split(_model(image_guidance=request.param)), rgb, sparse, K))


def test_rerun_depths_and_changes_are_the_networks_own(run):
    sparse, result = run
    values, depths = result["diagnostics"], result["depths"]
    np.testing.assert_allclose(values["depths"], depths, rtol=1e-5, atol=1e-6)
    start = np.where(sparse > 0, sparse, result["d0"])  # d_0: D0 with the sparse points re-inserted
    previous = np.concatenate([start[None], depths[:-1]])
    expected = np.mean(np.abs(depths - previous), axis=(2, 3, 4)).T  # (N, T)
    np.testing.assert_allclose(values["change_m"], expected, rtol=1e-4)
    assert expected.min() > 1e-4  # the steps do move the depth, so a wrong step order would show:
    assert not np.allclose(values["change_m"][:, ::-1], expected, rtol=1e-4)  # negative control


def test_entropy_and_self_weight_of_the_attention_by_hand(run):
    _, result = run
    values = result["diagnostics"]
    beta, mask = np.asarray(result["beta"], np.float64), result["mask"]  # step 1's weights over the slots
    np.testing.assert_allclose(beta.sum(-1), 1.0, rtol=1e-5)
    assert np.all(beta[~mask] == 0)
    entropy = -np.sum(np.where(mask, beta * np.log(np.where(mask, beta, 1.0)), 0.0), axis=-1)
    np.testing.assert_allclose(values["entropy"][:, 0], entropy.mean(axis=(1, 2)), rtol=1e-4)
    np.testing.assert_allclose(values["self_weight"][:, 0], beta[..., 0].mean(axis=(1, 2)), rtol=1e-4)
    # Negative control: learned (random) attention is not uniform, so the uniform values are far off.
    uniform = np.mean(1.0 / mask.sum(-1), axis=(1, 2))
    assert np.all(np.abs(values["self_weight"][:, 0] - uniform) > 1e-3), (values["self_weight"], uniform)


@pytest.mark.parametrize("perception_3d", [True, False])
def test_without_attention_weights_are_uniform_over_the_valid_slots(perception_3d):
    model = _model(attention=False, perception_3d=perception_3d)
    rgb, sparse, K = _batch(3, 3)
    values = diagnose(model, rgb, sparse, K)
    pixels = sum(CORNER_SIDE_CENTRE)
    self_weight = sum(n / s for n, s in zip(CORNER_SIDE_CENTRE, SLOTS)) / pixels  # beta_ii = 1 / (valid + 1)
    entropy = sum(n * math.log(s) for n, s in zip(CORNER_SIDE_CENTRE, SLOTS)) / pixels  # the maximum, log slots
    np.testing.assert_allclose(values["self_weight"], self_weight, rtol=1e-5)
    np.testing.assert_allclose(values["entropy"], entropy, rtol=1e-5)
    assert abs(entropy - math.log(9)) > 0.1 and abs(self_weight - 1 / 9) > 0.05  # negative control: borders count


def test_log_record_names_each_step():
    values = {name: np.array([[1.0, 2.0], [3.0, 4.0]]) for name in DIAGNOSTIC_NAMES}
    record = log_record(values)
    assert record["prop1_change_m"] == 2.0 and record["prop2_entropy"] == 3.0
    assert len(record) == len(DIAGNOSTIC_NAMES) * 2


def test_entropy_counts_a_weight_that_underflowed_to_zero_as_zero():
    from jaxdc.model.diagnostics import attention_entropy

    beta = jnp.array([[0.5, 0.5, 0.0, 0.0]])  # the third slot is valid but its weight underflowed to 0
    mask = jnp.array([[True, True, True, False]])
    for fn in (attention_entropy, jax.jit(attention_entropy)):
        np.testing.assert_allclose(fn(beta, mask), [np.log(2.0)], rtol=1e-6)
    # Control: the plain formula is NaN there (0 * log 0), which is what the metrics once showed.
    assert np.isnan(-jnp.sum(jnp.where(mask, beta * jnp.log(beta), 0.0), axis=-1))[0]
