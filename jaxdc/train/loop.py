"""`jaxdc train`: the training loop (progress bar, JSON-line metrics, checkpoints, resume).

Every `train.log_every` steps (and at the last step) one JSON line goes to <workdir>/metrics.jsonl: the
step, the mean of every step metric over the steps since the previous line (`skipped` and
`learning_rate` are the latest values), images_per_sec and seconds_per_step of that window (the first
window includes compilation), and the propagation diagnostics (`jaxdc.model.diagnostics`: prop<t>_change_m,
prop<t>_self_weight, prop<t>_entropy per step t) of the updated model on the first `train.diagnostics_images`
images of that step's batch, with all their sparse points (outside the jitted step; single-process runs). TensorBoard scalars go to <workdir>/tensorboard when the `tensorboard`
package is installed (nothing otherwise). Checkpoints every `train.checkpoint_every` steps and at the end
(layout: `jaxdc.train.checkpoint`).

With several devices the step runs data-parallel over all of them (`jaxdc.train.distributed`: batch
split over a device mesh, state replicated; train.batch_size is the global batch); with several
processes (started from the JAXDC_* environment variables of that module) each reads its own rows of
every batch, and only process 0 writes config.json, metrics, TensorBoard and the progress bar. With one
device nothing of that is involved.

`resume=True` restores the newest good checkpoint (parameters, optimiser state, step, RNG key, data
iterator position; a damaged one is set aside, `jaxdc.train.checkpoint`) and continues; because every
batch is a pure function of (seed, step) and the step is deterministic, the continued run matches an
uninterrupted one step for step. Metric lines logged after that checkpoint by the interrupted run are
dropped. The stored config must equal the current one (`jaxdc.train.resume`).

Nothing lost, nothing silently wrong: the workdir is locked for the run (`workdir_lock`); SIGINT or
SIGTERM saves a checkpoint of the current step and raises `Interrupted`; `train.max_nonfinite_steps`
consecutive steps with a non-finite loss or gradient raise `TrainingDiverged` (the last checkpoint,
of finite parameters, is kept); a batch without any sparse point is an InputDataError. Non-finite
values are written to metrics.jsonl as `null` (bare NaN is not JSON).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
import warnings

import jax
import numpy as np
from flax import nnx
from tqdm import tqdm

from jaxdc.config import Config, check_supervision, config_to_json, validate_config
from jaxdc.data.pipeline import make_train_iterator, steps_per_epoch
from jaxdc.errors import ConfigError, InputDataError, Interrupted, TrainingDiverged
from jaxdc.interrupts import StopRequests
from jaxdc.model import diagnostics
from jaxdc.train import distributed
from jaxdc.train.checkpoint import CHECKPOINTS, Checkpointer, initial_model
from jaxdc.train.resume import check_resume_config
from jaxdc.train.state import create_train_state, schedule_warning
from jaxdc.train.step import optimizer_and_step, step_inputs
from jaxdc.train.workdir_lock import WorkdirLock

LATEST_VALUE_METRICS = ("skipped", "learning_rate")  # logged as the window's last value, not its mean


def total_steps(config: Config, epoch_steps: int) -> int:
    """train.num_steps if > 0, else train.epochs epochs of `epoch_steps` steps."""
    return config.train.num_steps if config.train.num_steps > 0 else max(1, round(config.train.epochs * epoch_steps))


def summarise(window: list[dict], seconds: float, batch_size: int) -> dict:
    """One log record from the host metrics of consecutive steps (module docstring); a non-finite mean
    (a NaN loss in the window) becomes None, written as JSON `null`."""
    record = {}
    for key in window[0]:
        values = [float(m[key]) for m in window]
        record[key] = values[-1] if key in LATEST_VALUE_METRICS else float(np.mean(values))
    record["images_per_sec"] = len(window) * batch_size / seconds
    record["seconds_per_step"] = seconds / len(window)
    return _null_if_not_finite(record)


def _null_if_not_finite(record: dict) -> dict:
    """`record` with every non-finite float replaced by None (JSON `null`: a bare NaN is not JSON)."""
    return {key: None if isinstance(value, float) and not math.isfinite(value) else value
            for key, value in record.items()}


class _TensorBoard:
    """Scalar summaries through tensorboard's own writer when that package is installed; else no-op."""

    def __init__(self, logdir: str | None):
        if logdir is None:  # not the logging process
            self.writer = None
            return
        try:
            from tensorboard.summary import Writer
        except ImportError:
            self.writer = None
        else:
            self.writer = Writer(logdir)

    def write(self, step: int, record: dict) -> None:
        if self.writer is not None:
            for key, value in record.items():
                if value is not None:
                    self.writer.add_scalar(key, value, step=step)
            self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def _diagnostics_record(state, batch: dict, images: int) -> dict:
    """`diagnostics.log_record` of the state's model on the first `images` images of `batch` ({} when 0)."""
    if images < 1 or jax.process_count() > 1:  # multi-process: not run (slicing global arrays is unchecked there)
        return {}
    model = nnx.merge(state.graphdef, state.params, state.rest)
    return diagnostics.log_record(diagnostics.diagnose(model, *(batch[key][:images] for key in ("rgb", "sparse", "K"))))


def _truncate_metrics(path: str, step: int) -> None:
    """Drops the metric lines after `step` (logged by a run that was killed before its next checkpoint)."""
    if not os.path.isfile(path):
        return
    with open(path) as f:
        kept = [line for line in f if line.strip() and json.loads(line)["step"] <= step]
    with open(path, "w") as f:
        f.writelines(kept)


def _prepare_workdir(checkpointer: Checkpointer, config: Config, resume: bool, allow_config_change: bool,
                     workdir: str) -> None:
    """Refuses a fresh run into a workdir with checkpoints, and a resume whose config differs
    (`jaxdc.train.resume`); both before anything in the workdir is written."""
    latest = checkpointer.latest_step()
    if latest is None:
        return
    if not resume:
        raise ConfigError(f"{workdir} already holds checkpoints of a run (newest: step {latest}): continue it with "
                          "--resume, or choose another train.workdir (or delete its checkpoints/ to start over)")
    stored = checkpointer.stored_config()
    if stored is not None:
        for change in check_resume_config(stored, config, allow_config_change, workdir):
            print(f"resume: accepted config change {change}")


def _check_has_sparse_points(batch: dict, step: int, config: Config) -> None:
    """InputDataError for a batch without one sparse point: the sparse loss would be 0, silently."""
    if not np.any(np.asarray(batch["sparse"]) > 0):
        frames = np.asarray(batch["index"]).tolist()
        raise InputDataError(config.data.root, f"the training batch of step {step} (frame indices {frames}) holds "
                                               "no sparse depth point: the sparse-depth files of these frames "
                                               f"(data.sparse_variant={config.data.sparse_variant!r}) are empty")


def train(config: Config, resume: bool = False, allow_config_change: bool = False) -> dict:
    """Trains `config` in config.train.workdir; returns a summary dict.

    Summary keys: workdir, checkpoint_dir, start_step, steps (final step), steps_per_epoch, final
    (the last metrics record), steps_per_sec (steady state: excluding the first window, which compiles;
    null if there was only one window).
    ConfigError: an invalid config, a workdir in use by another run, a fresh run into a workdir that
    already holds checkpoints (pass resume=True to continue it, or choose another train.workdir), or a
    resume whose config differs from the stored one (`jaxdc.train.resume`; allow_config_change lets the
    safe fields differ). Interrupted on SIGINT/SIGTERM, TrainingDiverged on a run gone non-finite
    (module docstring). A diagnostic loss (`check_supervision`) prints a warning line first, or is
    refused for a paper-recipe config.
    """
    validate_config(config)
    warning = check_supervision(config)
    distributed.initialize_from_env()  # multi-host runs (JAXDC_COORDINATOR, ...); before any JAX computation
    logging = distributed.is_logging_process()
    if warning and logging:
        print(warning, file=sys.stderr)
    workdir = os.path.abspath(config.train.workdir)
    with contextlib.ExitStack() as stack:
        if logging:  # the other processes of a multi-host run share process 0's workdir
            stack.enter_context(WorkdirLock(workdir))
        checkpointer = Checkpointer(os.path.join(workdir, CHECKPOINTS), config.train.max_checkpoints)
        stack.callback(checkpointer.close)
        _prepare_workdir(checkpointer, config, resume, allow_config_change, workdir)
        return _train(config, checkpointer, workdir, logging)


def _train(config: Config, checkpointer: Checkpointer, workdir: str, logging: bool) -> dict:
    """`train` inside the locked, checked workdir."""
    if logging:
        with open(os.path.join(workdir, "config.json"), "w") as f:
            f.write(config_to_json(config) + "\n")

    epoch_steps = steps_per_epoch(config)
    num_steps = total_steps(config, epoch_steps)
    starved = schedule_warning(config.train, epoch_steps, num_steps)
    if starved and logging:
        warnings.warn(starved, stacklevel=2)
    mesh = distributed.training_mesh(config.train.batch_size)  # None with one device
    optimizer, train_step = optimizer_and_step(config.train, epoch_steps, config.loss)
    state = create_train_state(initial_model(config), optimizer, config.seed)
    if mesh is not None:
        train_step = distributed.sharded_train_step(optimizer, config.loss, mesh, config.train.trainable)
        state = distributed.replicate(state, mesh)
    if jax.process_count() > 1:
        iterator = distributed.process_train_iterator(config, start_step=0)
    else:
        iterator = make_train_iterator(config, start_step=0)
    metrics_path = os.path.join(workdir, "metrics.jsonl")
    if checkpointer.latest_step() is not None:  # `train` let only a resume get here with checkpoints
        state = checkpointer.restore(state, iterator)
        if logging:
            _truncate_metrics(metrics_path, int(state.step))
            print(f"resuming {workdir} at step {int(state.step)}")
    elif logging and os.path.exists(metrics_path):
        os.remove(metrics_path)  # no checkpoint: a fresh run, whatever an earlier attempt logged
    start = step = saved = int(state.step)

    board = _TensorBoard(os.path.join(workdir, "tensorboard") if logging else None)
    batch_size = config.train.batch_size
    window, window_start, final, rates = [], time.perf_counter(), {}, []
    non_finite_run = 0  # consecutive steps whose update was skipped
    progress = tqdm(total=num_steps, initial=step, desc="train", unit="step", disable=None if logging else True,
                    dynamic_ncols=True)

    def log_window() -> None:
        nonlocal window, window_start, final
        host = jax.device_get(window)
        seconds = time.perf_counter() - window_start
        final = {"step": step, **summarise(host, seconds, batch_size),
                 **_null_if_not_finite(_diagnostics_record(state, batch, config.train.diagnostics_images))}
        log.write(json.dumps(final, allow_nan=False) + "\n")
        log.flush()
        board.write(step, final)
        if step - len(window) > start:  # not the compiling first window
            rates.append(len(window) / seconds)
        loss = "nan" if final["loss"] is None else f"{final['loss']:.4g}"
        progress.set_postfix(loss=loss, img_s=f"{final['images_per_sec']:.1f}")
        window, window_start = [], time.perf_counter()

    try:
        with open(metrics_path if logging else os.devnull, "a") as log, StopRequests() as stop:
            while step < num_steps:
                batch = next(iterator)
                _check_has_sparse_points(batch, step + 1, config)
                batch = step_inputs(batch)
                if mesh is not None:
                    batch = distributed.place_batch(batch, mesh)
                state, metrics = train_step(state, batch)
                step += 1
                window.append(metrics)
                non_finite_run = 0 if bool(metrics["finite"]) else non_finite_run + 1
                if non_finite_run >= config.train.max_nonfinite_steps:
                    log_window()
                    raise TrainingDiverged(
                        f"{workdir}: {non_finite_run} consecutive steps (up to step {step}) had a non-finite loss "
                        f"or gradient (train.max_nonfinite_steps={config.train.max_nonfinite_steps}): stopped. "
                        f"The last checkpoint (step {checkpointer.latest_step()}) is kept; see metrics.jsonl "
                        "(null = not finite), and check the pose table and the data")
                if step % config.train.log_every == 0 or step == num_steps:
                    log_window()
                if step % config.train.checkpoint_every == 0 or step == num_steps:
                    checkpointer.save(state, iterator, config)
                    saved = step
                progress.update(1)
                if stop.requested:
                    if window:
                        log_window()
                    if saved != step:
                        checkpointer.save(state, iterator, config)  # `train` waits for the write on the way out
                    raise Interrupted(stop.signum, f"training stopped at step {step}; its checkpoint is saved in "
                                                   f"{checkpointer.directory}: continue with --resume")
    finally:
        progress.close()
        board.close()
    return {"workdir": workdir, "checkpoint_dir": checkpointer.directory, "start_step": start, "steps": step,
            "steps_per_epoch": epoch_steps, "final": final,
            "steps_per_sec": float(np.mean(rates)) if rates else None}
