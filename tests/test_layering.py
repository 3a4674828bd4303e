"""The package's import directions, checked on the source (module-level and deferred imports alike)."""

import ast
import pathlib

import pytest

import jaxdc

PACKAGE = pathlib.Path(jaxdc.__file__).parent

# layer -> layers it must never import, at any scope
# (pretrained: the shipped model file and its loader, above train)
FORBIDDEN = {
    "pretrained": {"workflows", "cli"},
    "eval": {"pretrained", "train", "poses", "workflows", "cli"},
    "train": {"pretrained", "workflows", "cli"},
    "poses": {"pretrained", "workflows", "cli", "train", "eval"},
    "data": {"pretrained", "workflows", "cli", "train", "eval", "model"},
    "model": {"pretrained", "workflows", "cli", "train", "eval", "data", "poses", "losses"},
    "losses": {"pretrained", "workflows", "cli", "train", "eval", "data", "poses", "model"},
    "geometry": {"pretrained", "workflows", "cli", "train", "eval", "data", "poses", "model", "losses"},
}


def imported_layers(source: str) -> set[str]:
    """The `jaxdc.<layer>` names a module's source imports anywhere (inside functions too)."""
    layers = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        else:
            continue
        layers.update(name.split(".")[1] for name in names if name.startswith("jaxdc."))
    return layers


def layering_violations(layer: str, source: str) -> set[str]:
    return imported_layers(source) & FORBIDDEN.get(layer, set())


def test_imported_layers_sees_deferred_imports():
    # Negative control: a deferred import inside a function is a violation as much as a top-level one.
    source = ("import os\nfrom jaxdc.eval import metrics\n\n"
              "def f():\n    from jaxdc.train.checkpoint import load_model\n")
    assert imported_layers(source) == {"eval", "train"}
    assert layering_violations("eval", source) == {"train"}


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layer_imports_run_downward(layer):
    modules = sorted((PACKAGE / layer).rglob("*.py")) or [PACKAGE / f"{layer}.py"]
    assert modules[0].exists()
    for module in modules:
        assert not layering_violations(layer, module.read_text()), module
