"""`jaxdc ablate`: train and evaluate the paper's ablation (Tables 3/4) and sparsity (Tables 5/6) variants.

Every variant is the given config with one change, the same seed and the same training budget:

- components (Table 3/4): full; `model.attention=False`; `model.perception_3d=False`;
  `loss.geometry_consistency=False` (photometric term off). All are evaluated at `eval.sparsity`.
- sparsity (Table 5/6): trained with `eval.ablation_sparsity` points per image (synthetic: the
  `uniform_<N>` sparse variant; NYU: `data.num_sparse=N`; VOID: the sibling `void_<N>` folder) and
  evaluated at the same number of points. A variant equal to the full model is not trained twice.
  The pose stage uses the sparse depth it is given, so each synthetic sparsity variant gets its own pose
  table (`<root>/poses_<split>_uniform_<N>.npz`, computed when missing, as the pipeline requires); VOID
  variants use their own folder's table; NYU variants share one (NYU draws its points per image).

Each variant trains in `<out>/runs/<variant>` with resume on, so an interrupted study continues
where it stopped; a variant folder made with another config is refused, as `jaxdc train --resume`
does. Output: `<out>/results.json` (both records) and `<out>/tables.md`.
"""

from __future__ import annotations

import json
import os

from jaxdc.config import Config, apply_overrides
from jaxdc.eval.evaluate import D0_SUFFIX, build_tables, evaluate_networks
from jaxdc.eval.metrics import Protocol
from jaxdc.eval.tables import sparsity_table, tables_markdown
from jaxdc.workflows.evaluate_checkpoints import load_networks

COMPONENT_VARIANTS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("no_attention", ("model.attention=False",)),
    ("no_3d_perception", ("model.perception_3d=False",)),
    ("no_geometry_consistency", ("loss.geometry_consistency=False",)),
    ("full", ()),
)  # in the paper's row order: the full model last


def _sparsity_overrides(config: Config, points: int) -> tuple[str, ...]:
    """Overrides that make `config` train on `points` sparse points per image; () if it already does."""
    data = config.data
    if data.dataset == "nyu":
        return () if data.num_sparse == points else (f"data.num_sparse={points}",)
    if data.dataset == "void":
        root = os.path.normpath(data.root)
        chosen = os.path.join(os.path.dirname(root), f"void_{points}")
        return () if root == chosen else (f"data.root={chosen}",)
    from jaxdc.data.synth import DEFAULT_VARIANT

    variant = f"uniform_{points}"
    if (data.sparse_variant or DEFAULT_VARIANT) == variant:
        return ()
    table = os.path.join(data.root, f"poses_{data.train_split}_{variant}.npz")
    return (f"data.sparse_variant={variant}", f"data.pose_table={table}")


def variant_configs(config: Config, out: str) -> tuple[dict[str, Config], dict[int, str]]:
    """({variant name: config}, {sparsity: variant name}) of the whole study."""
    configs = {}

    def add(name: str, overrides: tuple[str, ...]) -> str:
        configs[name] = apply_overrides(config, list(overrides) + [
            f"name={name}", f"train.workdir={os.path.join(out, 'runs', name)}"])
        return name

    for name, overrides in COMPONENT_VARIANTS:
        add(name, overrides)
    by_sparsity = {}
    for points in config.eval.ablation_sparsity:
        overrides = _sparsity_overrides(config, points)
        by_sparsity[points] = add(f"sparse_{points}", overrides) if overrides else "full"
    return configs, by_sparsity


def _ensure_pose_table(config: Config) -> None:
    """Runs the pose stage on the training split unless its table is there."""
    path = config.data.pose_table or os.path.join(config.data.root, f"poses_{config.data.train_split}.npz")
    if not os.path.isfile(path):
        from jaxdc.poses.stage import run_pose_command

        run_pose_command(config, data=config.data.root, split=config.data.train_split, out=path,
                         workers=None, source=None, summary_only=False)


def run_ablation(config: Config, out: str, allow_config_change: bool = False) -> dict:
    """Trains every variant (module docstring), evaluates them and writes the tables; returns the record.

    A variant folder from an earlier study resumes only with the same config (`jaxdc.train.resume`;
    allow_config_change lets the safe fields, e.g. train.num_steps, differ)."""
    from jaxdc.train.loop import train

    os.makedirs(out, exist_ok=True)
    configs, by_sparsity = variant_configs(config, out)
    for name, variant in configs.items():
        _ensure_pose_table(variant)
        print(f"[ablate] training {name}", flush=True)
        train(variant, resume=True, allow_config_change=allow_config_change)

    components = [name for name, _ in COMPONENT_VARIANTS]
    ablation = evaluate_networks(load_networks([configs[n].train.workdir for n in components]), config.data.root)

    entries, num_images, sparsity_records = [], 0, {}
    for points, name in by_sparsity.items():
        network = load_networks([configs[name].train.workdir])[0]
        network.label = f"Ours (trained on {points})"
        record = evaluate_networks([network], config.data.root, sparsity=(points,))
        sparsity_records[str(points)] = record
        entries += [e for e in record["results"] if not e["method"].endswith(D0_SUFFIX)]
        num_images = max(num_images, max(e["num_images"] for e in record["results"]))
    protocol = Protocol(**ablation["protocol"])
    dataset = f"{os.path.basename(os.path.normpath(config.data.root))} ({ablation['split']} split)"
    sparsity = sparsity_table(entries, protocol, num_images, dataset,
                              detail="sparse points per image in training and in testing")
    tables = [t for t in build_tables(ablation) if t.kind == "ablation"] + [sparsity]

    result = {"ablation": ablation, "sparsity": sparsity_records, "sparsity_table": sparsity.to_dict(),
              "variants": {name: c.train.workdir for name, c in configs.items()}}
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump(result, f, indent=2, sort_keys=True)
    markdown = tables_markdown(tables, heading=f"Ablation study: {config.name}")
    with open(os.path.join(out, "tables.md"), "w") as f:
        f.write(markdown)
    print(markdown)
    print(f"results: {os.path.join(out, 'results.json')}\ntables: {os.path.join(out, 'tables.md')}")
    return result
