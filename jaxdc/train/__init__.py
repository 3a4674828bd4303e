"""Training layer: state.py (TrainState, Adam + schedule), step.py (the jitted train step), loop.py
(`train`, the `jaxdc train` command), checkpoint.py (orbax checkpoints, `load_model`).

Nothing is imported here: jaxdc.config imports jaxdc.train.config, and the heavier modules import jaxdc.config.
"""
