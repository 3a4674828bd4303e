"""Telling a dataset root's kind from its files, and naming what is missing when it cannot be told."""

from __future__ import annotations

import os

import pytest

from jaxdc.data import readers
from jaxdc.data.synth import render_dataset
from jaxdc.errors import InputDataError


@pytest.fixture(scope="module")
def synthetic_root(tmp_path_factory):
    return render_dataset(tmp_path_factory.mktemp("synth"), scenes=2, frames=3, height=24, width=32, seed=0,
                          test_scenes=1)


def test_each_layout_is_recognised(synthetic_root, tmp_path, write_void_release, write_nyu):
    assert readers.detect_dataset(synthetic_root) == "synthetic"
    void_root, _ = write_void_release(tmp_path / "void")  # the release's layout: no sparse-variant lists
    assert readers.detect_dataset(void_root) == "void"
    write_nyu(tmp_path / "nyu", split="val")
    assert readers.detect_dataset(tmp_path / "nyu") == "nyu"
    sequence = tmp_path / "tum" / "train" / "rgbd_dataset_freiburg1_desk"  # TUM RGB-D: lists per sequence
    sequence.mkdir(parents=True)
    (sequence / "rgb.txt").write_text("# colour\n")
    with pytest.raises(InputDataError, match="cannot tell"):  # rgb.txt alone is not a TUM sequence
        readers.detect_dataset(tmp_path / "tum")
    (sequence / "depth.txt").write_text("# depth\n")
    for root in (tmp_path / "tum", sequence.parent, sequence):  # a root of splits, of sequences, or one sequence
        assert readers.detect_dataset(root) == "tum", root


def test_a_root_of_no_known_kind_is_named_with_what_each_kind_needs(tmp_path):
    (tmp_path / "data").mkdir()
    with pytest.raises(InputDataError, match=f"{tmp_path}: cannot tell the dataset kind: no train_image.txt"):
        readers.detect_dataset(tmp_path)
    with pytest.raises(InputDataError, match="dataset root not found"):
        readers.detect_dataset(tmp_path / "missing")


def test_sparse_variants_are_listed_and_a_missing_one_is_named(synthetic_root, tmp_path, write_void_release):
    variants = readers.sparse_variants(synthetic_root, "test")
    assert {"uniform_500", "features_150", "features_1500"} <= set(variants) and variants == sorted(variants)
    readers.check_sparse_variant(synthetic_root, "test", "features_150")  # present: no error
    with pytest.raises(InputDataError, match=r"test_sparse_depth_features_40.txt: no list of sparse variant "
                                             r"'features_40'; this root has the variants features_150, "):
        readers.check_sparse_variant(synthetic_root, "test", "features_40")
    void_root, _ = write_void_release(tmp_path)
    assert readers.sparse_variants(void_root, "train") == []
    with pytest.raises(InputDataError, match="no variant lists, only the plain"):
        readers.check_sparse_variant(void_root, "train", "uniform_500")
    assert os.path.isfile(os.path.join(void_root, "train_sparse_depth.txt"))
