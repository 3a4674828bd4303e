"""Shared test fixtures, and one XLA compilation cache per test process."""

import atexit
import os
import shutil
import tempfile

import cv2
import numpy as np
import pytest

# A persistent compilation cache, fresh for every test process (each xdist worker has its own, so no two
# processes write one) and inherited by the subprocesses it starts, which run while their test waits: a program
# already built in this run (a network's initialisers, one small program per weight shape, that each new process
# would otherwise compile again; the ablation's variants that differ only in their data) is loaded instead of
# compiled. Every program is kept, however fast it compiled. Keyed by the program itself: it cannot change a result.
_XLA_CACHE = tempfile.mkdtemp(prefix=f"jaxdc-tests-xla-cache-{os.environ.get('PYTEST_XDIST_WORKER', 'main')}-")
atexit.register(shutil.rmtree, _XLA_CACHE, ignore_errors=True)
_CACHE_SETTINGS = {"jax_compilation_cache_dir": _XLA_CACHE, "jax_persistent_cache_min_compile_time_secs": 0}
os.environ.update({name.upper(): str(value) for name, value in _CACHE_SETTINGS.items()})
# XLA:CPU's LLVM back end at optimisation level 0: compiling, not running, is most of the suite's time (the
# shapes are small), and level 0 compiles faster. The programs (HLO, fusions) are the same; only the machine
# code is less optimised. Appended, so that a flag the caller set stays; subprocesses inherit it.
os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_backend_optimization_level=0".strip()
import jax  # noqa: E402  (after the environment, which subprocesses inherit; jax reads it at import)

for _name, _value in _CACHE_SETTINGS.items():  # in case a plugin imported jax before this file
    jax.config.update(_name, _value)


@pytest.fixture
def torch():
    """The torch module, for parity tests; skips (with the reason) when torch is not installed.

    CI sets JAXDC_REQUIRE_TORCH=1, where a missing torch fails the test: a skipped parity check must
    never count as a pass there.
    """
    try:
        import torch as torch_module
    except ImportError:
        if os.environ.get("JAXDC_REQUIRE_TORCH") == "1":
            pytest.fail("torch is required (JAXDC_REQUIRE_TORCH=1) but not installed")
        pytest.skip("torch not installed: pip install torch==2.13.0 (the 'reference' extra)")
    return torch_module


@pytest.fixture
def user_image(tmp_path) -> tuple[str, str, str]:
    """A tiny 24x32 image of a user's own, as `jaxdc complete` reads it: (rgb.png, sparse.png in metres x 256
    with 10 % of the pixels set, K.txt) in tmp_path/mine."""
    height, width = 24, 32
    rng = np.random.default_rng(0)
    folder = tmp_path / "mine"
    folder.mkdir()
    paths = [str(folder / name) for name in ("rgb.png", "sparse.png", "K.txt")]
    cv2.imwrite(paths[0], rng.integers(0, 256, (height, width, 3), dtype=np.uint8))
    sparse = np.where(rng.random((height, width)) < 0.1, rng.uniform(1, 4, (height, width)) * 256, 0)
    cv2.imwrite(paths[1], sparse.astype(np.uint16))
    np.savetxt(paths[2], [[30.0, 0, width / 2], [0, 30.0, height / 2], [0, 0, 1]])
    return tuple(paths)
