"""The experiment config: one typed dataclass per layer, composed here, loaded from `configs/*.py`.

A config file is plain Python with a `get_config() -> Config`. Command lines override single fields
with `--set section.field=value`; the value is parsed as a Python literal and must match the field's
type. An unknown section or field is an error (a typo must never be silently ignored). A loaded config
is validated (`validate_config`): a value no run can use is a ConfigError naming the field.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib.util
import json
import os
import typing
from typing import Any

from jaxdc.data.config import DataConfig
from jaxdc.errors import ConfigError
from jaxdc.eval.config import EvalConfig
from jaxdc.losses.config import LossConfig
from jaxdc.model.config import ModelConfig
from jaxdc.poses.config import PoseConfig
from jaxdc.train.config import TrainConfig


@dataclasses.dataclass(frozen=True)
class Config:
    name: str = "synthetic"  # experiment name; used for default output folders
    seed: int = 0  # master seed: host numpy Generators and device jax.random keys derive from it
    # The paper's published recipe (configs/nyu.py, configs/void.py): a diagnostic that replaces the method
    # (loss.supervision = "gt_ceiling") is refused unless this is explicitly set False.
    paper_recipe: bool = False
    data: DataConfig = dataclasses.field(default_factory=DataConfig)  # dataset, sampling, augmentation, pipeline
    poses: PoseConfig = dataclasses.field(default_factory=PoseConfig)  # offline SIFT + PnP/RANSAC stage
    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)  # encoder-decoder and propagation
    loss: LossConfig = dataclasses.field(default_factory=LossConfig)  # weights of the three loss terms
    train: TrainConfig = dataclasses.field(default_factory=TrainConfig)  # optimiser, schedule, loop, checkpoints
    eval: EvalConfig = dataclasses.field(default_factory=EvalConfig)  # protocol and test-time sampling


_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
# Where the shipped configs are: the repository's top-level configs/ in a source checkout or an editable
# install; inside the package (`jaxdc/configs/`, see setup.py) after a regular `pip install .`.
CONFIGS_DIRS = (os.path.join(os.path.dirname(_PACKAGE_DIR), "configs"), os.path.join(_PACKAGE_DIR, "configs"))


def resolve_config_path(path: str | os.PathLike, configs_dirs: tuple[str, ...] = CONFIGS_DIRS) -> str:
    """A config path as given, else the same name (or `NAME` -> `NAME.py`) among the shipped configs
    (the first of `configs_dirs` that has it)."""
    path = os.fspath(path)
    if os.path.isfile(path):
        return path
    name = os.path.basename(path)
    for folder in configs_dirs:
        for candidate in (os.path.join(folder, name), os.path.join(folder, name + ".py")):
            if os.path.isfile(candidate):
                return candidate
    raise ConfigError(f"{path}: config file not found (nor among the shipped configs)")


def load_config(path: str | os.PathLike, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Runs `get_config()` from a Python config file, then applies `section.field=value` overrides.

    `path` may also name a shipped config (`resolve_config_path`): `synthetic` or `nyu.py`.
    """
    path = resolve_config_path(path)
    spec = importlib.util.spec_from_file_location(f"_jaxdc_config_{abs(hash(path))}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not hasattr(module, "get_config"):
        raise ConfigError(f"{path}: config file defines no get_config()")
    config = module.get_config()
    if not isinstance(config, Config):
        raise ConfigError(f"{path}: get_config() returned {type(config).__name__}, not jaxdc.config.Config")
    return validate_config(apply_overrides(config, overrides))


def validate_config(config: Config) -> Config:
    """Returns `config` unchanged; ConfigError listing every field whose value no run can use.

    The ranges live with each section (`problems()` of its config class); the checks that need another
    layer's constants (protocol names, pose-stage options, one weight per propagation step) are here.
    """
    from jaxdc.eval.metrics import PROTOCOLS
    from jaxdc.poses.estimate import validate_pose_config

    problems = []
    for section in (config.data, config.model, config.loss, config.train, config.eval):
        problems += section.problems()
    if config.eval.protocol not in PROTOCOLS:
        problems.append(f"eval.protocol={config.eval.protocol!r}: must be one of {tuple(PROTOCOLS)}")
    steps = config.model.propagation_steps
    if config.loss.step_weights and len(config.loss.step_weights) != steps:
        problems.append(f"loss.step_weights={config.loss.step_weights!r}: needs one weight per propagation step "
                        f"(model.propagation_steps={steps}) or none")
    try:
        validate_pose_config(config.poses)
    except ValueError as e:
        problems.append(str(e))
    if problems:
        raise ConfigError("; ".join(problems))
    return config


def apply_overrides(config: Config, overrides: list[str] | tuple[str, ...]) -> Config:
    """Returns a copy of `config` with each `a.b=value` override applied (values as Python literals)."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected section.field=value")
        key, raw = item.split("=", 1)
        *sections, field = key.strip().split(".")
        parents = [config]
        for section in sections:
            parents.append(_child(parents[-1], section, key))
        target = parents[-1]
        current = _child(target, field, key)
        value = _parse_value(raw.strip(), _field_type(target, field), current, key)
        updated = dataclasses.replace(target, **{field: value})
        # Rebuild the chain of frozen-or-not parents bottom-up so the input config is never mutated.
        for parent, name in zip(reversed(parents[:-1]), reversed(sections)):
            updated = dataclasses.replace(parent, **{name: updated})
        config = updated
    return config


def _child(obj: Any, name: str, key: str) -> Any:
    if not dataclasses.is_dataclass(obj) or name not in {f.name for f in dataclasses.fields(obj)}:
        known = ", ".join(f.name for f in dataclasses.fields(obj)) if dataclasses.is_dataclass(obj) else ""
        raise ConfigError(f"override {key!r}: unknown field {name!r} (known: {known})")
    return getattr(obj, name)


def _field_type(obj: Any, name: str) -> Any:
    return typing.get_type_hints(type(obj))[name]


def _parse_value(raw: str, annotation: Any, current: Any, key: str) -> Any:
    if dataclasses.is_dataclass(current):
        raise ConfigError(f"override {key!r}: {key} is a section; set one of its fields")
    if annotation is str or (isinstance(current, str) and annotation is not typing.Any):
        # Strings need no quotes on a command line; accept quoted ones too.
        try:
            value = ast.literal_eval(raw)
            return value if isinstance(value, str) else raw
        except (ValueError, SyntaxError):
            return raw
    try:
        value = ast.literal_eval(raw)
    except (ValueError, SyntaxError) as e:
        raise ConfigError(f"override {key!r}: cannot parse {raw!r} as a Python literal") from e
    if isinstance(current, bool) and not isinstance(value, bool):
        raise ConfigError(f"override {key!r}: expected True or False, got {raw!r}")
    if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(current, tuple) and isinstance(value, list):
        value = tuple(value)
    if isinstance(current, tuple) and not isinstance(value, tuple):
        value = (value,)
    if current is not None and not isinstance(value, type(current)):
        raise ConfigError(
            f"override {key!r}: expected {type(current).__name__}, got {type(value).__name__} ({raw!r})")
    if isinstance(value, tuple):
        value = _check_elements(value, annotation, key, raw)
    return value


def _check_elements(value: tuple, annotation: Any, key: str, raw: str) -> tuple:
    """`value` with its elements checked against a `tuple[T, ...]` or `tuple[T1, T2]` annotation (ints
    accepted, and converted, where floats are expected)."""
    args = typing.get_args(annotation)
    if not args:
        return value
    types = [args[0]] * len(value) if len(args) == 2 and args[1] is Ellipsis else list(args)
    if len(types) != len(value):
        raise ConfigError(f"override {key!r}: expected {len(types)} elements, got {len(value)} ({raw!r})")
    checked = []
    for element, expected in zip(value, types):
        if expected is float and isinstance(element, int) and not isinstance(element, bool):
            element = float(element)
        if not isinstance(element, expected) or (expected is int and isinstance(element, bool)):
            raise ConfigError(f"override {key!r}: expected elements of type {expected.__name__}, got "
                              f"{type(element).__name__} {element!r} ({raw!r})")
        checked.append(element)
    return tuple(checked)


def check_supervision(config: Config) -> str | None:
    """Checks `loss.supervision`; returns the warning line to print for a diagnostic run, else None.

    Raises ConfigError for an unknown mode, and for the supervised ceiling ("gt_ceiling", trained on dense
    ground truth) in a paper-recipe config: it must never stand in for the method by accident. To run the
    ceiling with a paper config anyway, say so: `--set paper_recipe=False`.
    """
    from jaxdc.losses import SUPERVISION_MODES

    mode = config.loss.supervision
    if mode not in SUPERVISION_MODES:
        raise ConfigError(f"loss.supervision={mode!r}: expected one of {SUPERVISION_MODES}")
    if mode == "self":
        return None
    if config.paper_recipe:
        raise ConfigError(f"loss.supervision={mode!r} trains on ground truth (a diagnostic) and is refused for the "
                          f"paper-recipe config {config.name!r}; to run it anyway add --set paper_recipe=False")
    return (f"WARNING: loss.supervision={mode!r}: a DIAGNOSTIC run trained on dense ground truth (MSE on every "
            "valid pixel, no photometric or smoothness term), not the self-supervised method")


def config_to_dict(config: Config) -> dict:
    """Plain nested dict (JSON-serialisable) of a config; stored next to every checkpoint."""
    return dataclasses.asdict(config)


def config_from_dict(values: dict) -> Config:
    """Inverse of `config_to_dict`; unknown keys are an error, missing keys take defaults."""

    def build(cls, data, where):
        hints = typing.get_type_hints(cls)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ConfigError(f"config {where or 'root'}: unknown fields {sorted(unknown)}")
        kwargs = {}
        for name, value in data.items():
            hint = hints[name]
            if dataclasses.is_dataclass(hint):
                kwargs[name] = build(hint, value, f"{where}.{name}".strip("."))
            elif isinstance(value, list):
                kwargs[name] = tuple(value)
            else:
                kwargs[name] = value
        return cls(**kwargs)

    return build(Config, values, "")


def config_to_json(config: Config) -> str:
    return json.dumps(config_to_dict(config), indent=2, sort_keys=True)
