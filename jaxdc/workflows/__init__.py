"""Workflows: commands that chain the layers below them (data, poses, train, eval) into one job.

evaluate_checkpoints.py (`jaxdc eval`), complete.py (`jaxdc complete`), ablate.py (`jaxdc ablate`),
demo.py (`jaxdc demo`). Nothing below this package imports it.
"""
