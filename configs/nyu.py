"""NYU-Depth-v2 with the paper's settings (batch 12, Adam 1e-4 halved every 15 epochs, 60 epochs, 500 points).

Run: `jaxdc poses --config configs/nyu.py --data data/nyudepthv2 --split train`, then
`jaxdc train --config configs/nyu.py`
(`--set data.root=...` for another location), then `jaxdc eval --checkpoint runs/nyu --data data/nyudepthv2`.
Run time on 2 CPU cores: not practical. The whole train step of this network runs at 0.105 images/s
at batch 1 with `model.remat` (benchmarks/results/train_step.md, a 2-core AMD VM), so 60 epochs take months;
the config is meant for a GPU, where it has not yet been measured. Expected result: not yet measured.
"""

from jaxdc.config import Config
from jaxdc.data.config import DataConfig
from jaxdc.eval.config import EvalConfig
from jaxdc.losses.config import LossConfig
from jaxdc.model.config import ModelConfig
from jaxdc.train.config import TrainConfig


def get_config() -> Config:
    return Config(
        name="nyu",
        paper_recipe=True,  # the published settings: diagnostics that replace the method are refused
        # 228x304 is the protocol's centre crop of the half-resolution frames.
        data=DataConfig(dataset="nyu", root="data/nyudepthv2", height=228, width=304, num_sparse=500,
                        adjacent_offsets=(-1, 1)),
        model=ModelConfig(encoder_depth=34, base_width=64, guidance_channels=32, propagation_steps=6,
                          num_neighbours=8, window_radius=4, mlp_hidden=64,
                          # Blocks of <= 1024 px, not the default 4096: faster at hidden 64 on CPU, batch 1
                          # (benchmarks/README.md). A block is at least one row of every image, so from
                          # batch 7 (this config's 12 included) both give the same one-row blocks.
                          propagation_block_pixels=1024),
        loss=LossConfig(gamma_photometric=0.1, gamma_smoothness=0.1),
        train=TrainConfig(batch_size=12, learning_rate=1e-4, lr_halving_epochs=15, epochs=60,
                          checkpoint_every=2000, workdir="runs/nyu"),
        eval=EvalConfig(protocol="nyu", sparsity=(500,)),
    )
