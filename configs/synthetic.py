"""Default experiment: the embedded synthetic dataset, small enough to train on 2 CPU cores in minutes.

Run: `jaxdc demo` trains this config for 300 steps (`train.num_steps=300`) on 30 rendered rooms of 8
frames at 96x128 and evaluates it on the last 5 rooms: about 5 min in all on an idle 2-core CPU (13 min
on one loaded with other jobs), and Ours RMSE 0.1341 m against 0.1536 m for linear interpolation
(results/demo/REPORT.md; docs/evaluation.md, "Results on the synthetic data").
As written (1200 steps), `jaxdc synth --out data/synthetic ...`, `jaxdc poses --data data/synthetic`,
`jaxdc train --config configs/synthetic.py`: about 13 min of training on an idle 2-core CPU (0.65 s per
step). Its length was chosen on validation rooms, not the test rooms: on the
demo's data, 1200 steps gave Ours 0.872x linear RMSE and an MAE below linear's and the scaffold's, 300
steps 0.937x, 2400 steps no better (0.874x) (results/validation_study/README.md). On the demo's test rooms,
measured once: Ours RMSE 0.1261 m, 0.821x linear interpolation's, MAE 0.0408 m against linear's 0.0481 and
the scaffold's 0.0446; propagation 1.7 % better than D0 (results/synthetic_recipe/summary.md). That run is
the shipped rooms model, jaxdc/pretrained/rooms.npz. On 100 `jaxdc synth --style furnished` scenes the same
config with loss.gamma_photometric=1.0, loss.gamma_smoothness=0.01, train.num_steps=6000 and
train.lr_halving_steps=1875 (chosen on validation scenes; 96 min of steps on 2 cores) made the default shipped
model, jaxdc/pretrained/furnished.npz: test RMSE 0.837x linear interpolation's (results/furnished_recipe/summary.md).

Deviations from the paper's settings (configs/nyu.py), all for a short CPU run, each measured on the
demo's data (6 scenes x 20 frames at 96x128, 150 steps; docs/evaluation.md, "Results on the synthetic
data"):
- a smaller network: one residual block per stage, base width 16, C = 16, T = 3, 2-layer MLPs of 16,
  window radius 3 (98 % exact 3-D neighbours, vs 99.9 % at r = 4 for 1.7x the candidates);
- the scaffold input, so that D0 starts from a good interpolation instead of learning one;
- photometric intensity scale 1 (images in [0, 1]) instead of 255: at 255 the photometric term
  outweighs the sparse term ~100:1 and, on these small aliased renders, pulls D0 away from the
  measurements (test RMSE 0.152 m vs 0.142 m at scale 1);
- 20 % of the sparse points hidden from the network each step and kept as targets, so the sparse
  term supervises propagation where there is no measurement;
- learning rate 1e-3 (1e-4 learns too little in a few hundred steps), halved every 750 steps: a period in
  steps, so that it does not depend on how many frames the data has (in epochs, a small dataset's short
  epochs would halve it every few steps); 750 is the demo data's 15 epochs of 50 steps.
Like every config it keeps the DataConfig default of no zoom augmentation (a zoom thins the sparse points
in the crop, and the network then over-corrects the denser test input; docs/evaluation.md).
"""

from jaxdc.config import Config
from jaxdc.data.config import DataConfig
from jaxdc.eval.config import EvalConfig
from jaxdc.losses.config import LossConfig
from jaxdc.model.config import ModelConfig
from jaxdc.train.config import TrainConfig


def get_config() -> Config:
    return Config(
        name="synthetic",
        data=DataConfig(dataset="synthetic", root="data/synthetic", height=96, width=128, adjacent_offsets=(-2, 2)),
        model=ModelConfig(encoder_depth=10, base_width=16, guidance_channels=16, propagation_steps=3,
                          num_neighbours=8, window_radius=3, mlp_layers=2, mlp_hidden=16, scaffold=True),
        loss=LossConfig(intensity_scale=1.0, sparse_holdout=0.2),
        train=TrainConfig(batch_size=4, learning_rate=1e-3, lr_halving_steps=750, num_steps=1200, log_every=10,
                          checkpoint_every=200, workdir="runs/synthetic"),
        eval=EvalConfig(protocol="synthetic", sparsity=(500,)),
    )
