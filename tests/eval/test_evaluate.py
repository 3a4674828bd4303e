import dataclasses
import json

import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from jaxdc.config import Config
from jaxdc.eval.evaluate import CEILING_SUFFIX, D0_SUFFIX, SCAFFOLD_LABEL, Network, build_tables, classical_rows, \
    diagnose_batches, evaluate_batches, network_label
from jaxdc.eval.metrics import get_protocol
from jaxdc.eval.tables import propagation_table
from jaxdc.model import diagnostics


class MeanDepthNet(nnx.Module):
    """Test double of DepthCompletionNet: final = mean sparse depth of the image, d0 = final + offset."""

    def __init__(self, offset: float):
        self.offset = nnx.Param(jnp.asarray(offset, jnp.float32))

    def __call__(self, rgb, sparse, K):
        count = jnp.maximum((sparse > 0).sum(axis=(1, 2, 3), keepdims=True), 1)
        final = jnp.broadcast_to(sparse.sum(axis=(1, 2, 3), keepdims=True) / count, sparse.shape)
        return {"d0": final + self.offset[...], "depths": jnp.stack([final, final]), "guidance": rgb}


def _batches(num_images, batch_size=2, height=8, width=16):
    """Constant-depth scenes in fixed-size batches; the last one padded with index -1 like the pipeline's."""
    rng = np.random.default_rng(0)
    for start in range(0, num_images, batch_size):
        index = np.arange(start, start + batch_size)
        index[index >= num_images] = -1
        depth = rng.uniform(1.0, 4.0, size=(batch_size, 1, 1, 1)).astype(np.float32)
        gt = np.broadcast_to(depth, (batch_size, height, width, 1)).copy()
        gt[index < 0] = 9.0  # in range: a padding row would be counted (and ruin the scores) if scored
        sparse = np.zeros_like(gt)
        sparse[:, ::3, ::4] = gt[:, ::3, ::4]
        yield {"rgb": rng.uniform(size=(batch_size, height, width, 3)).astype(np.float32), "sparse": sparse,
               "gt": gt, "K": np.tile(np.eye(3, dtype=np.float32), (batch_size, 1, 1)), "index": index}


def test_every_method_scores_every_image_including_a_short_last_batch():
    net = Network("Ours", Config(), MeanDepthNet(0.5))
    scores = evaluate_batches(_batches(5), [net], get_protocol("synthetic"))
    assert list(scores) == ["Nearest fill", "Linear interpolation", "Morphological fill (Ku et al.)",
                            "Ours" + D0_SUFFIX, "Ours"]
    for label, acc in scores.items():
        assert acc.count == 5, label  # the padding row of the last batch is not scored
    # Constant scenes: the baselines and the final depth are exact, D0 is 0.5 m off everywhere.
    for label in ("Nearest fill", "Linear interpolation", "Morphological fill (Ku et al.)", "Ours"):
        np.testing.assert_allclose(scores[label].mean()["rmse"], 0.0, atol=1e-5, err_msg=label)
    np.testing.assert_allclose(scores["Ours" + D0_SUFFIX].mean()["mae"], 0.5, rtol=1e-5)


def test_scaffold_row_only_for_networks_fed_a_scaffold():
    plain = Network("a", Config(), MeanDepthNet(0.0))
    config = Config()
    fed = Network("b", dataclasses.replace(config, model=dataclasses.replace(config.model, scaffold=True)),
                  MeanDepthNet(0.0))
    assert SCAFFOLD_LABEL not in classical_rows([plain])
    fill = classical_rows([plain, fed])[SCAFFOLD_LABEL]
    sparse = np.zeros((16, 16), np.float32)
    sparse[::5, ::4] = 2.5
    np.testing.assert_allclose(fill(sparse), 2.5, rtol=1e-5)  # constant samples -> constant map


def test_tables_of_a_record():
    protocol = get_protocol("synthetic")
    metrics = {name: 0.1 for name in ("mae", "rmse", "imae", "irmse", "absrel", "delta1", "delta2", "delta3")}
    flags = {"attention": True, "perception_3d": False, "geometry_consistency": True}

    def entry(method, sparsity, kind):
        return {"method": method, "sparsity": sparsity, "kind": kind, "type": "U", "num_images": 3,
                "flags": None if kind == "classical" else flags, "metrics": metrics}

    record = {"data": "/x/synthetic", "split": "test", "protocol": protocol.__dict__, "sparsities": [200, 500],
              "networks": [{"label": "a"}, {"label": "b"}],
              "results": [entry(m, s, k) for s in (200, 500)
                          for m, k in (("Nearest fill", "classical"), ("a D0", "d0"), ("a", "network"), ("b", "network"))]}
    tables = build_tables(record)
    assert [t.kind for t in tables] == ["comparison", "comparison", "ablation", "ablation", "sparsity"]
    assert [keys[0] for keys, _ in tables[2].rows] == ["Nearest fill", "a", "b"]  # no D0 rows in ablations
    assert tables[2].rows[1][0][1:] == ("✓", "", "✓")
    assert len(tables[4].rows) == 8 and "3 test images" in tables[0].caption
    # Networks that are not variants of one recipe (the demo's trained and shipped models): no ablation tables.
    assert [t.kind for t in build_tables(dict(record, ablation=False))] == ["comparison", "comparison", "sparsity"]


def test_diagnostics_are_averaged_over_the_scored_images_only(monkeypatch):
    # diagnose stands in with per-image values that encode the image index: row i of step t is 10 t + index.
    def fake_diagnose(model, rgb, sparse, K):
        index = np.asarray(sparse)[:, 0, 0, 0]  # the fake batches below store the image index there
        return {name: np.stack([index + 10.0 * t for t in range(2)], axis=1) for name in diagnostics.DIAGNOSTIC_NAMES}

    monkeypatch.setattr(diagnostics, "diagnose", fake_diagnose)
    batches = list(_batches(5))
    for batch in batches:
        batch["sparse"][:, 0, 0, 0] = np.where(batch["index"] >= 0, batch["index"], 99.0)  # 99 marks padding
    summary = diagnose_batches(batches, [Network("Ours", Config(), MeanDepthNet(0.0))])
    assert summary["Ours"]["num_images"] == 5
    np.testing.assert_allclose(summary["Ours"]["entropy"], [2.0, 12.0])  # mean of 0..4, not of 0..4 and 99
    assert not np.allclose(summary["Ours"]["change_m"], np.mean([0, 1, 2, 3, 4, 99]))  # negative control


def test_diagnostics_table_rows_per_step_in_protocol_units():
    entry = {"method": "Ours", "sparsity": 500, "num_images": 3, "change_m": [0.0125, 0.002],
             "self_weight": [0.5, 0.25], "entropy": [1.0, 2.0]}
    lines = propagation_table(entry, get_protocol("void"), "VOID (test split)").splitlines()
    assert lines[0] == "### Propagation diagnostics of Ours on VOID (test split), 500 sparse points"
    assert "[mm]" in lines[4]
    assert lines[6:] == ["| 1 | 12.50 | 0.500 | 1.000 |", "| 2 | 2.00 | 0.250 | 2.000 |"]


def test_ceiling_networks_are_labelled_as_a_diagnostic():
    config = Config()
    ceiling = dataclasses.replace(config, loss=dataclasses.replace(config.loss, supervision="gt_ceiling"))
    assert network_label("Ours", config) == "Ours"
    assert network_label("Ours", ceiling) == "Ours" + CEILING_SUFFIX and "diagnostic" in CEILING_SUFFIX
    assert Network("x", ceiling, MeanDepthNet(0.0)).is_ceiling and not Network("x", config, MeanDepthNet(0.0)).is_ceiling


def test_results_json_is_strict_json_with_null_for_non_finite_values():
    from jaxdc.eval.evaluate import json_safe

    record = {"a": [1.0, float("nan"), (2, float("inf"))], "b": {"c": -float("inf"), "d": "x"}, "e": 3}
    assert json_safe(record) == {"a": [1.0, None, [2, None]], "b": {"c": None, "d": "x"}, "e": 3}
    json.dumps(json_safe(record), allow_nan=False)  # strict JSON
    with pytest.raises(ValueError):  # control: the raw record is not
        json.dumps(record, allow_nan=False)


class SparseAsDepth(Network):
    """A Network whose forward pass returns the sparse map (at least 1 m) as D0 and as the final depth."""

    def __init__(self):
        super().__init__("Ours", Config(), model=None)

    @property
    def forward(self):
        return lambda rgb, sparse, K: (np.maximum(sparse, 1.0),) * 2


def test_per_image_metrics_are_kept_on_request_and_average_to_the_entry(tmp_path):
    from jaxdc.config import apply_overrides
    from jaxdc.data.synth import render_dataset
    from jaxdc.eval.evaluate import evaluate_networks

    root = render_dataset(tmp_path, scenes=2, frames=2, height=24, width=32, seed=0, test_scenes=1)
    net = SparseAsDepth()
    net.config = apply_overrides(Config(), ["eval.diagnostics=False"])
    assert all("per_image" not in e for e in evaluate_networks([net], root, sparsity=(200,))["results"])
    record = evaluate_networks([net], root, sparsity=(200,), per_image=True)
    for entry in record["results"]:
        assert len(entry["per_image"]) == entry["num_images"] == 2
        for name, value in entry["metrics"].items():
            np.testing.assert_allclose(np.mean([s[name] for s in entry["per_image"]]), value, rtol=1e-12)
    # Image by image, in the order the evaluation batches hold them: linear interpolation scored here by hand.
    from jaxdc.data.pipeline import make_eval_batches
    from jaxdc.eval.baselines import linear_fill
    from jaxdc.eval.evaluate import data_setting
    from jaxdc.eval.metrics import EdgeBand, image_metrics

    config, protocol = data_setting(net.config, root)
    band = EdgeBand(net.config.eval.edge_threshold, net.config.eval.edge_band_px)
    by_hand = [image_metrics(linear_fill(batch["sparse"][i, ..., 0]), batch["gt"][i], protocol, band)
               for batch in make_eval_batches(config, root, "test", 200)
               for i in range(int(np.sum(np.asarray(batch["index"]) >= 0)))]
    linear = next(e for e in record["results"] if e["method"] == "Linear interpolation")["per_image"]
    assert by_hand[0]["mae"] != pytest.approx(by_hand[1]["mae"])  # the order is visible: the frames differ
    for kept, expected in zip(linear, by_hand, strict=True):
        assert kept == pytest.approx(expected, rel=1e-12)
