"""poses layer: the offline relative-pose stage and its table file.

estimate.py: SIFT + PnP/RANSAC pose of one (frame, adjacent frame) pair, with QC;
table.py: the versioned pose-table file that the training pipeline joins by frame key;
stage.py: the `jaxdc poses` command (all pairs of a split, worker processes, resume).
"""
