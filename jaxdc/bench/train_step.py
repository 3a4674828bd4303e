"""Throughput of the whole network's real jitted train step (images/s), one config per process.

`python -m jaxdc.bench.train_step '<spec json>'` measures one spec = {config, overrides, steps} and prints the
result as its last JSON line (the protocol of `jaxdc.bench.worker.run_worker_subprocess`).

The step is `jaxdc.train.step.make_train_step` (forward, Eq. 12 on every propagation step, gradients, Adam
update, state donated) on a random batch of the config's shapes (rgb, 500 sparse points, K, J adjacent frames
with small motions, valid poses). Compile time is measured separately (`lower(...).compile()`); then `steps`
timed steps after one warm-up step; images/s = batch / median step time; peak RSS of the step is the sampled
increase over the compiled state, with the page faults per step (`measure.timed_with_memory`).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from jaxdc.bench import measure, report
from jaxdc.bench.worker import run_worker_subprocess
from jaxdc.reference.scene import make_scene

NUM_SPARSE = 500


def random_batch(batch: int, height: int, width: int, adjacent: int, seed: int = 0) -> dict[str, np.ndarray]:
    """A training batch (numpy float32, `jaxdc.train.step.STEP_KEYS`) with the pipeline's shapes."""
    scene = make_scene(seed, batch, height, width, adjacent=adjacent)
    rng = np.random.default_rng(seed)
    sparse = np.zeros_like(scene["depth"])
    for n in range(batch):
        picks = rng.choice(height * width, size=min(NUM_SPARSE, height * width), replace=False)
        sparse[n].reshape(-1)[picks] = scene["depth"][n].reshape(-1)[picks]
    return {"rgb": scene["rgb"], "sparse": sparse, "K": scene["K"], "rgb_adj": scene["rgb_adj"],
            "pose": scene["pose"], "pose_valid": np.ones((batch, adjacent), np.float32), "gt": scene["depth"]}


def run_config(spec: dict) -> dict:
    """Compiles and times the train step of one config in this process: spec = {config, overrides, steps}."""
    import jax

    from jaxdc.config import config_to_dict, load_config
    from jaxdc.train.state import build_model, create_train_state, make_optimizer
    from jaxdc.train.step import make_train_step, step_inputs

    config = load_config(spec["config"], spec["overrides"])
    data = config.data
    batch = step_inputs(random_batch(config.train.batch_size, data.height, data.width,
                                     len(data.adjacent_offsets)))
    optimizer = make_optimizer(config.train, steps_per_epoch=1000)
    state = create_train_state(build_model(config), optimizer, config.seed)
    train_step = make_train_step(optimizer, config.loss)
    start = time.perf_counter()
    compiled = train_step.lower(state, batch).compile()
    compile_s = time.perf_counter() - start
    memory = compiled.memory_analysis()

    def one_step():
        nonlocal state
        state, metrics = compiled(state, batch)  # the old state is donated: always carry the new one
        jax.block_until_ready(metrics)

    times, rss_increase_mb, faults = measure.timed_with_memory(one_step, spec["steps"])
    median = float(np.median(times))
    return {"config": spec["config"], "overrides": spec["overrides"], "batch_size": config.train.batch_size,
            "height": data.height, "width": data.width, "remat": config.model.remat, "compile_s": compile_s,
            "times_s": times, "median_step_s": median, "images_per_s": config.train.batch_size / median,
            "xla_temp_mb": memory.temp_size_in_bytes / 2 ** 20 if memory else None,
            "peak_rss_increase_mb": rss_increase_mb, "page_faults_per_step": faults, "max_rss_mb": measure.max_rss_mb(),
            "model": config_to_dict(config)["model"]}


def run_config_subprocess(spec: dict, timeout_s: float = 1800, env: dict[str, str | None] | None = None) -> dict:
    """run_config in a fresh Python process (its environment changed by `env`: `worker.child_environment`)."""
    return run_worker_subprocess([sys.executable, "-m", "jaxdc.bench.train_step"], spec, timeout_s, env)


def _yes_no(flag) -> str:
    return "-" if flag is None else ("yes" if flag else "no")


def train_step_markdown(results: list[dict]) -> str:
    """One row per measured config: batch, size and remat stated beside images/s."""
    lines = ["| config | overrides | batch | H x W | remat | compile s | median step s | images/s | XLA temp MB "
             "| peak RSS +MB | page faults / step |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in results:
        overrides = " ".join(r["overrides"]) or "-"
        if "error" in r:
            lines.append(f"| {r['config']} | {overrides} | | | | failed: {r['error']} | | | | | |")
            continue
        temp = "-" if r["xla_temp_mb"] is None else f"{r['xla_temp_mb']:.0f}"
        lines.append(f"| {r['config']} | {overrides} | {r['batch_size']} | {r['height']}x{r['width']} "
                     f"| {_yes_no(r.get('remat'))} | {r['compile_s']:.1f} | {r['median_step_s']:.2f} "
                     f"| {r['images_per_s']:.3g} | {temp} | {r['peak_rss_increase_mb']:.0f} "
                     f"| {report.number(r.get('page_faults_per_step'), '.0f')} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(json.dumps(run_config(json.loads(sys.argv[1]))))
