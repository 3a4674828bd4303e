"""Train-step throughput (images/s) of the whole network for the synthetic and NYU-sized configs.

    python benchmarks/bench_train_step.py [--out benchmarks/results] [--configs synthetic,nyu]
        [--nyu-batch 1] [--steps 3] [--set section.field=value ...]

For each config the real jitted step of `jaxdc.train.step.make_train_step` (forward, Eq. 12 on every
propagation step, gradients, Adam update, state donated) runs on a random batch of the config's shapes
(rgb, 500 sparse points, K, J adjacent frames with small motions, valid poses). Compile time is measured
separately (`lower(...).compile()`); then `--steps` timed steps after one warm-up step; images/s =
batch / median step time. Each config runs in its own process (peak RSS of the step is the sampled
increase over the compiled state, as in jaxdc.bench).

The paper's NYU step (batch 12 at 228x304, ResNet-34, C = 32) needs tens of GB and minutes per step on a
2-core CPU, so on CPU the NYU-sized config runs with --nyu-batch (default 1) and ModelConfig.remat (per-step
rematerialisation of the propagation); gpu.sh passes --nyu-batch 12. Both settings are recorded.

Writes train_step.json and train_step.md to --out.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from jaxdc import bench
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
    """Compiles and times the train step of one config (in this process): spec = {config, overrides, steps}."""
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

    times, rss_increase_mb = bench.timed_with_memory(one_step, spec["steps"])
    median = float(np.median(times))
    return {"config": spec["config"], "overrides": spec["overrides"], "batch_size": config.train.batch_size,
            "height": data.height, "width": data.width, "compile_s": compile_s, "times_s": times,
            "median_step_s": median, "images_per_s": config.train.batch_size / median,
            "xla_temp_mb": memory.temp_size_in_bytes / 2 ** 20 if memory else None,
            "peak_rss_increase_mb": rss_increase_mb, "max_rss_mb": bench.max_rss_mb(),
            "model": config_to_dict(config)["model"]}


def markdown(report: dict) -> str:
    lines = ["# Train-step throughput (whole network, jitted step)", "",
             bench.machine_markdown(report["machine"], report["matmul_peak"]), "",
             "| config | overrides | batch | H x W | compile s | median step s | images/s | XLA temp MB "
             "| peak RSS +MB |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in report["results"]:
        overrides = " ".join(r["overrides"]) or "-"
        if "error" in r:
            lines.append(f"| {r['config']} | {overrides} | | | failed: {r['error']} | | | | |")
            continue
        temp = "-" if r["xla_temp_mb"] is None else f"{r['xla_temp_mb']:.0f}"
        lines.append(f"| {r['config']} | {overrides} | {r['batch_size']} | {r['height']}x{r['width']} "
                     f"| {r['compile_s']:.1f} | {r['median_step_s']:.2f} | {r['images_per_s']:.3g} | {temp} "
                     f"| {r['peak_rss_increase_mb']:.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    parser.add_argument("--configs", default="synthetic,nyu", help="comma-separated config names (configs/)")
    parser.add_argument("--nyu-batch", type=int, default=1, help="batch size of the nyu config (paper: 12)")
    parser.add_argument("--steps", type=int, default=3, help="timed steps per config (after one warm-up)")
    parser.add_argument("--timeout-s", type=float, default=1800, help="per-config limit")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        help="extra override for every config, e.g. model.remat=True")
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(run_config(json.loads(args.worker))))
        return 0
    report = {"machine": bench.machine_info(), "matmul_peak": bench.matmul_peak(), "results": []}
    for name in (c for c in args.configs.split(",") if c):
        overrides = list(args.overrides)
        if name == "nyu":
            overrides += [f"train.batch_size={args.nyu_batch}", "model.remat=True"]
        print(f"[{time.strftime('%H:%M:%S')}] {name} {overrides} ...", file=sys.stderr, flush=True)
        result = bench.run_worker_subprocess([sys.executable, os.path.abspath(__file__), "--worker"],
                                              {"config": name, "overrides": overrides, "steps": args.steps},
                                              args.timeout_s)
        outcome = result["error"] if "error" in result else f"{result['images_per_s']:.3g} images/s"
        print(f"[{time.strftime('%H:%M:%S')}] {name}: {outcome}", file=sys.stderr, flush=True)
        report["results"].append(result)
    text = markdown(report)
    print(text)
    print("saved:", *bench.save_results(report, text, args.out, "train_step"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
