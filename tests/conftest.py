"""Shared test fixtures."""

import os

import pytest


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
