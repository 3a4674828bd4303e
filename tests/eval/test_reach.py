import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from jaxdc.cli import main
from jaxdc.data.synth import render_dataset
from jaxdc.eval.reach import INPUT_LABEL, TRAINED_STEP_LABEL, best_label, best_step_depth, greedy_label, \
    greedy_steps_depth, neighbour_sets, row_labels, trained_label
from jaxdc.model.config import ModelConfig
from jaxdc.model.propagation import Propagation
from jaxdc.pretrained import shipped_model_path


def _row(values):
    """(1, 1, W, 1) float32 depth map of one row."""
    return jnp.asarray(values, jnp.float32).reshape(1, 1, -1, 1)


@pytest.mark.parametrize("jit", [False, True])
def test_best_step_is_the_true_depth_clipped_to_the_slot_depths(jit):
    # A blurred step edge: depth 1 | 1.5 | 2, true depth 1 | 1 | 2. The middle pixel's true depth 1 is reachable
    # with a neighbour on the near side, not with the far one alone (best 1.5), nor with no neighbour (its own 1.5).
    best = jax.jit(best_step_depth) if jit else best_step_depth
    depth, gt = _row([1.0, 1.5, 2.0]), _row([1.0, 1.0, 2.0])
    index = jnp.asarray([[[[1, 2], [0, 2], [1, 0]]]], jnp.int32)  # (1, 1, 3, 2): pixel 1 sees pixels 0 and 2
    both = jnp.ones((1, 1, 3, 2), bool)
    np.testing.assert_allclose(best(depth, gt, index, both)[0, 0, :, 0], [1.0, 1.0, 2.0], rtol=0, atol=0)
    far_only = both.at[0, 0, 1, 0].set(False)  # pixel 1 keeps only pixel 2
    np.testing.assert_allclose(best(depth, gt, index, far_only)[0, 0, 1, 0], 1.5, rtol=0, atol=0)
    # Control: without neighbours a step can only keep its own depth, so the bound is the input's error.
    none = jnp.zeros_like(both)
    np.testing.assert_allclose(best(depth, gt, index, none), depth, rtol=0, atol=0)


@pytest.mark.parametrize("jit", [False, True])
def test_greedy_steps_reach_what_one_step_cannot(jit):
    # A chain: pixel 1 sees pixel 0, pixel 2 sees pixel 1 only. Depth 1 | 1.5 | 2, true depth 1 | 1 | 1: one step
    # brings pixel 1 to 1 but pixel 2 only to 1.5 (its range is [1.5, 2]); the second step brings it to 1.
    depth, gt = _row([1.0, 1.5, 2.0]), _row([1.0, 1.0, 1.0])
    chain = (jnp.asarray([[[[0], [0], [1]]]], jnp.int32), jnp.ones((1, 1, 3, 1), bool))
    greedy = jax.jit(greedy_steps_depth, static_argnums=(2, 3)) if jit else greedy_steps_depth
    choose = lambda d: chain  # noqa: E731
    np.testing.assert_allclose(greedy(depth, gt, 1, choose)[0, 0, :, 0], [1.0, 1.0, 1.5], rtol=0, atol=0)
    np.testing.assert_allclose(greedy(depth, gt, 2, choose)[0, 0, :, 0], [1.0, 1.0, 1.0], rtol=0, atol=0)
    # One greedy step is the best step; a pixel without ground truth keeps its depth.
    np.testing.assert_allclose(greedy(depth, gt, 1, choose), best_step_depth(depth, gt, *chain), rtol=0, atol=0)
    holes = gt.at[0, 0, 2, 0].set(0.0)
    assert float(greedy(depth, holes, 2, choose)[0, 0, 2, 0]) == 2.0
    # The re-inserted sparse value wins over the step, at every step (here pixel 1 measured at 1.2).
    insert = lambda d: d.at[0, 0, 1, 0].set(1.2)  # noqa: E731
    np.testing.assert_allclose(greedy_steps_depth(depth, gt, 2, choose, insert)[0, 0, :, 0], [1.0, 1.2, 1.2],
                               rtol=0, atol=1e-7)


def test_greedy_steps_re_choose_the_3d_sets_and_never_get_worse():
    depth, gt, K = _scene(seed=2)
    error = {}
    for steps in (1, 2, 3):
        choose = lambda d: neighbour_sets(d, K, (6,), 2)["3-D k=6"]  # noqa: E731
        error[steps] = np.abs(np.asarray(greedy_steps_depth(depth, gt, steps, choose)) - np.asarray(gt))
    assert np.all(error[2] <= error[1] + 1e-6) and np.all(error[3] <= error[2] + 1e-6)
    # Control: the later steps do repair more somewhere, so "never worse" is not "the same".
    assert np.sum(error[3]) < np.sum(error[1]) - 1e-2
    # And re-choosing matters: the sets chosen once on the input give another result.
    first = neighbour_sets(depth, K, (6,), 2)["3-D k=6"]
    fixed = np.abs(np.asarray(greedy_steps_depth(depth, gt, 3, lambda d: first)) - np.asarray(gt))
    assert not np.allclose(fixed, error[3])


def _scene(seed=0, height=12, width=16):
    """Random depth (a two-level step plus noise), its 'true' sharp version and a pinhole K."""
    rng = np.random.default_rng(seed)
    gt = np.where(np.arange(width) < width // 2, 1.0, 3.0).reshape(1, 1, width, 1) * np.ones((1, height, 1, 1))
    depth = gt + rng.normal(0, 0.3, gt.shape)
    K = np.array([[[20.0, 0, width / 2], [0, 20.0, height / 2], [0, 0, 1]]])
    return (jnp.asarray(a, jnp.float32) for a in (np.clip(depth, 0.5, None), gt, K))


def test_a_larger_neighbour_set_never_has_a_worse_bound():
    depth, gt, K = _scene()
    sets = neighbour_sets(depth, K, (4, 8), radius=2)
    assert list(sets) == ["3-D k=4", "3-D k=8", "2-D k=4", "2-D k=8", "window"]
    error = {label: np.abs(np.asarray(best_step_depth(depth, gt, *nbrs)) - np.asarray(gt))
             for label, nbrs in sets.items()}
    for small, large in (("3-D k=4", "3-D k=8"), ("2-D k=4", "2-D k=8"), ("3-D k=8", "window"),
                         ("2-D k=8", "window")):
        assert np.all(error[large] <= error[small] + 1e-6), (small, large)
    # Control: the comparison can fail: the whole window reaches strictly closer than 4 neighbours somewhere.
    assert np.any(error["window"] < error["3-D k=4"] - 1e-3)


def test_fixed_slots_reach_across_a_misplaced_edge_where_the_3d_set_cannot():
    # Two planes, 1 m left of column 8 and 3 m from it; D0 has the edge one column too far right, so column 8 sits
    # on the near plane: its 3-D nearest are all near-plane pixels, its 4-ring reaches the far plane at column 9.
    width, height = 16, 6
    gt = jnp.asarray(np.where(np.arange(width) < 8, 1.0, 3.0).reshape(1, 1, width, 1) * np.ones((1, height, 1, 1)),
                     jnp.float32)
    depth = gt.at[:, :, 8].set(1.0)
    K = jnp.asarray([[[20.0, 0, width / 2], [0, 20.0, height / 2], [0, 0, 1]]], jnp.float32)
    sets = neighbour_sets(depth, K, (6,), radius=2, fixed=4)
    assert list(sets) == ["3-D k=6", "3-D k=6, 4 fixed", "2-D k=6", "window"]
    best = {label: np.asarray(best_step_depth(depth, gt, *nbrs))[0, :, 8, 0] for label, nbrs in sets.items()}
    np.testing.assert_allclose(best["3-D k=6"], 1.0)  # stuck on the wrong plane
    np.testing.assert_allclose(best["3-D k=6, 4 fixed"], 3.0)  # repaired in one step
    assert list(neighbour_sets(depth, K, (6,), radius=2)) == ["3-D k=6", "2-D k=6", "window"]


def test_no_propagation_step_beats_the_bound_of_its_own_neighbour_set():
    """The bound holds for what a step really computes (any attention: here a random untrained one)."""
    depth, gt, K = _scene(seed=1)
    config = ModelConfig(guidance_channels=4, mlp_hidden=8, mlp_layers=2, num_neighbours=6, window_radius=2)
    propagation = Propagation(config, rngs=nnx.Rngs(0))
    x = jax.random.normal(jax.random.key(0), depth.shape[:3] + (4,))
    _, stepped = jax.jit(lambda *inputs: propagation.step(*inputs))(x, depth, jnp.zeros_like(depth), K)
    step_error = np.abs(np.asarray(stepped) - np.asarray(gt))
    own = jax.jit(neighbour_sets, static_argnums=(2, 3))(depth, K, (6,), 2)["3-D k=6"]
    assert np.all(step_error >= np.abs(np.asarray(best_step_depth(depth, gt, *own)) - np.asarray(gt)) - 1e-5)
    # Control: the bound of a smaller set (self only: the input itself) is not one for the step, which moves
    # pixels towards the true depth somewhere; so the assertion above is not true of any depth map.
    assert np.any(step_error < np.abs(np.asarray(depth) - np.asarray(gt)) - 1e-3)


def test_reach_command_scores_the_shipped_model_and_never_overwrites(tmp_path, capsys):
    root = render_dataset(tmp_path / "data", scenes=2, frames=2, height=40, width=48, seed=3, test_scenes=1,
                          style="furnished")
    out = tmp_path / "reach"
    argv = ["reach", "--checkpoint", shipped_model_path("furnished"), "--data", str(root), "--out", str(out)]
    assert main(argv) == 0
    record = json.loads((out / "reach.json").read_text())
    assert record["checkpoint"] == "jaxdc/pretrained/furnished.npz" and record["ks"] == [8, 16]
    rows = {row["depth"]: row["metrics"] for row in record["rows"]}
    assert list(rows) == row_labels((8, 16), 3) and record["num_images"] == 2 and record["steps"] == 3
    # The shipped model propagates over the 3-D k=8 set, so its trained step cannot beat that set's bound.
    for metric in ("mae", "rmse"):
        assert rows[TRAINED_STEP_LABEL][metric] >= rows[best_label("3-D k=8")][metric] - 1e-6
        assert rows[best_label("window")][metric] <= min(rows[best_label(s)][metric]
                                                         for s in ("3-D k=8", "3-D k=16", "2-D k=8"))
        assert rows[best_label("window")][metric] < rows[INPUT_LABEL][metric]
        # Three greedy steps over a set repair at least what its one best step does.
        for name in ("3-D k=8", "2-D k=8", "window"):
            assert rows[greedy_label(name, 3)][metric] <= rows[best_label(name)][metric] + 1e-6
    assert "| best step 1, window |" in (out / "reach.md").read_text()
    # The kinds of the input's error: judged on the input, over the same images, every band pixel in one kind.
    kinds = record["error_kinds"]
    assert kinds["labels"] == [INPUT_LABEL, trained_label(3)] + [greedy_label(s, 3) for s in ("3-D k=8", "2-D k=8",
                                                                                              "window")]
    assert kinds["tolerance"] == 0.05 and kinds["window_radius"] == 3
    for region in ("edge band", "rest"):
        rows_of = [row for row in kinds["rows"] if row["region"] == region]
        assert sum(row["pixels"] for row in rows_of[:-1]) == rows_of[-1]["pixels"] > 0
        np.testing.assert_allclose(sum(row["error_share"] or 0 for row in rows_of[:-1]), 1.0, rtol=1e-9)
        for row in rows_of:  # a greedy step is never worse per pixel, so never worse over any set of pixels
            if row["pixels"]:
                assert row["rmse"][greedy_label("window", 3)] <= row["rmse"][INPUT_LABEL] + 1e-6
    assert "| edge band | other surface |" in (out / "reach.md").read_text()
    # A second run refuses to replace the files (exit 1, naming one), and replaces them with --overwrite.
    with pytest.raises(SystemExit) as refused:
        main(argv)
    assert refused.value.code == 1 and "reach.json: exists already" in capsys.readouterr().err
    assert main(argv + ["--overwrite", "--k", "4"]) == 0
    record = json.loads((out / "reach.json").read_text())
    assert record["ks"] == [8, 4] and record["own_set"] == "3-D k=8"  # the network's own set stays a row
    with pytest.raises(SystemExit) as bad_tolerance:
        main(argv + ["--overwrite", "--tolerance", "1.5"])
    assert bad_tolerance.value.code == 2 and "--tolerance 1.5" in capsys.readouterr().err
    # More neighbours than the window has candidates (48 at r = 3): exit 2, saying the limit.
    with pytest.raises(SystemExit) as too_many:
        main(argv + ["--overwrite", "--k", "49"])
    assert too_many.value.code == 2 and "each must be 1 .. 48" in capsys.readouterr().err
