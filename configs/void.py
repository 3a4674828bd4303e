"""VOID (500 VIO points) with the paper's settings (batch 12, Adam 1e-4 halved every 15 epochs, 60 epochs).

Run: `jaxdc poses --config configs/void.py --data data/void_release/void_500 --split train`, then
`jaxdc train --config configs/void.py`
(`--set data.root=...` for another location), then
`jaxdc eval --checkpoint runs/void --data data/void_release/void_500`.
Run time on 2 CPU cores: not practical. The whole train step of this network runs at 0.105 images/s
at batch 1 with `model.remat` already at NYU's 228x304 (benchmarks/results/train_step.md), and VOID's
frames are 480x640, so 60 epochs take months; the config is meant for a GPU, where it has not yet been
measured. Expected result: not yet measured.
"""

from jaxdc.config import Config
from jaxdc.data.config import DataConfig
from jaxdc.eval.config import EvalConfig
from jaxdc.losses.config import LossConfig
from jaxdc.model.config import ModelConfig
from jaxdc.train.config import TrainConfig


def get_config() -> Config:
    return Config(
        name="void",
        paper_recipe=True,  # the published settings: diagnostics that replace the method are refused
        # Adjacent frames t-10 and t+10 within a sequence, as in KBNet.
        data=DataConfig(dataset="void", root="data/void_release/void_500", height=480, width=640,
                        num_sparse=500, adjacent_offsets=(-10, 10)),
        model=ModelConfig(encoder_depth=34, base_width=64, guidance_channels=32, propagation_steps=6,
                          num_neighbours=8, window_radius=4, mlp_hidden=64,
                          # Blocks of <= 1024 px, not the default 4096: faster at hidden 64 on CPU, batch 1
                          # (benchmarks/README.md). A block is at least one row of every image, so from
                          # batch 7 (this config's 12 included) both give the same one-row blocks.
                          propagation_block_pixels=1024, remat=True),
        loss=LossConfig(gamma_photometric=0.1, gamma_smoothness=0.1),
        train=TrainConfig(batch_size=12, learning_rate=1e-4, lr_halving_epochs=15, epochs=60,
                          checkpoint_every=2000, workdir="runs/void"),
        eval=EvalConfig(protocol="void", sparsity=(500,)),
    )
