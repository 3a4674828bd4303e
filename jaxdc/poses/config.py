"""Config of the offline pose stage (SIFT + PnP/RANSAC)."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class PoseConfig:
    source: str = "sift_pnp"  # "sift_pnp" (estimated) or "dataset" (GT / VIO poses of the dataset)
    ratio: float = 0.8  # Lowe ratio test of the 2-NN brute-force matching
    sift_features: int = 0  # cap on SIFT keypoints per image (0 = no cap, OpenCV's default)
    depth_policy: str = "nearest"  # how keypoints get depth from the sparse map ("nearest" or "dilate")
    dilate_size: int = 4  # "dilate": side of the square max-filter applied to the sparse map (published: 4)
    # "nearest": a sparse sample within this radius (pixels) of a keypoint may lend it its depth; the radius
    # grows to nearest_radius_spacing * sqrt(H * W / samples in the frame), a fraction of the samples' mean
    # spacing, where that is larger: sparse samples at a high resolution (benchmarks/results/pose_accuracy.md).
    nearest_radius_px: float = 4.0
    nearest_radius_spacing: float = 0.32  # "nearest": radius as a fraction of the samples' spacing; 0 = fixed
    depth_consistency: float = 0.05  # "nearest": reject when samples within the radius span > this fraction of depth
    pnp_method: str = "epnp"  # RANSAC minimal solver: "epnp", "ap3p" or "iterative"
    refine: bool = True  # Levenberg-Marquardt refinement of the RANSAC pose on its inliers
    reprojection_error_px: float = 2.0  # RANSAC inlier threshold in pixels
    ransac_iterations: int = 1000  # RANSAC iterations of solvePnPRansac
    ransac_confidence: float = 0.999  # RANSAC confidence of solvePnPRansac
    min_inliers: int = 12  # a pair with fewer PnP inliers fails
    min_inlier_ratio: float = 0.3  # a pair whose inliers / correspondences is below this fails
    max_median_reprojection_px: float = 1.0  # a pair whose inliers' median reprojection error exceeds this fails
    max_translation_m: float = 1.0  # a pair moving more than this between adjacent frames fails
    max_rotation_deg: float = 30.0  # a pair rotating more than this between adjacent frames fails
    # Where the dataset has poses: a pair fails when its error against them is at least this fraction of
    # the motion itself (both measured as |translation| + angle * median sparse depth, metres); at 1 the
    # estimate is no better than "no motion" (on the demo's 96x128 data: 8 of 350 pairs).
    max_reference_error_ratio: float = 1.0
    seed: int = 0  # OpenCV RNG seed so that RANSAC is reproducible
    workers: int = 2  # worker processes (OpenCV limited to one thread each)
