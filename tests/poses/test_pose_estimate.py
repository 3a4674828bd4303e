"""SIFT + PnP/RANSAC relative pose on tiny synthetic pairs with exact poses."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from jaxdc.data.sparse import sample_uniform
from jaxdc.data.synth import render_sequence
from jaxdc.errors import InputDataError
from jaxdc.poses import estimate
from jaxdc.poses.config import PoseConfig

# 120x160 frames three steps apart (~10 cm): ~600 SIFT keypoints, ~250 3-D/2-D pairs. At this size a
# keypoint's ~0.3 px noise alone gives errors of ~0.1 deg / ~1 cm across scenes (measured 0.08 deg / 0.7 cm
# here); the tolerances leave room for renderer changes while identity (error = |t| > 3 * tol) fails.
SEED, HEIGHT, WIDTH, I, J = 5, 120, 160, 0, 3
ROT_TOL_DEG, TRANS_TOL_M = 0.5, 0.03


@pytest.fixture(scope="module")
def scene():
    sequence = render_sequence(SEED, J + 1, HEIGHT, WIDTH)
    sparse = [sample_uniform(d, 500, np.random.default_rng(k))[..., None] for k, d in enumerate(sequence.depth)]
    truth = np.linalg.inv(sequence.cam_to_world[J]) @ sequence.cam_to_world[I]
    return sequence, sparse, truth


@pytest.mark.parametrize("policy", ["nearest", "dilate"])
def test_known_pose_is_recovered(scene, policy):
    sequence, sparse, truth = scene
    config = PoseConfig(depth_policy=policy)
    result = estimate.estimate_relative_pose(sequence.rgb[I], sequence.rgb[J], sparse[I], sequence.K, config)
    assert result.valid and result.qc["status"] == "ok"
    rotation, translation = estimate.pose_error(result.T_ij, truth)
    assert rotation < ROT_TOL_DEG and translation < TRANS_TOL_M, (rotation, translation)
    np.testing.assert_allclose(result.T_ij, truth, atol=TRANS_TOL_M)
    assert np.linalg.norm(truth[:3, 3]) > 3 * TRANS_TOL_M  # identity would fail the check above
    qc = result.qc
    assert qc["num_inliers"] >= config.min_inliers and qc["inlier_ratio"] >= config.min_inlier_ratio
    assert qc["num_correspondences"] <= qc["num_matches"] <= min(qc["num_keypoints_i"], qc["num_keypoints_j"])
    np.testing.assert_allclose(qc["translation_m"], np.linalg.norm(truth[:3, 3]), atol=TRANS_TOL_M)


def test_nearest_policy_gives_more_correspondences_than_dilation(scene):
    sequence, sparse, _ = scene
    counts = {policy: estimate.estimate_relative_pose(sequence.rgb[I], sequence.rgb[J], sparse[I], sequence.K,
                                                      PoseConfig(depth_policy=policy)).qc["num_correspondences"]
              for policy in ("nearest", "dilate")}
    assert counts["nearest"] > 1.5 * counts["dilate"], counts


def test_swapping_the_frames_gives_the_inverse(scene):
    sequence, sparse, truth = scene
    config = PoseConfig()
    forward = estimate.estimate_relative_pose(sequence.rgb[I], sequence.rgb[J], sparse[I], sequence.K, config)
    backward = estimate.estimate_relative_pose(sequence.rgb[J], sequence.rgb[I], sparse[J], sequence.K, config)
    assert forward.valid and backward.valid
    np.testing.assert_allclose(backward.T_ij @ forward.T_ij, np.eye(4), atol=TRANS_TOL_M)
    rotation, translation = estimate.pose_error(backward.T_ij, np.linalg.inv(truth))
    assert rotation < ROT_TOL_DEG and translation < TRANS_TOL_M, (rotation, translation)


def test_estimates_are_deterministic(scene):
    sequence, sparse, _ = scene
    runs = [estimate.estimate_relative_pose(sequence.rgb[I], sequence.rgb[J], sparse[I], sequence.K, PoseConfig())
            for _ in range(2)]
    np.testing.assert_array_equal(runs[0].T_ij, runs[1].T_ij)
    assert runs[0].qc == runs[1].qc


def _other_scene():
    return render_sequence(SEED + 100, 1, HEIGHT, WIDTH).rgb[0]


@pytest.mark.parametrize("case, statuses", [
    ("no_overlap", ("too_few_correspondences", "too_few_inliers", "low_inlier_ratio", "ransac_failed",
                    "reprojection_error", "implausible_translation", "implausible_rotation")),
    ("blank_i", ("too_few_keypoints",)),
    ("blank_j", ("too_few_keypoints",)),
    ("no_sparse_depth", ("no_sparse_depth",)),
    ("nan_sparse_depth", ("no_sparse_depth",)),
])
def test_degenerate_pairs_fail_cleanly(scene, case, statuses):
    sequence, sparse, _ = scene
    rgb_i, rgb_j, sparse_i = sequence.rgb[I], sequence.rgb[J], sparse[I]
    if case == "no_overlap":
        rgb_j = _other_scene()
    elif case == "blank_i":
        rgb_i = np.full_like(rgb_i, 0.5)
    elif case == "blank_j":
        rgb_j = np.zeros_like(rgb_j)
    elif case == "no_sparse_depth":
        sparse_i = np.zeros_like(sparse_i)
    else:
        sparse_i = np.full_like(sparse_i, np.nan)
    result = estimate.estimate_relative_pose(rgb_i, rgb_j, sparse_i, sequence.K, PoseConfig())
    assert result.valid is False
    assert result.qc["status"] in statuses
    np.testing.assert_array_equal(result.T_ij, np.eye(4))
    assert set(estimate.QC_FIELDS) <= set(result.qc)


def test_implausible_motion_fails_but_keeps_its_qc(scene):
    sequence, sparse, truth = scene
    config = PoseConfig(max_translation_m=0.01)
    result = estimate.estimate_relative_pose(sequence.rgb[I], sequence.rgb[J], sparse[I], sequence.K, config)
    assert not result.valid and result.qc["status"] == "implausible_translation"
    np.testing.assert_array_equal(result.T_ij, np.eye(4))
    np.testing.assert_allclose(result.qc["translation_m"], np.linalg.norm(truth[:3, 3]), atol=TRANS_TOL_M)


def test_keypoint_depth_policies():
    sparse = np.zeros((20, 20), np.float32)
    sparse[5, 5] = 2.0
    sparse[14, 10], sparse[14, 13] = 1.0, 3.0  # a depth edge between two samples 3 px apart
    points = np.array([[5.4, 4.7],  # 0.5 px from the 2 m sample
                       [11.5, 14.2],  # 1.5 px from both edge samples
                       [17.9, 2.0],  # no sample within 4 px
                       [6.4, 5.0]])  # rounds to (6, 5), one pixel right of the 2 m sample
    nearest = estimate.keypoint_depth(points, sparse, PoseConfig(depth_policy="nearest", nearest_radius_px=4.0))
    np.testing.assert_allclose(nearest, [2.0, 0.0, 0.0, 2.0])
    loose = estimate.keypoint_depth(points, sparse, PoseConfig(nearest_radius_px=4.0, depth_consistency=10.0))
    np.testing.assert_allclose(loose, [2.0, 1.0, 0.0, 2.0])  # ties go to the first sample in row-major order
    dilated = estimate.keypoint_depth(points, sparse, PoseConfig(depth_policy="dilate", dilate_size=3))
    np.testing.assert_allclose(dilated, [2.0, 3.0, 0.0, 2.0])  # at the edge the max filter takes the far side


def test_keypoints_and_back_projection_stay_sub_pixel(scene):
    sequence, _, _ = scene
    features = estimate.extract_features(sequence.rgb[I], PoseConfig())
    assert np.mean(features.points != np.round(features.points)) > 0.9
    K = np.array([[100.0, 0, 50.0], [0, 110.0, 40.0], [0, 0, 1]])
    points = estimate.backproject_points(np.array([[60.25, 29.5]]), np.array([2.0]), K)
    np.testing.assert_allclose(points, [[(60.25 - 50) / 100 * 2, (29.5 - 40) / 110 * 2, 2.0]], rtol=1e-12)


def test_malformed_input_raises(scene):
    sequence, sparse, _ = scene
    rgb = sequence.rgb[I]
    with pytest.raises(InputDataError, match="K"):
        estimate.estimate_relative_pose(rgb, rgb, sparse[I], np.zeros((3, 3)), PoseConfig())
    not_pinhole = sequence.K.copy()
    not_pinhole[2, 2] = 2.0  # a valid-looking fx, fy but not [0, 0, 1] in the last row: poses would be wrong
    with pytest.raises(InputDataError, match="K: last row"):
        estimate.estimate_relative_pose(rgb, rgb, sparse[I], not_pinhole, PoseConfig())
    with pytest.raises(InputDataError, match="sparse_i"):
        estimate.estimate_relative_pose(rgb, rgb, sparse[I][:10], sequence.K, PoseConfig())
    with pytest.raises(InputDataError, match="rgb"):
        estimate.estimate_relative_pose(rgb[..., :2], rgb[..., :2], sparse[I], sequence.K, PoseConfig())
    for bad in (dict(depth_policy="bilinear"), dict(pnp_method="dls"), dict(min_inliers=3)):
        with pytest.raises(ValueError, match="poses."):
            estimate.validate_pose_config(dataclasses.replace(PoseConfig(), **bad))
