"""The train state (network split into graph + arrays, optimiser state, counters) and the optimiser.

The network lives as `nnx.split(model, nnx.Param, ...)`: a static GraphDef plus two nnx.State pytrees
(parameters, everything else). The state is a plain pytree, so one `jax.jit` over it is the whole train
step and orbax saves it as is.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax import nnx, struct

from jaxdc.model.network import DepthCompletionNet
from jaxdc.train.config import TrainConfig

ADAM_B1, ADAM_B2 = 0.9, 0.999  # the paper's Adam settings


@struct.dataclass
class TrainState:
    """Everything that changes during training; a pytree except the static graphdef.

    graphdef: the network structure (static: part of the jit cache key, never traced).
    params: nnx.State of the nnx.Param variables (the only thing differentiated).
    rest: nnx.State of all other network variables (empty for the GroupNorm network, kept generic).
    opt_state: optax state of `make_optimizer` (Adam moments, schedule count, current learning rate).
    step: int32 () batches consumed, skipped ones included (the data iterator position).
    rng: uint32 (2,) jax.random key of the run (config.seed), carried and checkpointed for stochastic
        layers (which would fold it with `step`); the current network has none.
    skipped: int32 () updates skipped because the loss or a gradient was not finite.
    """

    graphdef: nnx.GraphDef = struct.field(pytree_node=False)
    params: nnx.State
    rest: nnx.State
    opt_state: optax.OptState
    step: jax.Array
    rng: jax.Array
    skipped: jax.Array


def learning_rate_schedule(train: TrainConfig, steps_per_epoch: int) -> optax.Schedule:
    """train.learning_rate halved every train.lr_halving_epochs epochs (staircase), by optimiser update."""
    period = max(1, round(train.lr_halving_epochs * steps_per_epoch))
    return optax.exponential_decay(train.learning_rate, transition_steps=period, decay_rate=0.5, staircase=True)


def make_optimizer(train: TrainConfig, steps_per_epoch: int) -> optax.GradientTransformation:
    """Adam (b1 0.9, b2 0.999) on the halving schedule; the current rate is kept in the optimiser state.

    The schedule counts applied updates (a skipped step does not advance it).
    """
    schedule = learning_rate_schedule(train, steps_per_epoch)
    return optax.inject_hyperparams(optax.adam)(learning_rate=schedule, b1=ADAM_B1, b2=ADAM_B2)


def current_learning_rate(opt_state: optax.OptState) -> jax.Array:
    """The learning rate of the last applied update (the first one before any), float32 ()."""
    return opt_state.hyperparams["learning_rate"]


def build_model(config) -> DepthCompletionNet:
    """The network of a jaxdc.config.Config, initialised from config.seed."""
    return DepthCompletionNet(config.model, rngs=nnx.Rngs(config.seed))


def create_train_state(model: nnx.Module, optimizer: optax.GradientTransformation, seed: int) -> TrainState:
    """A fresh TrainState at step 0 for `model` (in training mode) and `optimizer`, on the default device.

    The arrays are committed to that device, as restored ones are: the jit cache tells committed and
    uncommitted arguments apart, and a fresh and a resumed state must share one compilation.
    """
    model.train()
    graphdef, params, rest = nnx.split(model, nnx.Param, ...)
    state = TrainState(graphdef=graphdef, params=params, rest=rest, opt_state=optimizer.init(params),
                       step=jnp.zeros((), jnp.int32), rng=jax.random.PRNGKey(seed), skipped=jnp.zeros((), jnp.int32))
    return jax.device_put(state, jax.local_devices()[0])


def model_from_state(state: TrainState) -> nnx.Module:
    """The network with the state's current variables (a new module; the state is not aliased)."""
    return nnx.merge(state.graphdef, jax.tree.map(jnp.copy, state.params), jax.tree.map(jnp.copy, state.rest))
