"""JAX losses and metrics vs the PyTorch reference: values and gradients w.r.t. depth."""

from __future__ import annotations

import numpy as np


def test_loss_terms_and_depth_gradients_match(torch):
    from jaxdc import losses
    from jaxdc.reference import parity

    results = parity.case_losses(parity.make_scene(0, 2, 24, 32), losses.LossConfig())
    for name, ((value, grad), (ref_value, ref_grad)) in results.items():
        assert ref_value > 0, name
        np.testing.assert_allclose(value, ref_value, rtol=parity.RELATIVE_TOL, err_msg=name)
        assert np.abs(ref_grad).max() > 0, name
        # Relative to the largest gradient entry: tiny entries have no meaningful relative error.
        np.testing.assert_allclose(grad, ref_grad, rtol=0, atol=parity.RELATIVE_TOL * np.abs(ref_grad).max(),
                                   err_msg=name)


def test_total_loss_matches_with_d0_and_step_weights(torch):
    from jaxdc import losses
    from jaxdc.reference import parity

    config = losses.LossConfig(step_weights=(0.5, 1.0, 2.0), d0_weight=0.25, photometric_scales=3)
    ours, theirs = parity.case_total_loss(parity.make_scene(2, 2, 24, 32), config)
    np.testing.assert_allclose(ours, theirs, rtol=parity.RELATIVE_TOL)


def test_metrics_match(torch):
    from jaxdc.reference import parity

    for protocol in ("nyu", "synthetic"):
        ours, theirs = parity.case_metrics(parity.make_scene(0, 1, 24, 32), protocol)
        np.testing.assert_allclose(ours, theirs, rtol=parity.RELATIVE_TOL, err_msg=protocol)
