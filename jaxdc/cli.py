"""The `jaxdc` command. Each subcommand parses its arguments here and calls one function of a layer.

Imports of the layers are deferred to the subcommand that needs them, so `jaxdc --help` is instant.
Exit codes, each with one line on stderr and no traceback: 2 for bad arguments (argparse errors,
unknown config keys, config values no run can use: `ConfigError`); 1 for bad input data
(`InputDataError`, naming the file and the problem) and for a training run gone non-finite; 130 / 143
when SIGINT / SIGTERM stopped a command (`train` and `poses` save their work first); 141 when the
reader of the output went away (`jaxdc poses ... | head`).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys

DEFAULT_CONFIG = "configs/synthetic.py"


def _add_config_args(p: argparse.ArgumentParser, default_help: str = DEFAULT_CONFIG) -> None:
    p.add_argument("--config", default=None, help=f"Python config file with get_config() (default: {default_help})")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override one config field, e.g. --set train.batch_size=4 (repeatable)")


def _load_config(args, config: str | None = None):
    from jaxdc.config import load_config
    return load_config(config or args.config or DEFAULT_CONFIG, args.overrides)


def _int_list(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def _int_at_least(minimum: int):
    """An argparse type: an integer >= minimum (a bad value is an argument error, exit code 2)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}")
        return value

    return parse


_positive_int = _int_at_least(1)
_non_negative_int = _int_at_least(0)


def _check_output_folder(path: str, flag: str) -> None:
    """ConfigError (exit 2) if `path`, to be made a folder, is an existing file: found before any work."""
    from jaxdc.errors import ConfigError
    if os.path.exists(path) and not os.path.isdir(path):
        raise ConfigError(f"{flag} {path}: is a file, not a folder (choose a folder to write into)")


def _check_output_file(path: str | None, flag: str, example: str = "poses_train.npz") -> None:
    """ConfigError (exit 2) if `path`, to be written as a file, is an existing folder."""
    from jaxdc.errors import ConfigError
    if path is not None and os.path.isdir(path):
        raise ConfigError(f"{flag} {path}: is a folder, not a file (name the file to write, e.g. {flag} "
                          f"{os.path.join(path, example)})")


# --- subcommands -------------------------------------------------------------------------------------

def _synth_parser(sub) -> None:
    p = sub.add_parser("synth", help="render the procedural synthetic RGB-D dataset (VOID or NYU HDF5 layout)")
    p.add_argument("--out", required=True, help="output folder (the dataset root)")
    p.add_argument("--format", choices=("void", "nyu", "tum"), default="void",
                   help="void: PNGs and list files (default); nyu: <out>/{train,val}/<scene>/<NNNNN>.h5 at 480x640, "
                        "read by the NYU reader (val/ = its test split); tum: <out>/{train,test}/<scene>/ TUM RGB-D "
                        "sequences (rgb.txt, depth.txt, groundtruth.txt, K.txt)")
    p.add_argument("--style", choices=("rooms", "furnished"), default="rooms",
                   help="rooms: a room with boxes (default); furnished: furniture made of parts, supersampled "
                        "colour, a Kinect-like sensor for the sparse points, hand-held camera")
    p.add_argument("--scenes", type=_positive_int, default=2, help="number of scenes / sequences")
    p.add_argument("--frames", type=_positive_int, default=30, help="frames per scene")
    p.add_argument("--height", type=_positive_int, default=None, help="image height in pixels (void: default 240)")
    p.add_argument("--width", type=_positive_int, default=None, help="image width in pixels (void: default 320)")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed -> byte-identical output)")
    p.add_argument("--test-scenes", type=_non_negative_int, default=None,
                   help="scenes held out for the test split (default: about a quarter, at least 1 "
                        "when there are 2 or more scenes)")
    p.set_defaults(run=_run_synth)


def _run_synth(args) -> int:
    _check_output_folder(args.out, "--out")
    if args.format == "nyu":
        from jaxdc.config import ConfigError
        from jaxdc.data.nyu import RAW_SHAPE
        from jaxdc.data.synth import write_nyu_dataset
        if (args.height, args.width) not in ((None, None), RAW_SHAPE):
            raise ConfigError(f"--format nyu writes {RAW_SHAPE[0]}x{RAW_SHAPE[1]} frames (the release's size); "
                              f"got --height {args.height} --width {args.width}")
        root = write_nyu_dataset(args.out, scenes=args.scenes, frames=args.frames, seed=args.seed,
                                 test_scenes=args.test_scenes, style=args.style)
        print(f"synthetic dataset (NYU HDF5 layout) written to {root}")
        return 0
    if args.format == "tum":
        from jaxdc.data.synth import write_tum_dataset
        root = write_tum_dataset(args.out, scenes=args.scenes, frames=args.frames, height=args.height or 240,
                                 width=args.width or 320, seed=args.seed, test_scenes=args.test_scenes,
                                 style=args.style)
        print(f"synthetic dataset (TUM RGB-D sequences) written to {root}")
        return 0
    from jaxdc.data.synth import render_dataset
    root = render_dataset(args.out, scenes=args.scenes, frames=args.frames, height=args.height or 240,
                          width=args.width or 320, seed=args.seed, test_scenes=args.test_scenes, style=args.style)
    print(f"synthetic dataset written to {root}")
    return 0


def _poses_parser(sub) -> None:
    p = sub.add_parser("poses", help="offline SIFT + PnP/RANSAC relative poses -> pose table")
    p.add_argument("--data", required=True, help="dataset root (VOID layout, synthetic, or NYU folder)")
    p.add_argument("--split", choices=("train", "test"), default="train")
    p.add_argument("--out", default=None, help="pose table file (default: <data>/poses_<split>.npz)")
    p.add_argument("--workers", type=_positive_int, default=None, help="worker processes")
    p.add_argument("--source", choices=("sift_pnp", "dataset"), default=None,
                   help="estimate poses (sift_pnp) or take the dataset's GT/VIO poses (dataset)")
    p.add_argument("--summary", action="store_true", help="print success rate and QC of an existing table")
    _add_config_args(p, default_help="the config named after the kind of data at --data: synthetic, void or nyu")
    p.set_defaults(run=_run_poses)


def _run_poses(args) -> int:
    _check_output_file(args.out, "--out")
    config_name = args.config
    if config_name is None and not args.summary:
        from jaxdc.config import ConfigError, resolve_config_path
        from jaxdc.data.readers import detect_dataset
        config_name = detect_dataset(args.data)  # configs/<kind>.py: the kind's adjacency and sparse settings
        try:
            resolve_config_path(config_name)
        except ConfigError:
            raise ConfigError(f"{args.data}: {config_name} data, and no config of that name ships: give --config "
                              f"FILE (with data.dataset = {config_name!r})") from None
        print(f"{args.data}: {config_name} data, config configs/{config_name}.py")
    config = _load_config(args, config_name)
    from jaxdc.poses.stage import run_pose_command
    return run_pose_command(config, data=args.data, split=args.split, out=args.out,
                            workers=args.workers, source=args.source, summary_only=args.summary)


def _train_parser(sub) -> None:
    p = sub.add_parser("train", help="self-supervised training (jitted step, JSON metrics, checkpoints)")
    _add_config_args(p)
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in the workdir")
    p.add_argument("--init", metavar="CHECKPOINT", default=None,
                   help="fine-tune: start from this checkpoint's or .npz model file's network (fresh optimiser, "
                        "step 0), or from a shipped model by name (furnished, rooms); recorded as "
                        "train.init_checkpoint (a shipped model as jaxdc/pretrained/<name>.npz, any other "
                        "path made absolute)")
    _add_allow_config_change(p)
    p.set_defaults(run=_run_train)


def _add_allow_config_change(p: argparse.ArgumentParser) -> None:
    p.add_argument("--allow-config-change", action="store_true",
                   help="resume although the fields that cannot change the result differ from the stored config "
                        "(train.num_steps, log and checkpoint intervals, input-pipeline speed, eval settings)")


def _run_train(args) -> int:
    config = _load_config(args)
    if args.init is not None:
        from jaxdc.config import apply_overrides
        from jaxdc.pretrained import init_path
        config = apply_overrides(config, [f"train.init_checkpoint={init_path(args.init)!r}"])
    from jaxdc.train.loop import train
    train(config, resume=args.resume, allow_config_change=args.allow_config_change)
    return 0


def _eval_parser(sub) -> None:
    p = sub.add_parser("eval", help="evaluate checkpoints and baselines; write JSON + Markdown tables")
    p.add_argument("--checkpoint", action="append", default=[],
                   help="train workdir, checkpoints/<step> folder or .npz model file (repeat for an ablation "
                        "table); default: the shipped furnished model (`python -m jaxdc.pretrained rooms`: the other)")
    p.add_argument("--data", required=True, help="dataset root")
    p.add_argument("--dataset", choices=("synthetic", "void", "nyu", "tum"), default=None,
                   help="the kind of data at --data, read with its reader (default: detected from the files)")
    p.add_argument("--variant", default=None, metavar="NAME",
                   help="VOID layout: evaluate the sparse lists <split>_sparse_depth_NAME.txt, e.g. features_150")
    p.add_argument("--protocol", choices=("nyu", "void", "synthetic"), default=None,
                   help="valid-pixel range and units (default: the dataset kind's)")
    p.add_argument("--sparsity", type=_int_list, default=None, help="comma-separated test sparsities, e.g. 200,500,800")
    p.add_argument("--split", choices=("train", "val", "test"), default=None,
                   help="split to evaluate (default: the checkpoint's eval.split, test); val = the last "
                        "data.val_scenes sequences of train, as the checkpoint was trained")
    p.add_argument("--out", default="eval", help="output folder for results.json and tables.md")
    p.add_argument("--overwrite", action="store_true",
                   help="replace results.json / tables.md if --out holds them (default: refuse)")
    p.set_defaults(run=_run_eval)


def _run_eval(args) -> int:
    _check_output_folder(args.out, "--out")
    from jaxdc.workflows.evaluate_checkpoints import run_eval_command
    if not args.checkpoint:
        from jaxdc.pretrained import default_checkpoint
        args.checkpoint = [default_checkpoint("eval")]
    return run_eval_command(checkpoints=args.checkpoint, data=args.data, protocol=args.protocol,
                            sparsity=args.sparsity, split=args.split, out=args.out, dataset=args.dataset,
                            variant=args.variant, overwrite=args.overwrite)


def _reach_parser(sub) -> None:
    p = sub.add_parser("reach", help="the best one step and T greedy steps of propagation from a network's D0, "
                                     "per neighbour set")
    p.add_argument("--checkpoint", required=True, help="train workdir, checkpoints/<step> folder or .npz model file")
    p.add_argument("--data", required=True, help="dataset root (its kind detected from the files)")
    p.add_argument("--k", type=_int_list, default=None,
                   help="comma-separated k of the 3-D and 2-D sets (default: the model's k and twice it)")
    p.add_argument("--sparsity", type=_positive_int, default=None,
                   help="sparse points per image (default: the checkpoint's first eval sparsity)")
    p.add_argument("--split", choices=("train", "val", "test"), default=None, help="default: the checkpoint's")
    p.add_argument("--tolerance", type=float, default=None,
                   help="relative depth tolerance of the error kinds (default: half eval.edge_threshold)")
    p.add_argument("--out", required=True, help="output folder for reach.json and reach.md")
    p.add_argument("--overwrite", action="store_true", help="replace reach.json / reach.md (default: refuse)")
    p.set_defaults(run=_run_reach)


def _run_reach(args) -> int:
    _check_output_folder(args.out, "--out")
    from jaxdc.workflows.neighbour_reach import run_reach
    _, table = run_reach(args.checkpoint, args.data, args.out, ks=args.k, sparsity=args.sparsity, split=args.split,
                         tolerance=args.tolerance, overwrite=args.overwrite)
    print(f"table: {table}")
    return 0


def _ablate_parser(sub) -> None:
    p = sub.add_parser("ablate", help="train and evaluate the ablation and sparsity variants (Tables 3-6)")
    _add_config_args(p)
    p.add_argument("--out", default="runs/ablate", help="output folder")
    _add_allow_config_change(p)
    p.set_defaults(run=_run_ablate)


def _run_ablate(args) -> int:
    _check_output_folder(args.out, "--out")
    config = _load_config(args)
    from jaxdc.workflows.ablate import run_ablation
    run_ablation(config, out=args.out, allow_config_change=args.allow_config_change)
    return 0


def _complete_parser(sub) -> None:
    p = sub.add_parser("complete", help="complete one image or a folder: 16-bit depth PNG, colour map, coloured .ply")
    p.add_argument("--rgb", required=True, help="RGB image (PNG/JPEG), or a folder of them")
    p.add_argument("--sparse", required=True, help="sparse depth, 16-bit PNG, metres x 256, 0 = none; with a folder "
                                                   "of images, a folder of <stem>.png")
    p.add_argument("--K", dest="intrinsics", required=True,
                   help="3x3 intrinsics text file (for every image), or a folder of <stem>.txt")
    p.add_argument("--checkpoint", default=None,
                   help="train workdir, checkpoints/<step> folder or .npz model file (default: the shipped furnished "
                        "model; `python -m jaxdc.pretrained rooms` prints the other's path)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace output files that exist (default: refuse)")
    p.set_defaults(run=_run_complete)


def _run_complete(args) -> int:
    _check_output_folder(args.out, "--out")  # before the network runs
    from jaxdc.workflows.complete import complete_command
    if args.checkpoint is None:
        from jaxdc.pretrained import default_checkpoint
        args.checkpoint = default_checkpoint("complete")
    return complete_command(rgb=args.rgb, sparse=args.sparse, intrinsics=args.intrinsics,
                            checkpoint=args.checkpoint, out=args.out, overwrite=args.overwrite)


def _export_parser(sub) -> None:
    p = sub.add_parser("export", help="a training checkpoint's network -> one .npz model file (for --checkpoint, --init)")
    p.add_argument("--checkpoint", required=True,
                   help="train workdir (its newest good step) or one checkpoints/<step> folder")
    p.add_argument("--out", required=True, help="model file to write, FILE.npz")
    p.add_argument("--overwrite", action="store_true", help="replace FILE if it exists (default: refuse)")
    p.add_argument("--training-command", default=None, metavar="TEXT",
                   help="the command that trained the checkpoint, recorded in the file's provenance")
    p.set_defaults(run=_run_export)


def _run_export(args) -> int:
    from jaxdc.errors import ConfigError
    _check_output_file(args.out, "--out", example="model.npz")
    if not args.out.endswith(".npz"):
        raise ConfigError(f"--out {args.out}: a model file is named FILE.npz")
    from jaxdc.train.model_file import describe, export_checkpoint
    path, provenance = export_checkpoint(args.checkpoint, args.out, overwrite=args.overwrite,
                                         command=shlex.join(["jaxdc", *args.argv]),
                                         training_command=args.training_command)
    print(f"model file written: {path} ({describe(provenance)})")
    return 0


def _bench_parser(sub) -> None:
    p = sub.add_parser("bench", help="propagation throughput and JAX vs PyTorch parity")
    p.add_argument("--parity", action="store_true", help="print the JAX vs PyTorch numerics comparison")
    p.add_argument("--height", type=_positive_int, default=120)
    p.add_argument("--width", type=_positive_int, default=160)
    p.add_argument("--config", default="nyu", help="config whose propagation is timed (default nyu)")
    p.add_argument("--out", default=None, help="also save results (JSON + Markdown) in this folder")
    p.set_defaults(run=_run_bench)


def _run_bench(args) -> int:
    from jaxdc.bench.command import bench_command
    return bench_command(parity=args.parity, height=args.height, width=args.width, out=args.out,
                         config=args.config)


def _demo_parser(sub) -> None:
    p = sub.add_parser("demo", help="end to end on synthetic data: render, poses, train, evaluate, report")
    p.add_argument("--out", default="demo", help="output folder (the report is <out>/REPORT.md)")
    p.add_argument("--smoke", action="store_true", help="tiny sizes (seconds; used by the test suite)")
    p.set_defaults(run=_run_demo)


def _run_demo(args) -> int:
    from jaxdc.workflows.demo import run_demo
    report = run_demo(args.out, smoke=args.smoke)
    print(f"report: {report}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxdc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for add in (_synth_parser, _poses_parser, _train_parser, _eval_parser, _reach_parser, _ablate_parser,
                _complete_parser, _export_parser, _bench_parser, _demo_parser):
        add(sub)
    return parser


def _exit_quietly_on_broken_pipe() -> int:
    """The reader of stdout has gone (`| head`): nothing more can be shown, and Python's own flush at exit
    must not fail again, so stdout is pointed at /dev/null. 141 = 128 + SIGPIPE, as a shell reports it."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return 141


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    args.argv = argv  # the command line as given, for the provenance a command records
    from jaxdc.errors import ConfigError, InputDataError, Interrupted, TrainingDiverged
    try:
        code = args.run(args)
        sys.stdout.flush()  # here, not at interpreter exit, so that a closed pipe is caught below
        return code
    except ConfigError as e:
        parser.exit(2, f"jaxdc {args.command}: error: {e}\n")
    except InputDataError as e:
        parser.exit(1, f"jaxdc {args.command}: bad input: {e}\n")
    except TrainingDiverged as e:
        parser.exit(1, f"jaxdc {args.command}: stopped: {e}\n")
    except Interrupted as e:
        parser.exit(e.exit_code, f"jaxdc {args.command}: interrupted by {e}\n")
    except KeyboardInterrupt:
        parser.exit(130, f"jaxdc {args.command}: interrupted (Ctrl-C)\n")
    except BrokenPipeError:
        return _exit_quietly_on_broken_pipe()


if __name__ == "__main__":
    sys.exit(main())
