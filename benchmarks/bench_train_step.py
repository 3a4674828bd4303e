"""Train-step throughput (images/s) of the whole network for the synthetic and NYU-sized configs.

    python benchmarks/bench_train_step.py [--out benchmarks/results] [--configs synthetic,nyu]
        [--nyu-batch 1] [--steps 3] [--set section.field=value ...]

Each config's real jitted train step runs in its own process (`jaxdc.bench.train_step`: random batch of the
config's shapes, compile time apart, `--steps` timed steps after a warm-up, images/s = batch / median step).

The paper's NYU step (batch 12 at 228x304, ResNet-34, C = 32) is sized for a GPU, so on CPU the NYU-sized
config runs with --nyu-batch (default 1) and ModelConfig.remat (per-step rematerialisation of the
propagation); gpu.sh passes --nyu-batch 12. Batch and remat are in every row.

Writes train_step.json and train_step.md to --out.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from jaxdc.bench import measure, report, train_step


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    parser.add_argument("--configs", default="synthetic,nyu", help="comma-separated config names (configs/)")
    parser.add_argument("--nyu-batch", type=int, default=1, help="batch size of the nyu config (paper: 12)")
    parser.add_argument("--steps", type=int, default=3, help="timed steps per config (after one warm-up)")
    parser.add_argument("--timeout-s", type=float, default=1800, help="per-config limit")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        help="extra override for every config, e.g. model.remat=True")
    args = parser.parse_args(argv)
    data = {"machine": measure.machine_info(), "matmul_peak": measure.matmul_peak(), "results": []}
    for name in (c for c in args.configs.split(",") if c):
        overrides = list(args.overrides)
        if name == "nyu":
            overrides += [f"train.batch_size={args.nyu_batch}", "model.remat=True"]
        print(f"[{time.strftime('%H:%M:%S')}] {name} {overrides} ...", file=sys.stderr, flush=True)
        result = train_step.run_config_subprocess({"config": name, "overrides": overrides, "steps": args.steps},
                                                  args.timeout_s)
        outcome = result["error"] if "error" in result else f"{result['images_per_s']:.3g} images/s"
        print(f"[{time.strftime('%H:%M:%S')}] {name}: {outcome}", file=sys.stderr, flush=True)
        data["results"].append(result)
    text = "\n\n".join(["# Train-step throughput (whole network, jitted step)",
                        report.machine_markdown(data["machine"], data["matmul_peak"]),
                        train_step.train_step_markdown(data["results"])])
    print(text)
    print("saved:", *report.save_results(data, text, args.out, "train_step"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
