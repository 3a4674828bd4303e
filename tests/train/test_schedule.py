"""The learning-rate schedule: halving period in steps or in epochs, and the warning for a starved run."""

from __future__ import annotations

import dataclasses
import warnings

import jax
import numpy as np
import pytest
from tiny_setup import tiny_config

from jaxdc.config import load_config
from jaxdc.train import loop
from jaxdc.train.config import TrainConfig
from jaxdc.train.state import LOW_RATE_FRACTION, halving_period, learning_rate_schedule, schedule_warning


def test_halving_period_in_steps_wins_over_epochs():
    assert halving_period(TrainConfig(lr_halving_epochs=15), steps_per_epoch=4) == 60
    assert halving_period(TrainConfig(lr_halving_epochs=15, lr_halving_steps=100), steps_per_epoch=4) == 100
    assert halving_period(TrainConfig(lr_halving_epochs=0.1), steps_per_epoch=1) == 1  # never 0


@pytest.mark.parametrize("jitted", [False, True])
def test_schedule_halves_the_rate_every_period(jitted):
    schedule = learning_rate_schedule(TrainConfig(learning_rate=1e-3, lr_halving_steps=10), steps_per_epoch=1)
    schedule = jax.jit(schedule) if jitted else schedule
    rates = np.array([schedule(n) for n in (0, 9, 10, 19, 20, 35)])
    np.testing.assert_allclose(rates, [1e-3, 1e-3, 5e-4, 5e-4, 2.5e-4, 1.25e-4], rtol=1e-6)


def test_a_short_epoch_warns_where_the_rate_drops_below_one_percent():
    # 5 frames, batch 4: one step per epoch, so 15 epochs are 15 steps and a 300-step run starves.
    train = TrainConfig(learning_rate=1e-3, lr_halving_epochs=15, num_steps=300)
    message = schedule_warning(train, steps_per_epoch=1, num_steps=300)
    assert message is not None and "every 15 steps" in message and "at step 106 of 300" in message, message
    schedule = learning_rate_schedule(train, steps_per_epoch=1)
    # the named step (1-based 106 = update 105) is the first whose rate is below 1 % of the start
    assert schedule(105) < LOW_RATE_FRACTION * 1e-3 <= schedule(104)
    assert schedule_warning(dataclasses.replace(train, lr_halving_steps=150), 1, 300) is None
    # the boundary: the first starved update is 7 periods in (0.5**7 < 1 % <= 0.5**6)
    assert schedule_warning(TrainConfig(lr_halving_steps=10), 1, num_steps=70) is None
    assert "at step 71 of 71" in schedule_warning(TrainConfig(lr_halving_steps=10), 1, num_steps=71)


def test_shipped_configs_keep_their_rate():
    synthetic = load_config("synthetic").train
    assert synthetic.lr_halving_steps > 0  # independent of the dataset's size
    for steps_per_epoch in (1, 50, 1000):
        assert schedule_warning(synthetic, steps_per_epoch, synthetic.num_steps) is None
    # the same run with the period in epochs starves on a one-step epoch: what the step period prevents
    assert schedule_warning(dataclasses.replace(synthetic, lr_halving_steps=0), 1, synthetic.num_steps)
    for name in ("nyu", "void"):  # 60 epochs halved every 15: 1/16 of the rate at the end, whatever the data
        paper = load_config(name).train
        assert schedule_warning(paper, 100, round(paper.epochs * 100)) is None


class Stop(Exception):
    """Ends `loop.train` after its schedule check, before anything compiles."""


def test_train_warns_about_a_starving_schedule(dataset_root, tmp_path, monkeypatch):
    def stop(*args, **kwargs):
        raise Stop()

    monkeypatch.setattr(loop, "optimizer_and_step", stop)
    starving = tiny_config(dataset_root, str(tmp_path / "a"), num_steps=40, lr_halving_epochs=1)  # 4 steps/epoch
    with pytest.warns(UserWarning, match="every 4 steps: it falls below 1% .* at step 29 of 40"), pytest.raises(Stop):
        loop.train(starving)
    fine = tiny_config(dataset_root, str(tmp_path / "b"), num_steps=40, lr_halving_steps=10)
    with pytest.raises(Stop):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # any warning would fail here
            loop.train(fine)
