"""JAX geometry core vs the PyTorch reference (F.unfold + torch.topk, F.grid_sample) on identical inputs."""

from __future__ import annotations

import numpy as np


def test_backproject_matches_reference(torch):
    from jaxdc.reference import parity

    ours, theirs = parity.case_backproject(parity.make_scene(0, 2, 24, 32))
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=parity.ELEMENTWISE_TOL)


def test_inverse_warp_matches_grid_sample(torch):
    from jaxdc.reference import parity

    (warped, valid), (ref_warped, ref_valid) = parity.case_inverse_warp(parity.make_scene(0, 2, 24, 32))
    # The scene's motions move part of the image out of view, so both valid and invalid pixels are compared.
    assert 0.2 < valid.mean() < 1.0
    np.testing.assert_array_equal(valid, ref_valid)
    np.testing.assert_allclose(warped, ref_warped, rtol=0, atol=parity.ELEMENTWISE_TOL)


def _assert_same_neighbours(parity, ours, theirs):
    index, distance, valid = ours
    ref_index, ref_distance, ref_valid = theirs
    np.testing.assert_array_equal(valid, ref_valid)
    assert parity.neighbour_set_mismatch(ours, theirs) == 0.0
    # Both lists are sorted by distance, so the k distances agree slot by slot.
    np.testing.assert_allclose(distance, ref_distance, rtol=0, atol=parity.ELEMENTWISE_TOL)
    # Unfilled slots point at the query pixel itself in both.
    np.testing.assert_array_equal(np.where(valid, 0, index), np.where(ref_valid, 0, ref_index))


def test_window_neighbour_sets_match_unfold_topk(torch):
    from jaxdc.reference import parity

    ours, theirs = parity.case_neighbours(parity.make_scene(0, 2, 24, 32), k=8, radius=3)
    assert ours[2].mean() == 1.0  # dense depth: every slot filled
    _assert_same_neighbours(parity, ours, theirs)


def test_neighbour_sets_match_with_holes_and_dilation(torch):
    from jaxdc.reference import parity

    scene = parity.make_scene(1, 2, 24, 32)
    holes = np.random.default_rng(5).uniform(size=scene["depth"].shape) < 0.6
    scene["depth"] = np.where(holes, 0.0, scene["depth"]).astype(np.float32)
    ours, theirs = parity.case_neighbours(scene, k=6, radius=2, dilation=2)
    # Holes leave some slots unfilled and give invalid pixels no neighbours: both conventions are compared.
    assert 0.1 < ours[2].mean() < 0.9
    _assert_same_neighbours(parity, ours, theirs)


def test_crop_scene_shifts_the_principal_point():
    # Used to run the T-step gradient checks on a crop of large images: the crop must keep the geometry.
    import jax.numpy as jnp

    from jaxdc.geometry import backproject
    from jaxdc.reference.scene import crop_scene, make_scene

    scene = make_scene(0, 2, 24, 32)
    crop = crop_scene(scene, 12, 20)
    full = np.asarray(backproject(jnp.asarray(scene["depth"]), jnp.asarray(scene["K"])))
    cropped = np.asarray(backproject(jnp.asarray(crop["depth"]), jnp.asarray(crop["K"])))
    np.testing.assert_allclose(cropped, full[:, 6:18, 6:26], rtol=0, atol=1e-6)
    assert crop["rgb_adj"].shape == (2, 2, 12, 20, 3)
    assert crop_scene(scene, 48, 64) is scene
