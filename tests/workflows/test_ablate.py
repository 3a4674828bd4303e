import dataclasses

from jaxdc.config import load_config
from jaxdc.workflows.ablate import variant_configs


def test_variants_change_one_thing_each_with_the_same_seed_and_budget(tmp_path):
    base = load_config("synthetic")
    configs, by_sparsity = variant_configs(base, str(tmp_path))
    assert list(configs) == ["no_attention", "no_3d_perception", "no_geometry_consistency", "full",
                             "sparse_200", "sparse_800"]
    # The synthetic default variant is uniform_500: the full model doubles as the 500-point run.
    assert by_sparsity == {200: "sparse_200", 500: "full", 800: "sparse_800"}
    assert configs["no_attention"].model.attention is False
    assert configs["no_3d_perception"].model.perception_3d is False
    assert configs["no_geometry_consistency"].loss.geometry_consistency is False
    assert configs["sparse_200"].data.sparse_variant == "uniform_200"
    for name, config in configs.items():
        assert config.name == name
        assert config.train.workdir == str(tmp_path / "runs" / name)
        assert config.seed == base.seed and config.train == dataclasses.replace(base.train, workdir=config.train.workdir)
        differences = [section for section in ("data", "model", "loss", "poses", "eval")
                       if getattr(config, section) != getattr(base, section)]
        assert len(differences) == (0 if name == "full" else 1), (name, differences)


def test_nyu_sparsity_variants_set_num_sparse(tmp_path):
    configs, by_sparsity = variant_configs(load_config("nyu"), str(tmp_path))
    assert by_sparsity[500] == "full"
    assert configs["sparse_800"].data.num_sparse == 800
