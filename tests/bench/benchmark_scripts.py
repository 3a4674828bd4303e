"""Loading a `benchmarks/` script as a module, for the tests of its functions (the scripts are not a package)."""

import importlib.util
import os
import sys

BENCHMARKS = os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks")


def load_benchmark_script(filename: str):
    """The module of benchmarks/<filename>, executed once per call (its `main` is not run)."""
    spec = importlib.util.spec_from_file_location(filename.removesuffix(".py") + "_script",
                                                  os.path.join(BENCHMARKS, filename))
    module = importlib.util.module_from_spec(spec)
    # Registered before it runs, as an import would: dataclasses look their module up by name.
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
