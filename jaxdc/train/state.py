"""The train state (network split into graph + arrays, optimiser state, counters) and the optimiser.

The network lives as `nnx.split(model, nnx.Param, ...)`: a static GraphDef plus two nnx.State pytrees
(parameters, everything else). The state is a plain pytree, so one `jax.jit` over it is the whole train
step and orbax saves it as is.
"""

from __future__ import annotations

import math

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


# A schedule that takes the rate below this fraction of train.learning_rate before the last step is
# reported (`schedule_warning`): from there on a run barely learns.
LOW_RATE_FRACTION = 0.01


def halving_period(train: TrainConfig, steps_per_epoch: int) -> int:
    """Optimiser updates between two halvings: train.lr_halving_steps if > 0, else lr_halving_epochs epochs."""
    if train.lr_halving_steps > 0:
        return train.lr_halving_steps
    return max(1, round(train.lr_halving_epochs * steps_per_epoch))


def learning_rate_schedule(train: TrainConfig, steps_per_epoch: int) -> optax.Schedule:
    """train.learning_rate halved every `halving_period` updates (staircase), by optimiser update."""
    return optax.exponential_decay(train.learning_rate, transition_steps=halving_period(train, steps_per_epoch),
                                   decay_rate=0.5, staircase=True)


def schedule_warning(train: TrainConfig, steps_per_epoch: int, num_steps: int) -> str | None:
    """Why the schedule starves a run of `num_steps` updates, or None when it does not.

    The staircase rate is lr * 0.5**(n // period) at update n (0-based), below LOW_RATE_FRACTION of lr
    from the first update with 0.5**(n // period) < LOW_RATE_FRACTION on. A short epoch (few frames)
    makes an epoch-based period short, which is how a small dataset loses its learning rate unnoticed.
    """
    period = halving_period(train, steps_per_epoch)
    halvings = math.floor(math.log2(1.0 / LOW_RATE_FRACTION)) + 1  # the first n // period with rate < 1 %
    first_low = halvings * period
    if first_low >= num_steps:
        return None
    source = (f"train.lr_halving_steps = {train.lr_halving_steps}" if train.lr_halving_steps > 0 else
              f"train.lr_halving_epochs = {train.lr_halving_epochs:g} at {steps_per_epoch} steps per epoch")
    return (f"{source} halves the learning rate every {period} steps: it falls below "
            f"{LOW_RATE_FRACTION:.0%} of train.learning_rate = {train.learning_rate:g} at step {first_low + 1} of "
            f"{num_steps}, and the rest of the run barely learns; set train.lr_halving_steps (e.g. "
            f"{max(1, num_steps // 2)}) to choose the decay in steps")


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
