import subprocess
import sys

import pytest

from jaxdc.cli import build_parser, main

COMMANDS = ["synth", "poses", "train", "eval", "ablate", "complete", "bench", "demo"]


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


def test_eval_takes_the_validation_split():
    args = build_parser().parse_args(["eval", "--checkpoint", "c", "--data", "d", "--split", "val"])
    assert args.split == "val"
    assert build_parser().parse_args(["eval", "--checkpoint", "c", "--data", "d"]).split is None  # the config's
