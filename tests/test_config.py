import dataclasses

import pytest

from jaxdc.config import (Config, ConfigError, apply_overrides, check_supervision, config_from_dict, config_to_dict,
                          load_config, resolve_config_path)


@pytest.mark.parametrize("name", ["synthetic", "nyu", "void"])
def test_every_shipped_config_loads(name):
    config = load_config(name)
    assert isinstance(config, Config)
    assert config.name == name


@pytest.mark.parametrize("name", ["nyu", "void"])
def test_paper_configs_have_the_papers_settings(name):
    config = load_config(name)
    assert config.train.batch_size == 12
    assert config.train.learning_rate == 1e-4
    assert config.train.lr_halving_epochs == 15
    assert config.train.epochs == 60
    assert config.data.num_sparse == 500
    assert config.loss.gamma_photometric == 0.1 and config.loss.gamma_smoothness == 0.1


def test_overrides_parse_by_field_type_and_do_not_mutate():
    base = load_config("synthetic")
    config = apply_overrides(base, ["train.batch_size=2", "train.learning_rate=1", "model.attention=False",
                                    "data.adjacent_offsets=[-1,1]", "data.root=/tmp/x", "name='abc'"])
    assert config.train.batch_size == 2
    assert config.train.learning_rate == 1.0 and isinstance(config.train.learning_rate, float)
    assert config.model.attention is False
    assert config.data.adjacent_offsets == (-1, 1)
    assert config.data.root == "/tmp/x"
    assert config.name == "abc"
    assert base.train.batch_size != 2 or base == config  # the input is never mutated
    assert base.model.attention is True


@pytest.mark.parametrize("override, message", [
    ("train.bach_size=2", "unknown field 'bach_size'"),
    ("trian.batch_size=2", "unknown field 'trian'"),
    ("train.batch_size=two", "cannot parse"),
    ("train.batch_size=2.5", "expected int"),
    ("model.attention=1", "expected True or False"),
    ("train=3", "is a section"),
    ("train.batch_size", "expected section.field=value"),
])
def test_bad_overrides_are_errors(override, message):
    with pytest.raises(ConfigError, match=message):
        apply_overrides(Config(), [override])


def test_missing_config_file_is_an_error(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.py")
    bad = tmp_path / "bad.py"
    bad.write_text("x = 1\n")
    with pytest.raises(ConfigError, match="no get_config"):
        load_config(bad)


def test_dict_round_trip():
    config = load_config("nyu")
    assert config_from_dict(config_to_dict(config)) == config
    with pytest.raises(ConfigError, match="unknown fields"):
        config_from_dict({**config_to_dict(config), "extra": 1})
    assert dataclasses.is_dataclass(config_from_dict({}))


def test_config_and_every_section_are_frozen():
    config = load_config("synthetic")
    sections = [getattr(config, f.name) for f in dataclasses.fields(config) if dataclasses.is_dataclass(
        getattr(config, f.name))]
    assert len(sections) == 6
    for obj in [config, *sections]:
        name = dataclasses.fields(obj)[0].name
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, name, getattr(obj, name))


def test_shipped_configs_resolve_from_the_first_folder_that_has_them(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # from a folder without configs/, as after an install
    source, installed = tmp_path / "source", tmp_path / "installed"
    source.mkdir()
    installed.mkdir()
    (installed / "nyu.py").write_text("")
    folders = (str(source), str(installed))
    # A bare name, a name with .py and the default's relative path all find the installed copy.
    for path in ("nyu", "nyu.py", "configs/nyu.py"):
        assert resolve_config_path(path, folders) == str(installed / "nyu.py")
    (source / "nyu.py").write_text("")
    assert resolve_config_path("nyu", folders) == str(source / "nyu.py")
    with pytest.raises(ConfigError, match="void: config file not found"):
        resolve_config_path("void", folders)


@pytest.mark.parametrize("name", ["nyu", "void"])
def test_paper_configs_refuse_the_supervised_ceiling_unless_explicitly_allowed(name):
    config = load_config(name)
    assert config.loss.supervision == "self" and config.paper_recipe
    assert check_supervision(config) is None
    with pytest.raises(ConfigError, match="refused for the paper-recipe config"):
        check_supervision(load_config(name, ["loss.supervision=gt_ceiling"]))
    allowed = load_config(name, ["loss.supervision=gt_ceiling", "paper_recipe=False"])
    assert "DIAGNOSTIC" in check_supervision(allowed)


def test_synthetic_config_runs_the_ceiling_with_a_warning_and_rejects_unknown_modes():
    config = load_config("synthetic")
    assert config.loss.supervision == "self" and not config.paper_recipe
    assert check_supervision(config) is None
    assert check_supervision(load_config("synthetic", ["loss.supervision=gt_ceiling"])).startswith("WARNING")
    with pytest.raises(ConfigError, match="expected one of"):
        check_supervision(load_config("synthetic", ["loss.supervision=gt"]))


def test_jaxdc_train_refuses_the_ceiling_with_a_paper_config_exit_2(tmp_path):
    from jaxdc.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--config", "nyu", "--set", "loss.supervision=gt_ceiling",
              "--set", f"train.workdir={tmp_path / 'run'}"])
    assert exit_info.value.code == 2
    assert not (tmp_path / "run").exists()  # refused before anything was written
