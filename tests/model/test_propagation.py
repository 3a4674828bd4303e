"""3-D perceptual propagation: efficient == per-edge form, ablation switches, sparse re-insertion, remat."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from jaxdc.geometry import backproject, gather_neighbours, topk_neighbours_2d, topk_neighbours_3d
from jaxdc.model.config import ModelConfig
from jaxdc.model.diagnostics import attention_entropy
from jaxdc.model.propagation import Propagation, row_blocks

H, W, C = 12, 14, 6
BASE = ModelConfig(guidance_channels=C, mlp_hidden=8, propagation_steps=4, num_neighbours=5, window_radius=2)


def _inputs(seed: int, n: int = 2):
    """Random features, a random depth (distinct 3-D distances, so no top-k ties), 10% sparse, K per sample."""
    rng = np.random.default_rng(seed)
    x = jnp.asarray(rng.normal(size=(n, H, W, C)), jnp.float32)
    depth = jnp.asarray(rng.uniform(1.0, 3.0, size=(n, H, W, 1)), jnp.float32)
    sparse = jnp.where(jnp.asarray(rng.random((n, H, W, 1)) < 0.1), depth * 1.1, 0.0)
    K = np.tile(np.array([[15.0, 0, 6.5], [0, 16.0, 5.5], [0, 0, 1]], np.float32), (n, 1, 1))
    K[1, 0, 0] = 20.0  # per-sample intrinsics
    return x, depth, sparse, jnp.asarray(K)


# Block sizes count the pixels of both images of the batch: 2 * H * W is one block, 2 * 3 * W four of 3 rows.
@pytest.mark.parametrize("attention,perception_3d,layers,block_pixels",
                         [(True, True, 3, 2 * H * W), (True, True, 3, 2 * 3 * W), (True, False, 2, 2 * H * W),
                          (False, True, 3, 2 * H * W)])
def test_efficient_matches_per_edge_one_step(attention, perception_3d, layers, block_pixels):
    config = dataclasses.replace(BASE, attention=attention, perception_3d=perception_3d, mlp_layers=layers,
                                 propagation_block_pixels=block_pixels)
    prop = Propagation(config, rngs=nnx.Rngs(1))
    x, depth, sparse, K = _inputs(0)
    fast = prop.step(x, depth, sparse, K, per_edge=False)
    slow = prop.step(x, depth, sparse, K, per_edge=True)
    for a, b in zip(fast, slow):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-5, rtol=1e-5)
    assert float(jnp.max(jnp.abs(fast[1] - depth))) > 1e-3  # the step did change the depth


def test_efficient_matches_per_edge_all_steps():
    config = dataclasses.replace(BASE, propagation_steps=6, propagation_block_pixels=2 * 4 * W)
    prop = Propagation(config, rngs=nnx.Rngs(2))
    x, depth, sparse, K = _inputs(1)
    run = jax.jit(lambda per_edge: prop(x, depth, sparse, K, per_edge=per_edge), static_argnums=0)
    fast, slow = run(False), run(True)
    assert fast.shape == (6, 2, H, W, 1) and fast.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(fast), np.asarray(slow), atol=1e-5, rtol=1e-5)


def test_without_attention_weights_are_uniform():
    # k = 12 of 24 window candidates: corner pixels (8 in-image candidates) have invalid slots.
    config = dataclasses.replace(BASE, attention=False, replace_sparse=False, num_neighbours=12)
    prop = Propagation(config, rngs=nnx.Rngs(0))
    assert prop.psi is None
    x, depth, sparse, K = _inputs(2)
    _, new_depth = prop.step(x, depth, sparse, K)
    nbrs = topk_neighbours_3d(backproject(depth, K), depth > 0, config.num_neighbours, config.window_radius)
    valid = np.asarray(nbrs.valid, np.float32)
    d_j = np.asarray(gather_neighbours(depth, nbrs.index))[..., 0]
    expected = (np.asarray(depth)[..., 0] + (d_j * valid).sum(-1)) / (1.0 + valid.sum(-1))
    assert valid.min() == 0.0  # border pixels have fewer valid neighbours: the mean must skip those slots
    np.testing.assert_allclose(np.asarray(new_depth)[..., 0], expected, rtol=1e-6, atol=1e-6)


def test_attention_logit_scale_keeps_the_initial_attention_and_speeds_up_its_learning():
    x, depth, sparse, K = _inputs(3)
    plain = Propagation(BASE, rngs=nnx.Rngs(4))
    scaled = Propagation(dataclasses.replace(BASE, attention_logit_scale=4.0), rngs=nnx.Rngs(4))
    weights = lambda prop: np.asarray(prop.attention_weights(x, depth, K)[0])  # noqa: E731
    # Same weights at initialisation (the kernel is divided by 4, the logits multiplied by 4: exact in binary).
    np.testing.assert_allclose(weights(scaled), weights(plain), rtol=1e-6, atol=1e-7)
    # One equal change of psi's last kernel (what Adam's first step does to every entry, +-lr) moves the scaled
    # model's logits 4 times as far: here the attention's entropy falls further.
    for prop in (plain, scaled):
        prop.psi.last.kernel[...] = prop.psi.last.kernel[...] + 0.5 * jnp.sign(prop.psi.last.kernel[...])
    entropy = lambda prop: float(jnp.mean(attention_entropy(*prop.attention_weights(x, depth, K))))  # noqa: E731
    assert entropy(scaled) < entropy(plain) - 0.05
    # Control: the weights do depend on the scale once the kernels are equal.
    scaled.psi.last.kernel[...] = plain.psi.last.kernel[...]
    assert np.abs(weights(scaled) - weights(plain)).max() > 1e-3


def test_perception_2d_uses_image_distance_neighbours():
    # Two fronto-parallel planes at 1 m (left) and 3 m (right), a slight slope breaking distance ties.
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    depth = np.where(u < W // 2, 1.0 + 0.001 * v, 3.0 + 0.001 * v)[None, :, :, None]
    depth = jnp.asarray(np.repeat(depth, 2, axis=0))
    _, _, _, K = _inputs(0)
    index_2d = Propagation(dataclasses.replace(BASE, perception_3d=False), rngs=nnx.Rngs(0)).neighbours(depth, K)[0]
    index_3d = Propagation(BASE, rngs=nnx.Rngs(0)).neighbours(depth, K)[0]
    pattern = topk_neighbours_2d(H, W, BASE.num_neighbours, BASE.window_radius).index
    np.testing.assert_array_equal(np.broadcast_to(np.asarray(index_2d), (2, H, W, BASE.num_neighbours)),
                                  np.broadcast_to(np.asarray(pattern), (2, H, W, BASE.num_neighbours)))
    # Next to the discontinuity the 2-D pattern crosses it, the 3-D neighbours stay on their own plane.
    edge = np.asarray(index_2d)[0, 4:8, W // 2 - 1]
    assert (edge % W >= W // 2).any()
    assert (np.asarray(index_3d)[:, 4:8, W // 2 - 1] % W < W // 2).all()
    assert not np.array_equal(np.asarray(index_3d)[0], np.asarray(index_2d)[0])


def test_fixed_neighbours_add_the_image_ring_to_the_3d_set():
    # The planes of the test above: with the 4-ring fixed the pixels next to the discontinuity see across it.
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    depth = jnp.asarray(np.repeat(np.where(u < W // 2, 1.0 + 0.001 * v, 3.0 + 0.001 * v)[None, :, :, None], 2, axis=0))
    x, _, sparse, K = _inputs(0)
    config = dataclasses.replace(BASE, fixed_neighbours=4)
    prop = Propagation(config, rngs=nnx.Rngs(1))
    index = np.asarray(prop.neighbours(depth, K)[0])
    expected = topk_neighbours_3d(backproject(depth, K), depth > 0, BASE.num_neighbours, BASE.window_radius, fixed=4)
    np.testing.assert_array_equal(index, np.asarray(expected.index))
    assert (index[:, 4:8, W // 2 - 1] % W >= W // 2).any()  # the 3-D set alone never does (test above)
    # The efficient form computes the same step over these slots as the literal per-edge one.
    fast, slow = (prop.step(x, depth, sparse, K, per_edge=per_edge) for per_edge in (False, True))
    for a, b in zip(fast, slow):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-5, rtol=1e-5)
    assert ModelConfig(fixed_neighbours=9).problems() and not ModelConfig(fixed_neighbours=8).problems()


@pytest.mark.parametrize("replace", [True, False])
def test_replace_sparse_reinserts_measurements(replace):
    prop = Propagation(dataclasses.replace(BASE, replace_sparse=replace), rngs=nnx.Rngs(0))
    x, depth, sparse, K = _inputs(3)
    depths = np.asarray(jax.jit(lambda: prop(x, depth, sparse, K))())
    mask = np.broadcast_to(np.asarray(sparse) > 0, depths.shape)
    target = np.broadcast_to(np.asarray(sparse), depths.shape)
    if replace:
        np.testing.assert_array_equal(depths[mask], target[mask])
    else:
        assert np.abs(depths[mask] - target[mask]).min() > 1e-4


def test_remat_and_row_blocks_give_same_values_and_gradients():
    x, depth, sparse, K = _inputs(4)
    grads, outputs = [], []
    # One block; 3.5 rows of the 2 images -> four blocks of three (rows per block divide H = 12)
    for remat, block_pixels in ((False, 2 * H * W), (True, 2 * 7 * W // 2)):
        config = dataclasses.replace(BASE, remat=remat, propagation_block_pixels=block_pixels)
        prop = Propagation(config, rngs=nnx.Rngs(3))
        jaxpr = str(jax.make_jaxpr(lambda: prop(x, depth, sparse, K))())
        assert ("remat" in jaxpr) == remat  # one checkpointed scan body
        value, grad = nnx.jit(nnx.value_and_grad(lambda p: jnp.mean(p(x, depth, sparse, K) ** 2)))(prop)
        outputs.append(float(value))
        grads.append(jax.tree.leaves(nnx.state(grad, nnx.Param)))
    np.testing.assert_allclose(outputs[0], outputs[1], rtol=1e-6)
    for a, b in zip(*grads):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)


def test_row_blocks_are_the_fewest_equal_blocks_within_the_pixel_budget():
    assert row_blocks(1, 228, 304, 4096) == 19  # 12 rows, 3648 pixels (19 rows would be 5776)
    assert row_blocks(1, 480, 640, 4096) == 80  # 6 rows
    assert row_blocks(4, 96, 128, 4096) == 12  # 8 rows of 4 images
    assert row_blocks(2, 12, 14, 2 * 12 * 14) == 1
    assert row_blocks(1, 13, 14, 12 * 14) == 13  # a prime height: one row per block
    assert row_blocks(1, 6, 5000, 4096) == 6  # a row alone exceeds the budget
