"""The jitted train step: every parameter learns (or only the propagation's), the loss falls, one compilation,
non-finite batches; the network's input with sparse points hidden or an image overlay."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx
from tiny_setup import synthetic_batch, tiny_config

from jaxdc.losses import total_loss
from jaxdc.train.state import build_model, create_train_state
from jaxdc.train.step import (hide_sparse_points, optimizer_and_step, overlay_texture, step_inputs,
                              trainable_gradients)

STEPS_PER_EPOCH = 4  # as the loop tests' dataset (8 frames, batch 2): the same compiled step is shared
METRICS = {"loss", "sparse_mse", "photometric", "smoothness", "photometric_coverage", "pose_valid_fraction",
           "grad_norm", "learning_rate", "finite", "skipped", "monitor_mae", "monitor_rmse"}


@pytest.fixture(scope="module")
def setup():
    config = tiny_config("unused", "unused")
    optimizer, train_step = optimizer_and_step(config.train, STEPS_PER_EPOCH, config.loss)
    return config, optimizer, train_step


def fresh_state(setup):
    config, optimizer, _ = setup
    return create_train_state(build_model(config), optimizer, config.seed)


def host(tree):
    """A host copy (the step donates its input state, so device arrays of old states are gone)."""
    return jax.tree.map(np.array, jax.device_get(tree))


def test_one_step_updates_every_parameter_and_reports_metrics(setup):
    _, _, train_step = setup
    state = fresh_state(setup)
    before = host(state.params)
    state, metrics = train_step(state, step_inputs(synthetic_batch()))
    assert set(metrics) == METRICS
    # Adam moves a parameter iff its gradient is nonzero: a leaf that did not move got no gradient.
    paths = [jax.tree_util.keystr(path) for path, _ in jax.tree_util.tree_flatten_with_path(before)[0]]
    after = jax.tree.leaves(host(state.params))
    frozen = [path for path, a, b in zip(paths, jax.tree.leaves(before), after) if np.array_equal(a, b)]
    assert frozen == [], f"parameters without gradient: {frozen}"
    assert float(metrics["finite"]) == 1.0 and float(metrics["skipped"]) == 0.0 and int(state.step) == 1
    np.testing.assert_allclose(metrics["learning_rate"], 1e-3, rtol=1e-6)
    np.testing.assert_allclose(metrics["pose_valid_fraction"], 1.0)
    assert 0.0 < float(metrics["photometric_coverage"]) <= 1.0 and float(metrics["grad_norm"]) > 0.0


def moved_parameters(before, after) -> dict[str, list[bool]]:
    """{top-level network part: per parameter leaf, whether it changed}."""
    return {part: [not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(before[part]),
                                                          jax.tree.leaves(after[part]))] for part in before}


@pytest.mark.parametrize("jit", [False, True])
def test_trainable_gradients_zero_everything_outside_the_named_part(setup, jit):
    params = fresh_state(setup).params
    grads = jax.tree.map(lambda p: jnp.ones_like(p), params)
    select = jax.jit(trainable_gradients, static_argnums=1) if jit else trainable_gradients
    kept = select(grads, "propagation")
    for part, expected in (("encoder_decoder", 0.0), ("propagation", 1.0)):
        for leaf in jax.tree.leaves(kept[part]):
            np.testing.assert_array_equal(leaf, expected)
    for a, b in zip(jax.tree.leaves(select(grads, "all")), jax.tree.leaves(grads)):
        np.testing.assert_array_equal(a, b)


def test_propagation_only_training_keeps_the_encoder_decoder_bit_for_bit(setup):
    # One step with every part trainable moves every encoder-decoder parameter (the first test), so
    # unchanged values here are the freeze, not a missing gradient.
    config, _, _ = setup
    train = dataclasses.replace(config.train, trainable="propagation")
    _, train_step = optimizer_and_step(train, STEPS_PER_EPOCH, config.loss)
    state = fresh_state(setup)
    before = host(state.params)
    for seed in range(2):
        state, metrics = train_step(state, step_inputs(synthetic_batch(seed)))
    moved = moved_parameters(before, host(state.params))
    assert not any(moved["encoder_decoder"]), "a frozen encoder-decoder parameter changed"
    assert all(moved["propagation"]), moved["propagation"]
    assert float(metrics["finite"]) == 1.0 and float(metrics["grad_norm"]) > 0.0


def test_steps_lower_the_loss_and_compile_once(setup):
    _, _, train_step = setup
    state, batch = fresh_state(setup), step_inputs(synthetic_batch(1))
    losses = []
    for _ in range(8):
        state, metrics = train_step(state, batch)
        losses.append(float(metrics["loss"]))
    assert losses[-1] < 0.85 * losses[0], losses
    assert train_step._cache_size() == 1  # eight steps (and the other tests' steps), one compilation
    # (a resumed state's share of it: test_loop.py)


def test_non_finite_batch_skips_the_update_and_is_counted(setup):
    _, _, train_step = setup
    state, _ = train_step(fresh_state(setup), step_inputs(synthetic_batch(2)))
    before = host((state.params, state.opt_state))
    poisoned = step_inputs(synthetic_batch(3))
    poisoned["rgb"][0, 3, 4, 1] = np.nan
    state, metrics = train_step(state, poisoned)
    assert float(metrics["finite"]) == 0.0 and float(metrics["skipped"]) == 1.0
    assert int(state.step) == 2 and int(state.skipped) == 1  # the batch counts as consumed
    for a, b in zip(jax.tree.leaves(before), jax.tree.leaves(host((state.params, state.opt_state)))):
        np.testing.assert_array_equal(a, b)  # parameters and Adam state untouched, bit for bit
    state, metrics = train_step(state, step_inputs(synthetic_batch(4)))
    assert float(metrics["finite"]) == 1.0 and int(state.skipped) == 1
    assert np.all(np.isfinite(np.concatenate([np.ravel(x) for x in jax.tree.leaves(host(state.params))])))


def test_hide_sparse_points_drops_a_fraction_and_invents_nothing():
    rng = np.random.default_rng(0)
    sparse = np.where(rng.random((2, 64, 64, 1)) < 0.25, 1.0 + rng.random((2, 64, 64, 1)), 0.0).astype(np.float32)
    hide = jax.jit(hide_sparse_points, static_argnums=2)
    key = jax.random.PRNGKey(3)
    hidden = np.asarray(hide(sparse, key, 0.5))
    kept = hidden > 0
    assert np.all(hidden[kept] == sparse[kept])  # survivors keep their exact depth
    assert not np.any(kept & (sparse == 0))  # no point appears where there was none
    assert 0.4 < kept.sum() / (sparse > 0).sum() < 0.6
    np.testing.assert_array_equal(hidden, hide(sparse, key, 0.5))  # a pure function of the key
    assert not np.array_equal(hidden, hide(sparse, jax.random.PRNGKey(4), 0.5))
    np.testing.assert_array_equal(hide(sparse, key, 0.0), sparse)


@pytest.mark.parametrize("jit", [False, True])
def test_overlay_texture_is_a_bounded_screen_texture_drawn_from_the_key(jit):
    rng = np.random.default_rng(1)
    rgb = (0.3 + 0.4 * rng.random((3, 40, 56, 3))).astype(np.float32)  # clear of 0 and 1: no clipping at 0.3
    overlay = jax.jit(overlay_texture, static_argnums=2) if jit else overlay_texture
    key = jax.random.PRNGKey(5)
    out = np.asarray(overlay(rgb, key, 0.3))
    added = out - rgb
    assert np.all((out >= 0) & (out <= 1)) and np.abs(added).max() <= 0.3 + 1e-6
    # The texture does not depend on the image: the same key adds the same texture to another image.
    np.testing.assert_allclose(np.asarray(overlay(rgb[:, :, ::-1], key, 0.3)) - rgb[:, :, ::-1], added, atol=1e-6)
    np.testing.assert_allclose(np.asarray(overlay_texture(rgb, key, 0.3)), out, atol=1e-6)  # jitted = not
    # A texture, not a shift: it varies across each image (a constant offset would have no edges), unlike
    # the unchanged input of amplitude 0 and the other key's texture.
    assert np.all(added.reshape(3, -1).std(axis=1) > 1e-3), added.reshape(3, -1).std(axis=1)
    np.testing.assert_array_equal(overlay(rgb, key, 0.0), rgb)
    assert np.abs(np.asarray(overlay(rgb, jax.random.PRNGKey(6), 0.3)) - out).max() > 0.01


def test_with_an_image_overlay_the_network_sees_the_texture_and_the_loss_the_clean_frames(setup):
    config, _, plain_step = setup
    loss_config = dataclasses.replace(config.loss, image_overlay=0.5)
    _, train_step = optimizer_and_step(config.train, STEPS_PER_EPOCH, loss_config)
    state = fresh_state(setup)
    for seed in range(4):  # a freshly initialised network hardly reads its image; a few steps in, it does
        state, _ = plain_step(state, step_inputs(synthetic_batch(seed)))
    batch = step_inputs(synthetic_batch(5))
    key = jax.random.fold_in(state.rng, state.step)
    textured = overlay_texture(jnp.asarray(batch["rgb"]), jax.random.fold_in(key, 1), 0.5)
    sparse = hide_sparse_points(jnp.asarray(batch["sparse"]), key, loss_config.sparse_holdout)
    model = nnx.merge(state.graphdef, state.params, state.rest)

    def loss_of(image_input, photometric_rgb):
        outputs = model(image_input, sparse, jnp.asarray(batch["K"]))
        return float(total_loss(outputs, dict(batch, rgb=photometric_rgb), loss_config)[0])

    expected = loss_of(textured, batch["rgb"])
    wrong = {"the clean input": loss_of(batch["rgb"], batch["rgb"]),
             "the textured photometric target": loss_of(textured, textured)}
    _, metrics = train_step(state, batch)
    np.testing.assert_allclose(float(metrics["loss"]), expected, rtol=1e-5)  # measured: 1e-7 apart
    for what, value in wrong.items():  # each mistake moves the loss 10x the tolerance or more (clean input: 5e-4)
        assert abs(value - expected) > 1e-4 * expected, what
