"""One case in-process: the torch factored row and the GraphCSPN anchor (with a stand-in module); pooling rounds."""

import sys
import textwrap

import pytest

from jaxdc.bench import graphcspn, programs, worker

# A stand-in with GraphCSPN's interface, written by the test: Graph_Prop() taking guidance (N, 81, H, W) and the
# initial and sparse depths (N, 1, H, W). It imports torchvision as the real file does.
STAND_IN = textwrap.dedent('''
    import torch
    import torch.nn as nn
    import torchvision  # noqa: F401


    class Graph_Prop(nn.Module):
        def __init__(self):
            super().__init__()
            self.weights = nn.Conv2d(81, 1, 1)

        def forward(self, guidance, ini_depth, sparse_depth):
            mask = sparse_depth.sign()
            return (1 - mask) * ini_depth * torch.sigmoid(self.weights(guidance)) + mask * sparse_depth
''')


@pytest.fixture
def checkout(tmp_path):
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "graphcspn.py").write_text(STAND_IN)
    return tmp_path


def test_graphcspn_case_times_the_checkout_module(torch, checkout):
    had_torchvision = "torchvision" in sys.modules
    result = worker.run_case({"impl": "graphcspn", "path": str(checkout), "height": 12, "width": 16, "steps": 1,
                              "repeats": 2, "modes": list(programs.MODES), "config": "graphcspn"})
    for mode in programs.MODES:
        measured = result["modes"][mode]
        assert len(measured["times_s"]) == 2 and measured["median_s"] > 0
        # FlopCounterMode counts the 1x1 convolution: 2 * 81 FLOPs per pixel forward, more with the backward.
        assert measured["gflop"] * 1e9 >= 2 * 81 * 12 * 16
        assert measured["model_gb"] is None  # no byte model of another method
    assert result["modes"]["forward_backward"]["gflop"] > result["modes"]["forward"]["gflop"]
    assert "FlopCounterMode" in result["flops_source"]
    assert ("torchvision" in sys.modules) == had_torchvision  # a placeholder, if one stood in, is gone again


def test_graphcspn_path_errors_name_the_path(torch, tmp_path, checkout):
    with pytest.raises(ValueError, match=f"--graphcspn {tmp_path / 'nowhere'}: no model/graphcspn.py"):
        graphcspn.source_file(str(tmp_path / "nowhere"))
    assert graphcspn.source_file(str(checkout / "model" / "graphcspn.py")).endswith("graphcspn.py")
    (checkout / "model" / "graphcspn.py").write_text("x = 1\n")
    with pytest.raises(ValueError, match="defines no Graph_Prop"):
        graphcspn.load_module(str(checkout))


def test_torch_factored_case_counts_the_flops_of_its_form(torch):
    shape = dict(programs.config_propagation("synthetic"), height=12, width=16, repeats=1, modes=["forward"])
    factored = worker.run_case(dict(shape, impl="torch", form="factored"))
    per_edge_flops = programs.program_flops(dict(shape, form="per_edge"), programs.inputs(12, 16, 16, 3))
    assert factored["modes"]["forward"]["gflop"] * 1e9 < per_edge_flops["forward"]
    assert factored["modes"]["forward"]["model_gb"] > 0 and factored["modes"]["forward"]["compile_s"] is None


def test_pool_rounds_pools_calls_and_recomputes_rates():
    def measured(times, rss, faults):
        entry = {"page_faults_per_call": faults, "times_s": times, "median_s": float(sorted(times)[len(times) // 2]), "gflop": 6.0,
                 "gflops_achieved": 0.0, "mpix_iter_per_s": 0.0, "peak_rss_increase_mb": rss, "model_gb": 1.5,
                 "gbps_achieved": 0.0, "torch_cuda_peak_increase_mb": None, "compile_s": 1.0, "xla_temp_mb": 5.0}
        return {"impl": "jax", "height": 10, "width": 20, "steps": 3, "modes": {"forward": entry}}

    pooled = worker.pool_rounds([measured([1.0, 3.0, 2.0], 10.0, 100.0), measured([4.0, 6.0], 30.0, 300.0),
                                 measured([3.0], 20.0, 120.0)])
    forward = pooled["modes"]["forward"]
    assert pooled["rounds"] == 3
    assert forward["times_s"] == [1.0, 3.0, 2.0, 4.0, 6.0, 3.0]
    assert forward["median_s"] == 3.0
    assert forward["gflops_achieved"] == pytest.approx(2.0)
    assert forward["gbps_achieved"] == pytest.approx(0.5)
    assert forward["mpix_iter_per_s"] == pytest.approx(10 * 20 * 3 / 1e6 / 3.0)
    assert forward["peak_rss_increase_mb"] == 30.0
    assert forward["torch_cuda_peak_increase_mb"] is None
    assert forward["page_faults_per_call"] == 120.0  # the median round's, not the first's


def test_worker_subprocess_environment_sets_and_removes_variables(monkeypatch):
    monkeypatch.setenv("JAXDC_TEST_INHERITED", "parent")
    monkeypatch.setenv("JAXDC_TEST_REMOVED", "parent")
    show = [sys.executable, "-c", "import json, os; print(json.dumps({k: os.environ.get(k) for k in "
            "('JAXDC_TEST_INHERITED', 'JAXDC_TEST_REMOVED', 'JAXDC_TEST_SET')}))"]
    changed = worker.run_worker_subprocess(show, {}, 60, env={"JAXDC_TEST_REMOVED": None, "JAXDC_TEST_SET": "child"})
    assert changed == {"JAXDC_TEST_INHERITED": "parent", "JAXDC_TEST_REMOVED": None, "JAXDC_TEST_SET": "child"}
    unchanged = worker.run_worker_subprocess(show, {}, 60)
    assert unchanged == {"JAXDC_TEST_INHERITED": "parent", "JAXDC_TEST_REMOVED": "parent", "JAXDC_TEST_SET": None}
