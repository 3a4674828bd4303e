"""Config of training: optimiser, schedule, loop, logging and checkpoints."""

from __future__ import annotations

import dataclasses

from jaxdc.field_checks import FieldChecks

# train.trainable values: "all", or the name of the one top-level network part that learns.
TRAINABLE = ("all", "propagation")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    batch_size: int = 4  # global batch size (images per step)
    learning_rate: float = 1e-4  # Adam initial learning rate
    lr_halving_epochs: float = 15.0  # the learning rate halves every this many epochs (when lr_halving_steps is 0)
    lr_halving_steps: int = 0  # the learning rate halves every this many steps; 0 = every lr_halving_epochs epochs
    epochs: float = 60.0  # training length in epochs (num_steps wins when > 0)
    num_steps: int = 0  # training length in steps; 0 = derive from epochs
    log_every: int = 10  # steps between JSON metric lines
    diagnostics_images: int = 2  # first images of each logged batch the propagation diagnostics run on (0 = off)
    checkpoint_every: int = 200  # steps between orbax checkpoints
    max_checkpoints: int = 2  # checkpoints kept on disk
    max_nonfinite_steps: int = 5  # training stops after this many consecutive steps with a non-finite loss/gradient
    workdir: str = "runs/synthetic"  # metrics.jsonl, checkpoints/ and config.json go here
    # Fine-tuning: a fresh run starts from this checkpoint's network (a workdir, its checkpoints/ or one step)
    # with a fresh optimiser at step 0; "" = from the config's random initialisation. Ignored on --resume.
    init_checkpoint: str = ""
    # Which parameters learn: "all", or "propagation" (psi and phi only; the encoder-decoder, so D0 and the
    # guidance, stays as initialised: a second stage on top of init_checkpoint).
    trainable: str = "all"

    def problems(self) -> list[str]:
        """Values no run can use (`jaxdc.field_checks`); [] when the section is usable."""
        checks = FieldChecks("train", self)
        checks.at_least(1, "batch_size", "log_every", "checkpoint_every", "max_checkpoints", "max_nonfinite_steps")
        checks.at_least(0, "num_steps", "lr_halving_steps", "diagnostics_images")
        checks.positive("learning_rate", "lr_halving_epochs", "epochs")
        checks.one_of("trainable", TRAINABLE)
        checks.require("workdir", bool(self.workdir.strip()), "must name a folder")
        return checks.problems
