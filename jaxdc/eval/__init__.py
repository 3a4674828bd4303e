"""Evaluation layer: metrics, classical baselines, tables, figures, point clouds, and `evaluate`.

It imports neither `jaxdc.train` nor `jaxdc.poses`: networks arrive loaded (see
`jaxdc.workflows.evaluate_checkpoints`).
"""
