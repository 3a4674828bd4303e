"""Config of the offline pose stage (SIFT + PnP/RANSAC)."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class PoseConfig:
    source: str = "sift_pnp"  # "sift_pnp" (estimated) or "dataset" (GT / VIO poses of the dataset)
    ratio: float = 0.8  # Lowe ratio test of the 2-NN brute-force matching
    depth_policy: str = "nearest"  # how keypoints get depth from the sparse map ("nearest" or "dilate")
    reprojection_error_px: float = 2.0  # RANSAC inlier threshold in pixels
    ransac_iterations: int = 1000  # RANSAC iterations of solvePnPRansac
    ransac_confidence: float = 0.999  # RANSAC confidence of solvePnPRansac
    min_inliers: int = 12  # a pair with fewer PnP inliers fails
    min_inlier_ratio: float = 0.3  # a pair whose inliers / correspondences is below this fails
    max_translation_m: float = 1.0  # a pair moving more than this between adjacent frames fails
    seed: int = 0  # OpenCV RNG seed so that RANSAC is reproducible
    workers: int = 2  # worker processes (OpenCV limited to one thread each)
