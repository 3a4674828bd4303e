"""Training layer: state.py (TrainState, Adam + schedule), step.py (the jitted train step), loop.py
(`train`, the `jaxdc train` command), checkpoint.py (verified orbax checkpoints, `load_model`),
workdir_lock.py (one run per workdir), resume.py (which config changes a resume accepts),
distributed.py (data-parallel training).

Nothing is imported here: jaxdc.config imports jaxdc.train.config, and the heavier modules import jaxdc.config.
"""
