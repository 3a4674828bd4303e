"""JAX losses and metrics vs the PyTorch reference: values and gradients w.r.t. depth."""

from __future__ import annotations

import numpy as np
import pytest

from jaxdc.reference.scene import make_scene

# The options that are not the paper's (jaxdc.reference.parity.LOSS_OPTIONS), listed here without importing the
# torch-side module at collection time.
LOSS_OPTION_NAMES = ("SSIM error", "per-pixel minimum", "SSIM error, per-pixel minimum", "edge-aware", "robust")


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


@pytest.mark.parametrize("option", LOSS_OPTION_NAMES)
def test_loss_options_match_and_the_tolerance_tells_them_from_the_paper_terms(torch, option):
    from jaxdc import losses
    from jaxdc.reference import parity

    fields, term = parity.LOSS_OPTIONS[option]
    scene = make_scene(0, 2, 24, 32)  # the last sample's second pose is invalid: the minimum skips that frame
    # Two scales (the default test above covers four): the SSIM's compilation grows with each one.
    config = losses.LossConfig(photometric_scales=2, **fields)
    (value, grad), (ref_value, ref_grad) = parity.case_losses(scene, config, (term,))[term]
    np.testing.assert_allclose(value, ref_value, rtol=parity.RELATIVE_TOL)
    np.testing.assert_allclose(grad, ref_grad, rtol=0, atol=parity.RELATIVE_TOL * np.abs(ref_grad).max())
    # Control: a reference that ignored the option (the paper's term) would fail the same tolerance.
    paper = parity.case_losses(scene, losses.LossConfig(photometric_scales=2), (term,))[term]
    (_, _), (paper_value, paper_grad) = paper
    assert abs(value - paper_value) > 100 * parity.RELATIVE_TOL * abs(paper_value)
    assert np.abs(grad - paper_grad).max() > 100 * parity.RELATIVE_TOL * np.abs(paper_grad).max()


def test_total_loss_matches_with_every_option_and_for_the_ground_truth_diagnostic(torch):
    from jaxdc import losses
    from jaxdc.reference import parity

    assert set(LOSS_OPTION_NAMES) == set(parity.LOSS_OPTIONS)  # the parametrised test above covers each option
    scene = make_scene(2, 2, 24, 32)
    every_option = {}
    for fields, _ in parity.LOSS_OPTIONS.values():
        every_option.update(fields)
    paper, _ = parity.case_total_loss(scene, losses.LossConfig(photometric_scales=2))
    for config in (losses.LossConfig(photometric_scales=2, **every_option),
                   losses.LossConfig(photometric_scales=2, supervision="gt_ceiling")):
        ours, theirs = parity.case_total_loss(scene, config)
        np.testing.assert_allclose(ours, theirs, rtol=parity.RELATIVE_TOL, err_msg=config.supervision)
        # Control: either loss is far from the paper's, so a reference that ignored the fields would fail.
        assert abs(ours - paper) > 100 * parity.RELATIVE_TOL * abs(paper), config.supervision


def test_metrics_match(torch):
    from jaxdc.reference import parity

    for protocol in ("nyu", "synthetic"):
        ours, theirs = parity.case_metrics(parity.make_scene(0, 1, 24, 32), protocol)
        np.testing.assert_allclose(ours, theirs, rtol=parity.RELATIVE_TOL, err_msg=protocol)
