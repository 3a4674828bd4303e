"""Tiny training set-up shared by the train tests (and by test_distributed.py run as a script).

One model size, batch shape and optimiser setting throughout, so the whole folder compiles the train step
once (`optimizer_and_step` shares it within the process). A plain module, not conftest.py: other test
folders have a conftest too, and `from conftest import` would pick whichever was imported first.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxdc.config import Config
from jaxdc.data.config import DataConfig
from jaxdc.data.synth import render_sequence
from jaxdc.losses import LossConfig
from jaxdc.model.config import ModelConfig
from jaxdc.train.config import TrainConfig

HEIGHT, WIDTH, BATCH = 32, 32, 2


def tiny_config(root: str, workdir: str, **train) -> Config:
    """base_width 8, T = 2, 32x32 crops, batch 2; train fields overridable."""
    fields = dict(batch_size=BATCH, learning_rate=1e-3, num_steps=4, log_every=1, checkpoint_every=2,
                  max_checkpoints=3, workdir=workdir)
    fields.update(train)
    return Config(
        seed=0,
        data=DataConfig(dataset="synthetic", root=root, height=HEIGHT, width=WIDTH, adjacent_offsets=(-1, 1),
                        read_threads=0, prefetch=0),
        model=ModelConfig(base_width=8, guidance_channels=8, propagation_steps=2, mlp_hidden=8, window_radius=1,
                          num_neighbours=4),
        loss=LossConfig(photometric_scales=2),
        train=TrainConfig(**fields),
    )


def synthetic_batch(seed: int = 0) -> dict:
    """A batch with the pipeline's keys and shapes from `render_sequence` (no files): frames 1 and 2 of a
    scene, their neighbours at -1 and +1 with the exact relative poses, 5 % of the true depth as sparse."""
    sequence = render_sequence(seed, frames=BATCH + 2, height=HEIGHT, width=WIDTH)
    rng = np.random.default_rng(seed)
    frames = np.arange(1, BATCH + 1)
    adjacent = np.stack([frames - 1, frames + 1], axis=1)
    world = sequence.cam_to_world
    pose = np.stack([[np.linalg.inv(world[j]) @ world[i] for j in adj] for i, adj in zip(frames, adjacent)])
    gt = sequence.depth[frames, ..., None]
    return {
        "rgb": sequence.rgb[frames],
        "sparse": np.where(rng.random(gt.shape) < 0.05, gt, 0.0).astype(np.float32),
        "gt": gt,
        "K": np.repeat(sequence.K[None].astype(np.float32), BATCH, axis=0),
        "rgb_adj": sequence.rgb[adjacent],
        "pose": pose.astype(np.float32),
        "pose_valid": np.ones((BATCH, 2), np.float32),
        "index": frames.astype(np.int32),
    }


def replace_train(config: Config, **train) -> Config:
    return dataclasses.replace(config, train=dataclasses.replace(config.train, **train))
