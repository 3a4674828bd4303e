import subprocess
import sys

import pytest

from jaxdc.cli import build_parser, main

COMMANDS = ["synth", "poses", "train", "eval", "reach", "ablate", "complete", "export", "bench", "demo"]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert command in capsys.readouterr().out


def test_unknown_command_and_bad_arguments_exit_2(capsys):
    for argv in (["frobnicate"], ["synth"], ["synth", "--out", "x", "--frames", "zero"],
                 ["eval", "--checkpoint", "c", "--data", "d", "--sparsity", "5,x"],
                 ["eval", "--checkpoint", "c", "--data", "d", "--split", "validation"]):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2, argv
        assert "error" in capsys.readouterr().err


def test_bad_config_override_exits_2(tmp_path):
    result = subprocess.run([sys.executable, "-m", "jaxdc.cli", "train", "--set", "train.nope=1"],
                            capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 2
    assert "unknown field 'nope'" in result.stderr


def test_parser_lists_every_command():
    help_text = build_parser().format_help()
    for command in COMMANDS:
        assert command in help_text


def test_poses_takes_the_config_of_the_kind_of_data_it_is_given(tmp_path, monkeypatch, capsys):
    """Without --config, `jaxdc poses` on a VOID root uses configs/void.py (its +-10 adjacency), not the
    synthetic default (+-2); an explicit --config still wins."""
    import os

    from jaxdc.poses import stage

    seen = []
    monkeypatch.setattr(stage, "run_pose_command", lambda config, **kwargs: seen.append(config) or 0)
    root = tmp_path / "void_500"
    root.mkdir()
    (root / "train_image.txt").write_text("data/s/image/0.png\n")  # the VOID layout: lists, no variant lists
    assert main(["poses", "--data", str(root)]) == 0
    assert seen[-1].data.dataset == "void" and seen[-1].data.adjacent_offsets == (-10, 10)
    assert "void data, config configs/void.py" in capsys.readouterr().out
    assert main(["poses", "--data", str(root), "--config", "synthetic"]) == 0
    assert seen[-1].data.dataset == "synthetic" and seen[-1].data.adjacent_offsets == (-2, 2)
    os.remove(root / "train_image.txt")
    with pytest.raises(SystemExit) as exit_info:  # nothing to tell the kind by: a one-line error, exit 1
        main(["poses", "--data", str(root)])
    assert exit_info.value.code == 1 and "cannot tell the dataset kind" in capsys.readouterr().err
    assert len(seen) == 2  # the refused call never reached the pose stage


def test_eval_takes_the_validation_split():
    args = build_parser().parse_args(["eval", "--checkpoint", "c", "--data", "d", "--split", "val"])
    assert args.split == "val"
    assert build_parser().parse_args(["eval", "--checkpoint", "c", "--data", "d"]).split is None  # the config's


def test_poses_on_data_without_a_shipped_config_asks_for_one(tmp_path, capsys):
    sequence = tmp_path / "tum" / "freiburg1_desk"
    sequence.mkdir(parents=True)
    for name in ("rgb.txt", "depth.txt"):
        (sequence / name).write_text("# TUM RGB-D list\n")
    with pytest.raises(SystemExit) as exit_info:
        main(["poses", "--data", str(tmp_path / "tum")])
    assert exit_info.value.code == 2 and "tum data, and no config of that name ships" in capsys.readouterr().err
