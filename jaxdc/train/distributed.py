"""Data-parallel and multi-host training.

One 1-D device mesh over every device of every process (axis "data"). The batch is split on its leading
axis over that axis; parameters, optimiser state and metrics are replicated. The train step is the
ordinary `train_step_fn` under one `jax.jit` with explicit input/output shardings (no pmap): XLA
inserts the gradient all-reduce, so the step computes the same global-batch mean as on one device.

Multi-host (one process per host, or per GPU) uses JAX's own distributed runtime.
`initialize_from_env()` calls `jax.distributed.initialize` when the environment asks for it:

    JAXDC_COORDINATOR=host:port      address of process 0 (any free port; the same on every process)
    JAXDC_NUM_PROCESSES=N            number of processes
    JAXDC_PROCESS_ID=p               this process, 0 .. N-1
    JAXDC_LOCAL_DEVICE_IDS=0,1       optional: the local GPUs this process uses (default: all visible)
or
    JAXDC_DISTRIBUTED=auto           let JAX detect the cluster (Slurm, Open MPI, Cloud TPU, ...); a
                                     method name instead of "auto" (e.g. "slurm", "mpi4py") forces one.

With none of these set the run is single-process (one or several local devices) and nothing is called.
JAX's own JAX_COORDINATOR_ADDRESS / JAX_LOCAL_DEVICE_IDS are honoured by jax.distributed itself.

Data: each process reads only its own rows of every global batch (`process_train_iterator`): with P
processes and global batch B, process p's batch k holds rows p, p + P, p + 2P, ... of global batch k of
the single-process pipeline (B / P rows). `place_batch` assembles the processes' rows into one global
array, process p's rows in the p-th block of the mesh, so the global batch is a row permutation of the
single-process one: the step's batch mean is the same up to float summation order.

Only process 0 writes logs and reports (`is_logging_process`); every process takes part in orbax
checkpoints (each writes its iterator state, orbax writes the replicated arrays once).
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Mapping

import grain
import jax
import numpy as np
import optax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxdc.config import ConfigError
from jaxdc.data import pipeline
from jaxdc.losses import LossConfig
from jaxdc.train.state import TrainState
from jaxdc.train.step import train_step_fn

DATA_AXIS = "data"  # the one mesh axis: batch rows are split over it


@dataclasses.dataclass(frozen=True)
class DistributedConfig:
    """How to start JAX's distributed runtime; read from the environment by `from_env`."""

    coordinator_address: str | None = None  # "host:port" of process 0 (JAXDC_COORDINATOR)
    num_processes: int | None = None  # number of processes (JAXDC_NUM_PROCESSES)
    process_id: int | None = None  # this process, 0 .. num_processes-1 (JAXDC_PROCESS_ID)
    local_device_ids: tuple[int, ...] | None = None  # local devices of this process (JAXDC_LOCAL_DEVICE_IDS)
    cluster_detection: str | None = None  # "auto" or a jax cluster name (JAXDC_DISTRIBUTED)

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> DistributedConfig:
        """The JAXDC_* variables (module docstring); a partial or malformed set is a ConfigError."""
        env = os.environ if environ is None else environ
        explicit = ("JAXDC_COORDINATOR", "JAXDC_NUM_PROCESSES", "JAXDC_PROCESS_ID")
        given = [name for name in explicit if env.get(name)]
        if given and len(given) < len(explicit):
            missing = [name for name in explicit if name not in given]
            raise ConfigError(f"distributed training: {', '.join(given)} set but {', '.join(missing)} missing "
                              "(set all three, or JAXDC_DISTRIBUTED=auto on a Slurm/MPI/TPU cluster)")

        def integer(name: str) -> int | None:
            if not env.get(name):
                return None
            try:
                return int(env[name])
            except ValueError:
                raise ConfigError(f"distributed training: {name}={env[name]!r} is not an integer") from None

        ids = env.get("JAXDC_LOCAL_DEVICE_IDS")
        try:
            local = tuple(int(i) for i in ids.split(",")) if ids else None
        except ValueError:
            raise ConfigError(f"distributed training: JAXDC_LOCAL_DEVICE_IDS={ids!r} is not a list like 0,1") from None
        config = cls(coordinator_address=env.get("JAXDC_COORDINATOR") or None,
                     num_processes=integer("JAXDC_NUM_PROCESSES"), process_id=integer("JAXDC_PROCESS_ID"),
                     local_device_ids=local, cluster_detection=env.get("JAXDC_DISTRIBUTED") or None)
        if config.num_processes is not None and not 0 <= config.process_id < config.num_processes:
            raise ConfigError(f"distributed training: JAXDC_PROCESS_ID={config.process_id} must lie in "
                              f"0 .. JAXDC_NUM_PROCESSES-1 = {config.num_processes - 1}")
        return config

    @property
    def enabled(self) -> bool:
        return self.coordinator_address is not None or self.cluster_detection is not None


def initialize_from_env(environ: Mapping[str, str] | None = None) -> bool:
    """Starts jax.distributed when the environment configures it (module docstring); True if it runs.

    Call it before any other JAX computation. Calling it again, or after the runtime was started
    elsewhere, does nothing more.
    """
    config = DistributedConfig.from_env(environ)
    if jax.distributed.is_initialized():
        return True
    if not config.enabled:
        return False
    detection = None if config.cluster_detection in (None, "auto") else config.cluster_detection
    jax.distributed.initialize(coordinator_address=config.coordinator_address,
                               num_processes=config.num_processes, process_id=config.process_id,
                               local_device_ids=list(config.local_device_ids) if config.local_device_ids else None,
                               cluster_detection_method=detection)
    return True


def is_logging_process() -> bool:
    """True in the process that writes logs, progress and reports (process 0)."""
    return jax.process_index() == 0


def make_data_mesh(devices: list | None = None) -> Mesh:
    """The 1-D mesh (axis "data") over `devices` (default: all devices of all processes).

    Devices are ordered by (process, id), so each process's devices form one contiguous block of the
    batch axis: the block `place_batch` fills with that process's rows.
    """
    devices = jax.devices() if devices is None else list(devices)
    ordered = sorted(devices, key=lambda d: (d.process_index, d.id))
    return Mesh(np.array(ordered), (DATA_AXIS,))


def batch_sharding(mesh: Mesh) -> NamedSharding:
    """Arrays split on their leading (batch) axis over the mesh."""
    return NamedSharding(mesh, PartitionSpec(DATA_AXIS))


def replicated_sharding(mesh: Mesh) -> NamedSharding:
    """Arrays held whole on every device of the mesh."""
    return NamedSharding(mesh, PartitionSpec())


def per_process_batch_size(global_batch: int, num_devices: int, num_processes: int = 1) -> int:
    """Rows each process loads per step; ConfigError unless the global batch splits evenly over the devices.

    (The device count is a multiple of the process count, so an even split over the devices is one over
    the processes too.)
    """
    if global_batch <= 0 or global_batch % num_devices:
        raise ConfigError(f"train.batch_size = {global_batch} (the global batch) must be a positive multiple of "
                          f"the number of devices, {num_devices}: data parallelism gives every device the same "
                          "number of images")
    return global_batch // num_processes


def training_mesh(global_batch: int) -> Mesh | None:
    """The data mesh for `train` when there is more than one device (None: the single-device step runs
    unchanged); ConfigError unless `global_batch` splits evenly over the devices."""
    if jax.device_count() == 1:
        return None
    mesh = make_data_mesh()
    per_process_batch_size(global_batch, mesh.size, jax.process_count())
    return mesh


def make_sharded_train_step(optimizer: optax.GradientTransformation, loss_config: LossConfig, mesh: Mesh,
                            trainable: str = "all") -> Callable[[TrainState, dict], tuple[TrainState, dict]]:
    """`train_step_fn` under one jax.jit over `mesh`: state replicated (and donated), batch split on axis 0.

    Inputs: a replicated TrainState (`replicate`) and a global batch from `place_batch`; outputs: the
    replicated new state and replicated metrics (the same values as the single-device step).
    """
    replicated, split = replicated_sharding(mesh), batch_sharding(mesh)
    return jax.jit(train_step_fn(optimizer, loss_config, trainable), in_shardings=(replicated, split),
                   out_shardings=(replicated, replicated), donate_argnums=0)


@functools.lru_cache(maxsize=16)
def sharded_train_step(optimizer: optax.GradientTransformation, loss_config: LossConfig, mesh: Mesh,
                       trainable: str = "all") -> Callable[[TrainState, dict], tuple[TrainState, dict]]:
    """`make_sharded_train_step`, shared within the process (repeated `train()` calls compile once)."""
    return make_sharded_train_step(optimizer, loss_config, mesh, trainable)


def replicate(tree, mesh: Mesh):
    """A pytree (e.g. a fresh TrainState, the same on every process) replicated over the mesh.

    Multi-process: every process must pass the same values (it does: the model is built from config.seed).
    """
    sharding = replicated_sharding(mesh)
    return jax.tree.map(lambda x: jax.make_array_from_process_local_data(sharding, np.asarray(x), np.shape(x)),
                        tree)


def place_batch(local_batch: Mapping[str, np.ndarray], mesh: Mesh) -> dict:
    """This process's batch rows -> global arrays split over the mesh's data axis.

    local_batch: arrays with a leading axis of global_batch / process_count rows (one process: the whole
    batch), e.g. `step.step_inputs(...)`. The global arrays have process_count times as many rows,
    process p's rows in block p. ConfigError if the global batch does not split evenly over the devices.
    """
    count = jax.process_count()
    sharding = batch_sharding(mesh)
    placed = {}
    for key, value in local_batch.items():
        value = np.asarray(value)
        rows = value.shape[0] * count
        per_process_batch_size(rows, mesh.size, count)
        placed[key] = jax.make_array_from_process_local_data(sharding, value, (rows,) + value.shape[1:])
    return placed


def process_train_iterator(config, start_step: int = 0, process_index: int | None = None,
                           process_count: int | None = None) -> grain.DatasetIterator:
    """This process's training batches of `config` from step `start_step` (`pipeline.make_train_iterator`
    for one process); process index and count default to JAX's."""
    process_index = jax.process_index() if process_index is None else process_index
    process_count = jax.process_count() if process_count is None else process_count
    return pipeline.make_train_iterator(config, start_step, process_index, process_count)
