"""Config validation at load: a value no run can use is a ConfigError naming the field."""

from __future__ import annotations

import pytest

from jaxdc.config import Config, ConfigError, apply_overrides, load_config, validate_config


@pytest.mark.parametrize("name", ["synthetic", "nyu", "void"])
def test_shipped_configs_are_valid(name):
    assert validate_config(load_config(name)) == load_config(name)


@pytest.mark.parametrize("override, field", [
    ("train.learning_rate=-0.001", "train.learning_rate"),
    ("train.learning_rate=0", "train.learning_rate"),
    ("train.learning_rate=float('nan')", None),  # not a literal: an override error, also exit 2
    ("train.num_steps=-5", "train.num_steps"),
    ("train.batch_size=0", "train.batch_size"),
    ("train.max_nonfinite_steps=0", "train.max_nonfinite_steps"),
    ("train.epochs=0", "train.epochs"),
    ("train.lr_halving_steps=-100", "train.lr_halving_steps"),
    ("train.trainable='encoder'", "train.trainable"),
    ("loss.sparse_holdout=1.0", "loss.sparse_holdout"),
    ("loss.sparse_holdout=-0.1", "loss.sparse_holdout"),
    ("loss.gamma_photometric=-1", "loss.gamma_photometric"),
    ("loss.photometric_reduction='median'", "loss.photometric_reduction"),
    ("loss.photometric_ssim=1.5", "loss.photometric_ssim"),
    ("loss.image_overlay=1.5", "loss.image_overlay"),
    ("loss.image_overlay=-0.2", "loss.image_overlay"),
    ("loss.step_weights=(1.0, 1.0)", "loss.step_weights"),  # the synthetic model has 6 steps
    ("data.flip_prob=1.5", "data.flip_prob"),
    ("data.scale_range=(1.2, 1.0)", "data.scale_range"),
    ("data.adjacent_offsets=(0, 2)", "data.adjacent_offsets"),
    ("data.eval_height=64", "data.eval_width"),
    ("data.dataset='kitti'", "data.dataset"),
    ("model.encoder_depth=50", "model.encoder_depth"),
    ("model.mlp_layers=1", "model.mlp_layers"),
    ("eval.protocol='kitti'", "eval.protocol"),
    ("eval.sparsity=(0,)", "eval.sparsity"),
    ("poses.ratio=1.5", "poses.ratio"),
])
def test_nonsense_values_are_refused_naming_the_field(override, field):
    with pytest.raises(ConfigError) as error:
        load_config("synthetic", [override])
    if field is not None:
        assert str(error.value).startswith(field + "="), str(error.value)


def test_the_boundaries_themselves_are_accepted():
    # negative control: the edge of every range above is a usable value and must stay accepted
    load_config("synthetic", ["train.num_steps=0", "loss.sparse_holdout=0.0", "loss.sparse_holdout=0.999",
                              "data.flip_prob=1.0", "data.scale_range=(1.0, 1.0)", "loss.gamma_photometric=0",
                              "data.eval_height=64", "data.eval_width=64", "train.max_nonfinite_steps=1",
                              "loss.image_overlay=0.0", "loss.image_overlay=1.0"])


def test_every_problem_is_listed_in_one_message():
    config = apply_overrides(Config(), ["train.learning_rate=-1.0", "train.num_steps=-5"])
    with pytest.raises(ConfigError, match=r"^train\.num_steps=-5: must be >= 0; train\.learning_rate=-1\.0"):
        validate_config(config)


@pytest.mark.parametrize("override, message", [
    ("data.adjacent_offsets=(1.5, 2)", "expected elements of type int, got float 1.5"),
    ("data.adjacent_offsets=('a',)", "expected elements of type int, got str"),
    ("data.adjacent_offsets=(True, 2)", "expected elements of type int, got bool"),
    ("data.scale_range=(1.0, 1.1, 1.2)", "expected 2 elements, got 3"),
    ("eval.sparsity=(200, 'x')", "expected elements of type int"),
])
def test_tuple_overrides_check_their_elements(override, message):
    with pytest.raises(ConfigError, match=message):
        apply_overrides(Config(), [override])


def test_tuple_overrides_of_the_right_types_pass_and_ints_become_floats():
    config = apply_overrides(Config(), ["data.scale_range=(1, 1.2)", "data.adjacent_offsets=[-1, 1]"])
    assert config.data.scale_range == (1.0, 1.2) and all(isinstance(v, float) for v in config.data.scale_range)
    assert config.data.adjacent_offsets == (-1, 1)
