"""jaxdc.bench.fit_propagation: the learnability controls' loop trains the propagation alone, on the masked truth."""

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxdc.bench.fit_propagation import final_depth, fit_to_truth
from jaxdc.model.config import ModelConfig
from jaxdc.model.propagation import Propagation


def _problem(seed=0, n=2, height=8, width=10, channels=4):
    """A blurred step edge as input depth, the sharp one as truth, random guidance."""
    rng = np.random.default_rng(seed)
    gt = np.where(np.arange(width) < width // 2, 1.0, 2.0) * np.ones((n, height, 1))
    depth = gt.copy()
    depth[:, :, width // 2 - 1:width // 2 + 1] = 1.5
    K = np.broadcast_to(np.array([[10.0, 0, width / 2], [0, 10.0, height / 2], [0, 0, 1]]), (n, 3, 3))
    inputs = {"guidance": rng.normal(0, 0.1, (n, height, width, channels)), "depth": depth[..., None],
              "sparse": np.zeros((n, height, width, 1)), "K": K}
    return ({key: jnp.asarray(value, jnp.float32) for key, value in inputs.items()},
            jnp.asarray(gt[..., None], jnp.float32))


def _propagation():
    config = ModelConfig(guidance_channels=4, mlp_hidden=8, mlp_layers=2, num_neighbours=4, window_radius=1,
                         propagation_steps=2)
    return Propagation(config, rngs=nnx.Rngs(0))


def test_final_depth_is_the_last_step_of_the_unjitted_call():
    inputs, _ = _problem()
    propagation = _propagation()
    eager = propagation(inputs["guidance"], inputs["depth"], inputs["sparse"], inputs["K"])[-1]
    np.testing.assert_allclose(final_depth(propagation, inputs), eager, rtol=1e-5, atol=1e-6)
    # Control: the last step is not the input (the comparison would not catch a function returning its input).
    assert float(jnp.max(jnp.abs(eager - inputs["depth"]))) > 1e-3


def test_fit_lowers_the_masked_loss_and_leaves_the_starting_module_alone():
    inputs, gt = _problem()
    propagation = _propagation()
    start = jax.tree.map(np.asarray, nnx.state(propagation, nnx.Param))
    valid = jnp.ones(gt.shape, bool).at[:, :2].set(False)
    trained, losses = fit_to_truth(propagation, inputs, gt, valid, steps=30, learning_rate=1e-2)
    assert len(losses) == 30 and losses[-1] < 0.95 * losses[0]  # 0.88 here
    error = lambda module: float(jnp.sum(jnp.where(valid, (final_depth(module, inputs) - gt) ** 2, 0)))  # noqa: E731
    assert error(trained) < error(propagation)
    jax.tree.map(np.testing.assert_array_equal, start, jax.tree.map(np.asarray, nnx.state(propagation, nnx.Param)))
    # The mask: truth outside it is never seen (garbage there gives the same losses), inside it is.
    garbage = gt.at[:, :2].set(50.0)
    _, same = fit_to_truth(propagation, inputs, garbage, valid, steps=5, learning_rate=1e-2)
    np.testing.assert_allclose(same, losses[:5], rtol=1e-6)
    _, seen = fit_to_truth(propagation, inputs, garbage, jnp.ones(gt.shape, bool), steps=5, learning_rate=1e-2)
    assert seen[0] > 10 * losses[0]
