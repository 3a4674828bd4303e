import json

from jaxdc.eval.metrics import EDGE_METRIC_NAMES, METRIC_NAMES, get_protocol
from jaxdc.eval.tables import TICK, ablation_table, comparison_table, sparsity_table, tables_markdown


def _metrics(scale):
    return {name: scale * (i + 1) / 10 for i, name in enumerate(METRIC_NAMES)}


def test_comparison_table_rows_caption_and_bold_best():
    entries = [{"method": "Nearest fill", "type": "classical", "metrics": _metrics(2.0)},
               {"method": "Ours", "type": "U", "metrics": _metrics(1.0)}]
    table = comparison_table(entries, get_protocol("nyu"), num_images=7, sparsity=500, dataset="NYU")
    text = table.markdown()
    lines = text.splitlines()
    assert "7 test images" in text and "500 sparse points" in text and "protocol `nyu`" in text
    assert lines[4].startswith("| Method | Type | MAE [m] | RMSE [m] | iMAE [1/m] | iRMSE [1/m] | AbsREL |")
    # Ours has lower errors (bold) but lower deltas too: the deltas' best is Nearest fill's.
    assert lines[6] == "| Nearest fill | classical | 0.2000 | 0.4000 | 0.6000 | 0.8000 | 1.0000 | **1.200** | **1.400** | **1.600** | – | – | – | – |"
    assert lines[7] == "| Ours | U | **0.1000** | **0.2000** | **0.3000** | **0.4000** | **0.5000** | 0.600 | 0.700 | 0.800 | – | – | – | – |"
    record = json.loads(json.dumps(table.to_dict()))
    assert record["num_images"] == 7 and record["protocol"]["name"] == "nyu"
    assert record["rows"][1] == {"Method": "Ours", "Type": "U", "metrics": _metrics(1.0)}


def test_void_units_in_headers_and_precision():
    table = comparison_table([{"method": "Ours", "type": "U", "metrics": _metrics(1000.0)}],
                             get_protocol("void"), 3, 1500, "VOID")
    text = table.markdown()
    assert "MAE [mm]" in text and "iRMSE [1/km]" in text
    assert "| **100.00** | **200.00** |" in text


def test_ablation_ticks_and_baseline_rows():
    entries = [{"method": "Linear interpolation", "metrics": _metrics(3.0)},
               {"method": "no attention", "attention": False, "perception_3d": True,
                "geometry_consistency": True, "metrics": _metrics(2.0)},
               {"method": "full", "attention": True, "perception_3d": True,
                "geometry_consistency": True, "metrics": _metrics(1.0)}]
    text = ablation_table(entries, get_protocol("synthetic"), 4, 500, "synthetic").markdown()
    lines = text.splitlines()
    assert "| Method | Attention | 3-D perception | Geometry consistency |" in lines[4]
    assert lines[6].startswith("| Linear interpolation | — | — | — |")
    assert lines[7].startswith(f"| no attention |  | {TICK} | {TICK} |")
    assert lines[8].startswith(f"| full | {TICK} | {TICK} | {TICK} |")


def test_sparsity_table_and_document():
    entries = [{"sparsity": s, "method": "Ours", "metrics": _metrics(1.0 / s)} for s in (200, 500, 800)]
    table = sparsity_table(entries, get_protocol("synthetic"), 4, "synthetic")
    lines = table.markdown().splitlines()
    assert [line.split(" | ")[0] for line in lines[6:]] == ["| 200", "| 500", "| 800"]
    doc = tables_markdown([table, table], heading="Results")
    assert doc.startswith("# Results\n") and doc.count("### Sparsity study") == 2


def test_edge_band_columns_with_units_and_missing_values():
    with_band = dict(_metrics(1.0), **{name: 0.01 * (i + 1) for i, name in enumerate(EDGE_METRIC_NAMES)})
    entries = [{"method": "Linear interpolation", "type": "classical", "metrics": with_band},
               {"method": "Old run", "type": "U", "metrics": _metrics(1.0)}]  # a record without edge metrics
    lines = comparison_table(entries, get_protocol("void"), 2, 500, "VOID").markdown().splitlines()
    assert lines[4].endswith("| Edge MAE [mm] | Edge RMSE [mm] | Rest MAE [mm] | Rest RMSE [mm] |")
    assert lines[6].endswith("| **0.01** | **0.02** | **0.03** | **0.04** |")
    assert lines[7].endswith("| – | – | – | – |")
