"""Relative pose of two frames from SIFT matches and frame i's sparse depth: PnP inside RANSAC.

Keypoints of frame i get a depth from frame i's sparse map (`PoseConfig.depth_policy`) and are
back-projected, at their sub-pixel positions, to 3-D points in camera i. Their SIFT matches in frame j
are 2-D points. PnP on these 3-D/2-D pairs returns the rigid motion that takes camera-i coordinates to
camera-j coordinates, which is exactly T_ij (docs/conventions.md); nothing is inverted afterwards.

Solver: `cv2.solvePnPRansac` with EPnP (default) as the minimal solver and an explicit inlier threshold,
iteration count and confidence; OpenCV re-fits the winning hypothesis on all its inliers, then
`cv2.solvePnPRefineLM` minimises the inliers' reprojection error, and the inliers are recounted with
the refined pose. `cv2.setRNGSeed(config.seed)` precedes every RANSAC call, so one pair always gives
the same pose (RANSAC draws from OpenCV's thread-local RNG).

A pair that cannot be solved returns identity with valid=False and the reason in qc["status"]; this
module never raises for a failed pair, only for malformed input (wrong shapes, a K that is not a pinhole
matrix: `jaxdc.data.io.check_intrinsics`) and for a bad config.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import cv2
import numpy as np

from jaxdc.data.io import check_intrinsics
from jaxdc.errors import InputDataError
from jaxdc.poses.config import PoseConfig

# Numeric QC of one pair; NaN where a failed pair never got that far. Stored as arrays in the table.
QC_FIELDS = ("num_keypoints_i", "num_keypoints_j", "num_matches", "num_correspondences", "num_inliers",
             "inlier_ratio", "median_reprojection_px", "translation_m", "rotation_deg")

# qc["status"]: "ok" or the first check that failed, in the order they are made.
STATUSES = ("ok", "same_frame", "too_few_keypoints", "no_sparse_depth", "too_few_correspondences",
            "ransac_failed", "too_few_inliers", "low_inlier_ratio", "reprojection_error",
            "implausible_translation", "implausible_rotation")

DEPTH_POLICIES = ("nearest", "dilate")
PNP_METHODS = {"epnp": cv2.SOLVEPNP_EPNP, "ap3p": cv2.SOLVEPNP_AP3P, "iterative": cv2.SOLVEPNP_ITERATIVE}
# Fewest correspondences every solver accepts inside RANSAC (EPnP samples 5 points, LM needs 4+).
MIN_POINTS = 6


@dataclasses.dataclass(frozen=True)
class Features:
    """SIFT keypoints of one image: sub-pixel `points` (N,2) float64 [u, v] and `descriptors` (N,128) float32."""

    points: np.ndarray
    descriptors: np.ndarray


class PoseEstimate(NamedTuple):
    """T_ij (4,4) float64 (camera i -> camera j, metres), valid, and qc (QC_FIELDS floats + "status")."""

    T_ij: np.ndarray
    valid: bool
    qc: dict


def validate_pose_config(config: PoseConfig) -> None:
    """Raises ValueError naming the field when a PoseConfig cannot be used."""
    if config.depth_policy not in DEPTH_POLICIES:
        raise ValueError(f"poses.depth_policy={config.depth_policy!r}: expected one of {DEPTH_POLICIES}")
    if config.pnp_method not in PNP_METHODS:
        raise ValueError(f"poses.pnp_method={config.pnp_method!r}: expected one of {tuple(PNP_METHODS)}")
    if config.min_inliers < MIN_POINTS:
        raise ValueError(f"poses.min_inliers={config.min_inliers}: must be >= {MIN_POINTS}")
    if not 0.0 < config.ratio <= 1.0:
        raise ValueError(f"poses.ratio={config.ratio}: must be in (0, 1]")
    if config.dilate_size < 1 or config.nearest_radius_px < 0 or config.reprojection_error_px <= 0:
        raise ValueError("poses.dilate_size must be >= 1, nearest_radius_px >= 0, reprojection_error_px > 0")


def to_gray_uint8(rgb: np.ndarray) -> np.ndarray:
    """(H,W,3) float RGB in [0,1] -> (H,W) uint8 grayscale (rounded, clipped; NaN -> 0)."""
    rgb8 = np.clip(np.rint(np.nan_to_num(rgb, nan=0.0) * 255.0), 0, 255).astype(np.uint8)
    return cv2.cvtColor(rgb8, cv2.COLOR_RGB2GRAY)


def extract_features(rgb: np.ndarray, config: PoseConfig) -> Features:
    """SIFT on the grayscale image; keypoint positions stay sub-pixel (never truncated)."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[-1] != 3:
        raise InputDataError("rgb", f"expected (H,W,3), got shape {rgb.shape}")
    keypoints, descriptors = cv2.SIFT_create(nfeatures=config.sift_features).detectAndCompute(
        to_gray_uint8(rgb), None)
    if descriptors is None or not keypoints:
        return Features(np.zeros((0, 2)), np.zeros((0, 128), np.float32))
    points = np.array([kp.pt for kp in keypoints], dtype=np.float64)
    return Features(points, descriptors.astype(np.float32))


def match_features(features_i: Features, features_j: Features, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """2-NN brute-force L2 matching with Lowe's ratio test -> (index into i (M,), index into j (M,)) int64."""
    if len(features_i.points) == 0 or len(features_j.points) < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(features_i.descriptors, features_j.descriptors, k=2)
    pairs = [(m.queryIdx, m.trainIdx) for m, n in (p for p in knn if len(p) == 2) if m.distance < ratio * n.distance]
    if not pairs:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    index = np.array(pairs, dtype=np.int64)
    return index[:, 0], index[:, 1]


def _sparse_2d(sparse: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H,W,1) or (H,W) sparse depth -> (H,W) float32 with non-finite and negative values set to 0."""
    sparse = np.asarray(sparse, dtype=np.float32)
    if sparse.ndim == 3 and sparse.shape[-1] == 1:
        sparse = sparse[..., 0]
    if sparse.shape != (height, width):
        raise InputDataError("sparse_i", f"expected ({height},{width},1), got shape {sparse.shape}")
    return np.where(np.isfinite(sparse) & (sparse > 0), sparse, 0.0).astype(np.float32)


def keypoint_depth(points: np.ndarray, sparse: np.ndarray, config: PoseConfig) -> np.ndarray:
    """Depth (M,) in metres for sub-pixel keypoints `points` (M,2) [u, v] from a (H,W) sparse map; 0 = none.

    "dilate" (the published approach): max-filter the sparse map with a dilate_size square and read it
    at the rounded keypoint. "nearest": the nearest sparse sample within nearest_radius_px of the
    sub-pixel keypoint, rejected when the samples within that radius span more than depth_consistency
    of its depth (the keypoint then likely sits on a depth edge, where borrowing a neighbour's depth is
    wrong by the size of the step).
    """
    height, width = sparse.shape
    if len(points) == 0:
        return np.zeros(0, np.float32)
    if config.depth_policy == "dilate":
        dilated = cv2.dilate(sparse, np.ones((config.dilate_size, config.dilate_size), np.uint8))
        u = np.clip(np.rint(points[:, 0]).astype(np.int64), 0, width - 1)
        v = np.clip(np.rint(points[:, 1]).astype(np.int64), 0, height - 1)
        return dilated[v, u]
    rows, cols = np.nonzero(sparse)
    if len(rows) == 0:
        return np.zeros(len(points), np.float32)
    # Candidates: the sample pixels in the window around the rounded keypoint that can lie within the
    # radius of the sub-pixel keypoint (|offset| <= radius + 0.5), in row-major order so ties are stable.
    sample_id = np.full((height, width), -1, np.int64)
    sample_id[rows, cols] = np.arange(len(rows))
    reach = int(np.floor(config.nearest_radius_px + 0.5))
    dv, du = np.mgrid[-reach:reach + 1, -reach:reach + 1].reshape(2, 1, -1)
    cand_u = np.rint(points[:, :1]).astype(np.int64) + du  # (M, window)
    cand_v = np.rint(points[:, 1:]).astype(np.int64) + dv
    inside = (cand_u >= 0) & (cand_u < width) & (cand_v >= 0) & (cand_v < height)
    ids = np.where(inside, sample_id[np.clip(cand_v, 0, height - 1), np.clip(cand_u, 0, width - 1)], -1)
    d2 = (cand_u - points[:, :1]) ** 2 + (cand_v - points[:, 1:]) ** 2
    within = (ids >= 0) & (d2 <= config.nearest_radius_px ** 2)
    z = np.where(within, sparse[rows, cols][np.maximum(ids, 0)], 0.0)
    nearest = np.where(within, d2, np.inf).argmin(axis=1)
    z_near = z[np.arange(len(points)), nearest]
    z_max = np.where(within, z, -np.inf).max(axis=1)
    z_min = np.where(within, z, np.inf).min(axis=1)
    ok = within.any(axis=1) & (z_max - z_min <= config.depth_consistency * z_near)
    return np.where(ok, z_near, 0.0).astype(np.float32)


def backproject_points(points: np.ndarray, depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels (M,2) [u, v] with depth (M,) metres -> camera points (M,3): X = (u-cx)/fx*Z, Y = (v-cy)/fy*Z."""
    z = depth.astype(np.float64)
    x = (points[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (points[:, 1] - K[1, 2]) / K[1, 1] * z
    return np.stack([x, y, z], axis=1)


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle (degrees) of a 3x3 rotation matrix."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


def pose_error(T_est: np.ndarray, T_ref: np.ndarray) -> tuple[float, float]:
    """(rotation error in degrees, translation error in metres) of T_est against T_ref, both (4,4) T_ij.

    Rotation: angle of R_est R_ref^T. Translation: |t_est - t_ref|, the error in where camera i's centre
    lies in camera-j coordinates.
    """
    rotation = rotation_angle_deg(T_est[:3, :3] @ T_ref[:3, :3].T)
    return rotation, float(np.linalg.norm(T_est[:3, 3] - T_ref[:3, 3]))


def failed(status: str, qc: dict | None = None) -> PoseEstimate:
    """Identity, valid=False, and the QC gathered so far (missing fields NaN) with the failure reason."""
    full = {name: float("nan") for name in QC_FIELDS}
    full.update(qc or {})
    full["status"] = status
    return PoseEstimate(np.eye(4), False, full)


def _reprojection_px(object_points, image_points, rvec, tvec, K) -> tuple[np.ndarray, np.ndarray]:
    """Reprojection error (N,) in pixels, and whether each point lies in front of camera j (N,) bool."""
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, K, None)
    error = np.linalg.norm(projected.reshape(-1, 2) - image_points, axis=1)
    z_j = (object_points @ cv2.Rodrigues(rvec)[0].T + tvec.reshape(1, 3))[:, 2]
    return error, z_j > 0


def estimate_from_features(features_i: Features, features_j: Features, sparse_i: np.ndarray, K: np.ndarray,
                           config: PoseConfig) -> PoseEstimate:
    """The pose stage after feature extraction (so a frame's SIFT can be reused across its pairs)."""
    K = check_intrinsics(K, "K")
    validate_pose_config(config)
    qc = {"num_keypoints_i": float(len(features_i.points)), "num_keypoints_j": float(len(features_j.points))}
    if min(len(features_i.points), len(features_j.points)) < MIN_POINTS:
        return failed("too_few_keypoints", qc)
    height, width = np.asarray(sparse_i).shape[:2]
    sparse = _sparse_2d(sparse_i, height, width)
    if not sparse.any():
        return failed("no_sparse_depth", qc)
    index_i, index_j = match_features(features_i, features_j, config.ratio)
    qc["num_matches"] = float(len(index_i))
    points_i = features_i.points[index_i]
    depth = keypoint_depth(points_i, sparse, config)
    has_depth = depth > 0
    object_points = backproject_points(points_i[has_depth], depth[has_depth], K)
    image_points = features_j.points[index_j][has_depth]
    count = len(object_points)
    qc["num_correspondences"] = float(count)
    if count < config.min_inliers:
        return failed("too_few_correspondences", qc)

    cv2.setRNGSeed(config.seed)
    try:
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            object_points, image_points, K, None, iterationsCount=config.ransac_iterations,
            reprojectionError=config.reprojection_error_px, confidence=config.ransac_confidence,
            flags=PNP_METHODS[config.pnp_method])
    except cv2.error:
        return failed("ransac_failed", qc)
    if not ok or inliers is None or len(inliers) < MIN_POINTS or not np.all(np.isfinite(rvec)) \
            or not np.all(np.isfinite(tvec)):
        return failed("ransac_failed", qc)
    if config.refine:
        inliers = inliers.reshape(-1)
        rvec, tvec = cv2.solvePnPRefineLM(object_points[inliers], image_points[inliers], K, None, rvec, tvec)
    error, in_front = _reprojection_px(object_points, image_points, rvec, tvec, K)
    is_inlier = (error < config.reprojection_error_px) & in_front
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.reshape(3)
    num_inliers = int(is_inlier.sum())
    qc.update(num_inliers=float(num_inliers), inlier_ratio=num_inliers / count,
              median_reprojection_px=float(np.median(error[is_inlier])) if num_inliers else float("nan"),
              translation_m=float(np.linalg.norm(T[:3, 3])), rotation_deg=rotation_angle_deg(T[:3, :3]))
    if not np.all(np.isfinite(T)):
        return failed("ransac_failed", qc)
    if num_inliers < config.min_inliers:
        return failed("too_few_inliers", qc)
    if qc["inlier_ratio"] < config.min_inlier_ratio:
        return failed("low_inlier_ratio", qc)
    if qc["median_reprojection_px"] > config.max_median_reprojection_px:
        return failed("reprojection_error", qc)
    if qc["translation_m"] > config.max_translation_m:
        return failed("implausible_translation", qc)
    if qc["rotation_deg"] > config.max_rotation_deg:
        return failed("implausible_rotation", qc)
    qc["status"] = "ok"
    return PoseEstimate(T, True, qc)


def estimate_relative_pose(rgb_i: np.ndarray, rgb_j: np.ndarray, sparse_i: np.ndarray, K: np.ndarray,
                           config: PoseConfig) -> PoseEstimate:
    """T_ij (camera i -> camera j) of two (H,W,3) float RGB frames in [0,1], from frame i's sparse depth.

    sparse_i: (H,W,1) or (H,W) metres, 0 = no sample. K: (3,3) intrinsics of both frames.
    Returns PoseEstimate(T_ij (4,4) float64, valid, qc); identity and valid=False on any failure.
    """
    if np.shape(rgb_i) != np.shape(rgb_j):
        raise InputDataError("rgb_j", f"shape {np.shape(rgb_j)} differs from rgb_i's {np.shape(rgb_i)}")
    _sparse_2d(sparse_i, *np.shape(rgb_i)[:2])  # shape check before the expensive part
    return estimate_from_features(extract_features(rgb_i, config), extract_features(rgb_j, config),
                                  sparse_i, K, config)
