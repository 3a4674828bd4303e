"""Default experiment: the embedded synthetic dataset, small enough to train on 2 CPU cores."""

from jaxdc.config import Config
from jaxdc.data.config import DataConfig
from jaxdc.eval.config import EvalConfig
from jaxdc.losses import LossConfig
from jaxdc.model.config import ModelConfig
from jaxdc.train.config import TrainConfig


def get_config() -> Config:
    return Config(
        name="synthetic",
        data=DataConfig(dataset="synthetic", root="data/synthetic", height=96, width=128, adjacent_offsets=(-2, 2)),
        model=ModelConfig(encoder_depth=18, base_width=16, guidance_channels=16, propagation_steps=6,
                          num_neighbours=8, window_radius=4, scaffold=True),
        loss=LossConfig(),
        train=TrainConfig(batch_size=4, learning_rate=1e-3, num_steps=600, log_every=10,
                          checkpoint_every=200, workdir="runs/synthetic"),
        eval=EvalConfig(protocol="synthetic", sparsity=(500,)),
    )
