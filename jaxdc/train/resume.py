"""Which config changes a resumed run accepts: the stored config of the checkpoint against the current one.

A resumed run continues the stored run exactly only if nothing that shapes the model, the data, the
loss or the optimiser changed. The fields in `SAFE_TO_CHANGE` only decide how long the run goes, how
often it logs and checkpoints, how fast the input pipeline reads, and how it is evaluated later; they
may differ with `--allow-config-change`. Every other difference is refused, naming the fields.
`train.workdir` is where the run is, not part of what it computes, and is never compared.
"""

from __future__ import annotations

from typing import Any

from jaxdc.config import Config, config_to_dict
from jaxdc.errors import ConfigError

SAFE_TO_CHANGE = frozenset({
    "name", "train.num_steps", "train.epochs", "train.log_every", "train.diagnostics_images",
    "train.checkpoint_every", "train.max_checkpoints", "train.max_nonfinite_steps", "data.num_workers", "data.read_threads",
    "data.prefetch", "data.eval_batch_size", "data.eval_height", "data.eval_width",
})
SAFE_SECTIONS = ("eval.",)  # every field of these sections is safe to change
NEVER_COMPARED = frozenset({"train.workdir"})


def _flatten(values: dict, prefix: str = "") -> dict[str, Any]:
    flat = {}
    for key, value in values.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = tuple(value) if isinstance(value, list) else value
    return flat


def config_differences(stored: Config, current: Config) -> dict[str, tuple[Any, Any]]:
    """{dotted field: (stored value, current value)} of the fields that differ (NEVER_COMPARED left out)."""
    old, new = _flatten(config_to_dict(stored)), _flatten(config_to_dict(current))
    return {key: (old.get(key), new.get(key)) for key in sorted(set(old) | set(new))
            if key not in NEVER_COMPARED and old.get(key) != new.get(key)}


def is_safe_to_change(field: str) -> bool:
    return field in SAFE_TO_CHANGE or field.startswith(SAFE_SECTIONS)


def check_resume_config(stored: Config, current: Config, allow_config_change: bool, where: str) -> list[str]:
    """The accepted differences as 'field: old -> new' lines; ConfigError naming the refused ones.

    where: the workdir, for the message.
    """
    differences = config_differences(stored, current)
    refused = [f for f in differences if not (allow_config_change and is_safe_to_change(f))]
    if refused:
        listed = ", ".join(f"{f} ({differences[f][0]!r} -> {differences[f][1]!r})" for f in refused)
        safe = [f for f in refused if is_safe_to_change(f)]
        hint = ("; these may change with --allow-config-change: " + ", ".join(safe)) if safe else ""
        unsafe = [f for f in refused if not is_safe_to_change(f)]
        advice = "; the others change what the run computes: start a fresh run in another train.workdir" \
            if unsafe else ""
        raise ConfigError(f"{where}: the config differs from the one the checkpoints were made with: {listed}"
                          f"{hint}{advice}")
    return [f"{f}: {old!r} -> {new!r}" for f, (old, new) in differences.items()]
