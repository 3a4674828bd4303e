"""The single jitted train step: (state, batch) -> (state, metrics).

Forward (nnx.merge of the state's graph and arrays), Eq. 12 loss on every propagation step, gradients,
one Adam update. A step whose loss or gradients are not finite keeps the old parameters, optimiser state
and other variables (a `jnp.where` over the trees) and increments `skipped`; `step` always advances
because the batch was consumed.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from jaxdc.losses import LossConfig, total_loss
from jaxdc.train.config import TrainConfig
from jaxdc.train.state import TrainState, current_learning_rate, halving_period, make_optimizer

# Batch keys the step reads (the pipeline's `index` stays on the host). gt only feeds monitor metrics.
STEP_KEYS = ("rgb", "sparse", "K", "rgb_adj", "pose", "pose_valid", "gt")


def step_inputs(batch: dict) -> dict:
    """The arrays of a pipeline batch the step reads, as float32 numpy (stable dtypes: one compilation)."""
    return {key: np.asarray(batch[key], np.float32) for key in STEP_KEYS}


def _monitor(prediction: jax.Array, gt: jax.Array) -> dict:
    """MAE and RMSE (metres) of the final depth where gt > 0: watched, never trained on (0 without gt)."""
    mask = (gt > 0).astype(prediction.dtype)
    count = jnp.maximum(jnp.sum(mask), 1.0)
    error = jax.lax.stop_gradient(prediction) - gt
    return {"monitor_mae": jnp.sum(mask * jnp.abs(error)) / count,
            "monitor_rmse": jnp.sqrt(jnp.sum(mask * jnp.square(error)) / count)}


def hide_sparse_points(sparse: jax.Array, key: jax.Array, fraction: float) -> jax.Array:
    """The network's sparse input: `sparse` (B,H,W,1) metres with each point dropped with probability `fraction`.

    The dropped points stay in the loss targets. With the sparse depths re-inserted into every propagation
    output, the points the network sees give the sparse term exactly zero there; the hidden ones are what
    supervises propagation (and D0) at pixels without a measurement, which is the task at test time.
    """
    if fraction <= 0.0:
        return sparse
    keep = jax.random.uniform(key, sparse.shape) >= fraction
    return jnp.where(keep, sparse, 0.0)


# Cell sizes (pixels) of the overlay's two noise layers: fine mottling and blobs of about a tenth of the image.
_OVERLAY_CELLS = (4, 12)


def overlay_texture(rgb: jax.Array, key: jax.Array, amplitude: float) -> jax.Array:
    """The network's image input: `rgb` (B,H,W,3) in [0,1] plus a random texture fixed to the screen, clipped to [0,1].

    Per sample: value noise at two cell sizes (`_OVERLAY_CELLS`, bilinear from a coarse uniform grid), mixed
    with blobs thresholded from the coarse layer (sharp edges), centred on 0, tinted by a random colour and scaled
    by a strength drawn uniformly from [0, amplitude]. Its edges lie wherever the noise puts them, never on a
    depth edge more often than by chance, so a network that reads depth edges off colour edges is penalised for
    it on the texture. Only the input changes; the photometric term compares the clean frames.
    """
    if amplitude <= 0.0:
        return rgb
    batch, height, width, _ = rgb.shape
    *layer_keys, mix_key, tint_key, strength_key = jax.random.split(key, len(_OVERLAY_CELLS) + 3)
    layers = []
    for cell, layer_key in zip(_OVERLAY_CELLS, layer_keys):
        coarse = jax.random.uniform(layer_key, (batch, -(-height // cell) + 1, -(-width // cell) + 1, 1))
        layers.append(jax.image.resize(coarse, (batch, height, width, 1), "linear"))
    smooth = sum(layers) / len(layers) - 0.5
    blobs = (layers[-1] > 0.5).astype(rgb.dtype) - 0.5
    mix = jax.random.uniform(mix_key, (batch, 1, 1, 1))
    tint = jax.random.uniform(tint_key, (batch, 1, 1, 3), minval=0.5, maxval=1.0)
    strength = jax.random.uniform(strength_key, (batch, 1, 1, 1), maxval=amplitude)
    texture = (mix * blobs + (1.0 - mix) * 2.0 * smooth) * tint * strength
    return jnp.clip(rgb + texture, 0.0, 1.0)


def _select(keep_new: jax.Array, new, old):
    return jax.tree.map(lambda a, b: jnp.where(keep_new, a, b), new, old)


def trainable_gradients(grads: nnx.State, trainable: str) -> nnx.State:
    """`grads` with every parameter outside `trainable` (train.trainable) zeroed; unchanged for "all".

    Adam turns a gradient that was always zero into an update of exactly zero (its moments stay 0), so
    the frozen parameters keep their values bit for bit, the optimiser state keeps its structure (a
    checkpoint of either mode restores the same way), and XLA drops the backward pass they no longer need.
    """
    if trainable == "all":
        return grads
    return jax.tree_util.tree_map_with_path(
        lambda path, g: g if path[0].key == trainable else jnp.zeros_like(g), grads)


def train_step_fn(optimizer: optax.GradientTransformation, loss_config: LossConfig, trainable: str = "all"
                  ) -> Callable[[TrainState, dict], tuple[TrainState, dict]]:
    """The un-jitted step for `optimizer` and `loss_config` (wrap it with jax.jit and shardings to run).

    trainable: train.trainable, the parameters that learn (`trainable_gradients`).

    batch: `step_inputs` arrays: rgb (B,H,W,3), sparse (B,H,W,1), K (B,3,3), rgb_adj (B,J,H,W,3),
    pose (B,J,4,4), pose_valid (B,J), gt (B,H,W,1). Metrics are float32 scalars: the loss terms of
    `total_loss`, grad_norm (global L2 norm of the trainable parameters' gradients), learning_rate (of
    this update), finite (1 if the update was applied), skipped (updates skipped so far), monitor_mae /
    monitor_rmse.
    """

    def step(state: TrainState, batch: dict) -> tuple[TrainState, dict]:
        step_key = jax.random.fold_in(state.rng, state.step)
        sparse_input = hide_sparse_points(batch["sparse"], step_key, loss_config.sparse_holdout)
        image_input = overlay_texture(batch["rgb"], jax.random.fold_in(step_key, 1), loss_config.image_overlay)

        def loss_fn(params):
            model = nnx.merge(state.graphdef, params, state.rest)
            outputs = model(image_input, sparse_input, batch["K"])
            loss, metrics = total_loss(outputs, batch, loss_config)
            rest = nnx.state(model, nnx.Not(nnx.Param))
            return loss, (metrics, rest, outputs["depths"][-1])

        (loss, (metrics, rest, prediction)), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
        grads = trainable_gradients(grads, trainable)
        grad_norm = optax.tree.norm(grads)
        finite = jnp.isfinite(loss) & jnp.isfinite(grad_norm)  # a NaN/inf anywhere makes the norm non-finite
        updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        skipped = state.skipped + (~finite).astype(jnp.int32)
        new_state = state.replace(
            params=_select(finite, params, state.params),
            rest=_select(finite, rest, state.rest),
            opt_state=_select(finite, opt_state, state.opt_state),
            step=state.step + 1,
            skipped=skipped,
        )
        metrics = dict(metrics)
        metrics.update(_monitor(prediction, batch["gt"]))
        metrics.update(grad_norm=grad_norm, learning_rate=current_learning_rate(opt_state),
                       finite=finite.astype(jnp.float32), skipped=skipped.astype(jnp.float32))
        return new_state, metrics

    return step


def make_train_step(optimizer: optax.GradientTransformation, loss_config: LossConfig, trainable: str = "all"
                    ) -> Callable[[TrainState, dict], tuple[TrainState, dict]]:
    """`train_step(state, batch) -> (state, metrics)`: `train_step_fn` under one jax.jit, state donated.

    The input state's buffers are reused for the output: do not touch the passed-in state afterwards.
    Stable shapes and dtypes (`step_inputs`) give exactly one compilation per run.
    """
    return jax.jit(train_step_fn(optimizer, loss_config, trainable), donate_argnums=0)


@functools.lru_cache(maxsize=16)
def _optimizer_and_step(learning_rate: float, period: int, loss_config: LossConfig, trainable: str):
    optimizer = make_optimizer(TrainConfig(learning_rate=learning_rate, lr_halving_steps=period), steps_per_epoch=1)
    return optimizer, make_train_step(optimizer, loss_config, trainable)


def optimizer_and_step(train: TrainConfig, steps_per_epoch: int, loss_config: LossConfig):
    """(optimizer, train_step) for these settings, shared within the process.

    Repeated `train()` calls with the same optimiser and loss settings (a resumed run, ablations, tests)
    reuse one jitted step, so they compile once; the workdir and loop settings do not matter, nor how
    the halving period was given (in steps or in epochs).
    """
    return _optimizer_and_step(train.learning_rate, halving_period(train, steps_per_epoch), loss_config,
                               train.trainable)
