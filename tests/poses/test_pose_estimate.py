"""SIFT + PnP/RANSAC relative pose on tiny synthetic pairs with exact poses."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from two_cameras import other_camera_frame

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


def test_frame_j_of_another_camera_is_projected_with_its_own_K(scene):
    sequence, sparse, truth = scene
    rgb_j, _, K_j = other_camera_frame(SEED, J + 1, J, HEIGHT, WIDTH)
    assert K_j[0, 0] > 1.05 * sequence.K[0, 0]  # really another camera: 10 % longer focal length
    result = estimate.estimate_relative_pose(sequence.rgb[I], rgb_j, sparse[I], sequence.K, PoseConfig(), K_j=K_j)
    assert result.valid, result.qc["status"]
    rotation, translation = estimate.pose_error(result.T_ij, truth)
    assert rotation < ROT_TOL_DEG and translation < TRANS_TOL_M, (rotation, translation)
    # Negative control: frame i's K for frame j (the same pixels) gives a pose outside the tolerance, or none
    # (measured: a pose that passes every QC check, 1.7 deg and 43 cm off).
    one_camera = estimate.estimate_relative_pose(sequence.rgb[I], rgb_j, sparse[I], sequence.K, PoseConfig())
    wrong = estimate.pose_error(one_camera.T_ij, truth)
    assert not one_camera.valid or wrong[0] > ROT_TOL_DEG or wrong[1] > TRANS_TOL_M, wrong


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


# Each QC check made to fire on the good pair by a threshold its measured value breaks (the pair passes them
# all with the defaults: test_known_pose_is_recovered), keeping the QC that failed it.
@pytest.mark.parametrize("threshold, status, field, breaks", [
    (dict(max_translation_m=0.01), "implausible_translation", "translation_m", lambda v: v > 0.01),
    (dict(max_rotation_deg=0.1), "implausible_rotation", "rotation_deg", lambda v: v > 0.1),
    (dict(min_inlier_ratio=0.999), "low_inlier_ratio", "inlier_ratio", lambda v: v < 0.999),
    (dict(max_median_reprojection_px=0.01), "reprojection_error", "median_reprojection_px", lambda v: v > 0.01),
])
def test_each_qc_check_fails_a_pair_beyond_its_threshold_and_keeps_its_qc(scene, threshold, status, field, breaks):
    sequence, sparse, truth = scene
    result = estimate.estimate_relative_pose(sequence.rgb[I], sequence.rgb[J], sparse[I], sequence.K,
                                             PoseConfig(**threshold))
    assert not result.valid and result.qc["status"] == status, result.qc["status"]
    np.testing.assert_array_equal(result.T_ij, np.eye(4))
    assert breaks(result.qc[field]), result.qc[field]
    # the QC describes the estimate that was refused, not the identity stored in its place
    np.testing.assert_allclose(result.qc["translation_m"], np.linalg.norm(truth[:3, 3]), atol=TRANS_TOL_M)
    np.testing.assert_allclose(result.qc["rotation_deg"], estimate.rotation_angle_deg(truth[:3, :3]), atol=ROT_TOL_DEG)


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


def test_nearest_radius_follows_the_spacing_of_the_samples_above_its_floor():
    config = PoseConfig(nearest_radius_px=4.0, nearest_radius_spacing=0.32)
    sparse = np.zeros((480, 640), np.float32)
    sparse.flat[np.random.default_rng(0).choice(sparse.size, 500, replace=False)] = 3.0  # spacing 24.8 px
    np.testing.assert_allclose(estimate.nearest_radius(sparse, config), 0.32 * np.sqrt(480 * 640 / 500), rtol=1e-6)
    dense = np.ones((240, 320), np.float32)  # spacing 1 px: the floor
    assert estimate.nearest_radius(dense, config) == 4.0
    assert estimate.nearest_radius(sparse, PoseConfig(nearest_radius_spacing=0.0)) == 4.0  # fixed radius
    # the radius is what keypoint_depth uses: a lone sample 6 px away lends its depth at ~7.9 px, not at 4 px
    sparse[80:121, 80:121] = 0.0
    sparse[100, 100] = 2.0
    assert estimate.nearest_radius(sparse, config) > 6.5
    point = np.array([[106.0, 100.0]])
    assert estimate.keypoint_depth(point, sparse, config)[0] == 2.0
    assert estimate.keypoint_depth(point, sparse, PoseConfig(nearest_radius_spacing=0.0))[0] == 0.0


def test_motion_relative_error_puts_the_estimate_against_the_motion():
    truth = np.eye(4)
    truth[:3, 3] = [0.0, 0.0, 0.1]  # 10 cm forward, no rotation
    np.testing.assert_allclose(estimate.motion_relative_error(truth, truth, depth_m=2.0), 0.0, atol=1e-12)
    # the identity ("no motion") is exactly as far from the truth as the motion is large
    np.testing.assert_allclose(estimate.motion_relative_error(np.eye(4), truth, depth_m=2.0), 1.0, rtol=1e-12)
    turned = truth.copy()
    turned[:3, :3] = cv2.Rodrigues(np.array([0.0, np.radians(1.0), 0.0]))[0]  # 1 deg off: 3.5 cm at 2 m
    np.testing.assert_allclose(estimate.motion_relative_error(turned, truth, depth_m=2.0),
                               np.radians(1.0) * 2.0 / 0.1, rtol=1e-9)
    assert estimate.motion_relative_error(truth, np.eye(4), depth_m=2.0) == np.inf  # any error against no motion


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
    for bad in (dict(depth_policy="bilinear"), dict(pnp_method="dls"), dict(min_inliers=3),
                dict(nearest_radius_px=0.0, nearest_radius_spacing=0.0), dict(max_reference_error_ratio=0.0)):
        with pytest.raises(ValueError, match="poses."):
            estimate.validate_pose_config(dataclasses.replace(PoseConfig(), **bad))
