"""Neighbour search: window mode vs scipy cKDTree on smooth scenes and vs brute force, its keys' resolution, exact
mode vs cKDTree, 2-D mode, gathering."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads
from scipy.spatial import cKDTree

from jaxdc.data.synth import render_sequence
from jaxdc.errors import InputDataError
from jaxdc.geometry import (
    backproject,
    gather_neighbours,
    topk_neighbours_2d,
    topk_neighbours_3d,
    topk_neighbours_exact,
    window_offsets,
)
from jaxdc.geometry.neighbours import slot_bits
from jaxdc.model.config import ModelConfig

_window = jax.jit(topk_neighbours_3d, static_argnames=("k", "radius", "dilation", "fixed"))
_exact = jax.jit(topk_neighbours_exact, static_argnames=("k",))
_backproject = jax.jit(backproject)
_gather = jax.jit(gather_neighbours)


def _kd_match(points: np.ndarray, index: np.ndarray, valid: np.ndarray, k: int, margin: int) -> float:
    """Fraction of pixels (margin px from the borders) whose k window neighbours are a true k-NN set.

    Reference: exact k-NN of the whole cloud with scipy cKDTree (float64). Grids have exact distance ties,
    so a pixel matches when all k found neighbours are valid and none is farther than the KD-tree's k-th
    nearest (up to float32 rounding): then the found set is one of the correct k-NN sets.
    """
    h, w, _ = points.shape
    flat = points.reshape(-1, 3).astype(np.float64)
    kth = cKDTree(flat).query(flat, k + 1)[0][:, -1]  # k + 1: the query point itself comes first
    found = np.linalg.norm(flat[index.reshape(-1, k)] - flat[:, None], axis=-1)
    ok = (found <= kth[:, None] * (1 + 1e-5) + 1e-7).all(-1) & valid.reshape(-1, k).all(-1)
    return float(ok.reshape(h, w)[margin:h - margin, margin:w - margin].mean())


def _plane_depth(K: np.ndarray, h: int, w: int, normal, offset: float) -> np.ndarray:
    """Depth (H, W) of the plane n . X = offset seen through K: Z = offset / (n . K^-1 [u, v, 1])."""
    v, u = np.mgrid[0:h, 0:w]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((h, w))], axis=-1)
    return (offset / (rays @ np.asarray(normal, np.float64))).astype(np.float32)


def _window_match(depth: np.ndarray, K: np.ndarray, k: int, radius: int) -> float:
    depth = jnp.asarray(depth[None, ..., None])
    points = _backproject(depth, jnp.asarray(K[None], jnp.float32))
    nb = _window(points, depth > 0, k=k, radius=radius)
    return _kd_match(np.asarray(points[0]), np.asarray(nb.index[0]), np.asarray(nb.valid[0]), k, radius)


@pytest.mark.parametrize("normal", [(0, 0, 1), (0, 0.6, 0.8), (0.5, 0, 0.866), (0.4, -0.4, 0.825)])
def test_window_equals_kdtree_on_planes(normal):
    # Planes tilted up to ~45 degrees (fronto-parallel, about x, about y, both): the default window suffices.
    cfg = ModelConfig()
    K = np.array([[40.0, 0, 23.5], [0, 40.0, 17.5], [0, 0, 1]])
    depth = _plane_depth(K, 36, 48, normal, 2.0)
    assert depth.min() > 0
    assert _window_match(depth, K, cfg.num_neighbours, cfg.window_radius) >= 0.99


@pytest.mark.parametrize("seed", [0, 1])
def test_window_equals_kdtree_on_rendered_boxes(seed):
    # Room + boxes from the synthetic renderer. Box tops and the floor are seen at grazing angles, where the
    # 3-D nearest points of a pixel lie up to ~4 columns away: at 48x64 radius 3 reaches 97.7-100 % depending
    # on the scene, radius 4 >= 99 % (benchmarks/bench_neighbours.py measures this at full size).
    seq = render_sequence(seed=seed, frames=1, height=48, width=64)
    assert _window_match(seq.depth[0], seq.K, 8, 4) >= 0.99
    if seed == 1:
        assert _window_match(seq.depth[0], seq.K, 8, 2) < 0.97  # the check does discriminate


def test_window_invariants_with_holes_and_dilation():
    rng = np.random.default_rng(0)
    n, h, w, k = 2, 10, 12, 6
    points = rng.normal(size=(n, h, w, 3)).astype(np.float32)
    valid = rng.uniform(size=(n, h, w, 1)) > 0.3
    for dilation in (1, 2):
        nb = _window(jnp.asarray(points), jnp.asarray(valid), k=k, radius=2, dilation=dilation)
        index, found = np.asarray(nb.index), np.asarray(nb.valid)
        query = np.arange(h * w).reshape(1, h, w, 1)
        flat_valid = valid.reshape(n, -1)
        assert (index[found] != np.broadcast_to(query, index.shape)[found]).all()  # self excluded
        assert np.take_along_axis(flat_valid, index.reshape(n, -1), 1).reshape(index.shape)[found].all()
        assert not found[~valid[..., 0]].any()  # invalid query pixels get no neighbours
        dv = index // w - np.arange(h)[None, :, None, None]
        du = index % w - np.arange(w)[None, None, :, None]
        assert (np.abs(dv[found]) <= 2 * dilation).all() and (np.abs(du[found]) <= 2 * dilation).all()
        assert (dv[found] % dilation == 0).all() and (du[found] % dilation == 0).all()
        # distances are the true 3-D distances to the gathered points, sorted; placeholders are 0 / self
        gathered = np.asarray(_gather(jnp.asarray(points), nb.index))
        np.testing.assert_allclose(nb.distance, np.linalg.norm(gathered - points[..., None, :], axis=-1) * found,
                                   rtol=1e-5, atol=1e-6)
        assert (np.diff(np.where(found, nb.distance, 1e9), axis=-1)[found[..., 1:]] >= 0).all()
        np.testing.assert_array_equal(index[~found], np.broadcast_to(query, index.shape)[~found])


def test_window_distance_gradients():
    with jax.enable_x64(True):
        points = jnp.asarray(np.random.default_rng(1).normal(size=(1, 5, 6, 3)))
        valid = jnp.ones((1, 5, 6, 1), bool)
        # Random points have no near-ties, so the selection is locally constant and distances are smooth.
        check_grads(jax.jit(lambda p: topk_neighbours_3d(p, valid, 4, 2).distance), (points,), order=1, eps=1e-6)


def test_exact_equals_kdtree_as_sets():
    rng = np.random.default_rng(2)
    n, count, k = 2, 300, 7
    points = rng.uniform(0, 2, (n, count, 3)).astype(np.float32)
    valid = rng.uniform(size=(n, count)) > 0.2
    nb = _exact(jnp.asarray(points), jnp.asarray(valid), k=k)
    for b in range(n):
        keep = np.flatnonzero(valid[b])
        distance, local = cKDTree(points[b, keep].astype(np.float64)).query(points[b, keep].astype(np.float64), k + 1)
        expected = keep[local[:, 1:]]
        got = np.asarray(nb.index[b])[keep]
        assert all(set(g) == set(e) for g, e in zip(got, expected))
        np.testing.assert_allclose(nb.distance[b][keep], distance[:, 1:], rtol=1e-5)
        assert np.asarray(nb.valid[b])[keep].all() and not np.asarray(nb.valid[b])[~valid[b]].any()


def test_exact_fills_only_available_slots():
    points = jnp.asarray([[[0.0, 0, 0], [1, 0, 0], [3, 0, 0], [9, 9, 9]]])
    nb = _exact(points, jnp.asarray([[1.0, 1, 1, 0]]), k=3)
    np.testing.assert_array_equal(nb.index[0, 0], [1, 2, 0])  # two valid others; the third slot is a placeholder
    np.testing.assert_array_equal(nb.valid[0, 0], [True, True, False])
    np.testing.assert_allclose(nb.distance[0, 0], [1, 3, 0])


def test_2d_mode_is_k_nearest_in_image():
    h, w, k, radius = 7, 9, 12, 3
    nb = topk_neighbours_2d(h, w, k, radius)
    assert nb.index.shape == (1, h, w, k)
    index, distance = np.asarray(nb.index), np.asarray(nb.distance)  # numpy: no device op per lookup below
    offsets = window_offsets(radius)
    for v, u in [(3, 4), (0, 0), (6, 8), (0, 4)]:
        inside = [(v + dv, u + du) for dv, du in offsets if 0 <= v + dv < h and 0 <= u + du < w]
        brute = np.sort([np.hypot(a - v, b - u) for a, b in inside])[:k]
        np.testing.assert_allclose(distance[0, v, u], brute, rtol=1e-6)
        got = [divmod(int(i), w) for i in index[0, v, u]]
        np.testing.assert_allclose([np.hypot(a - v, b - u) for a, b in got], brute, rtol=1e-6)
        assert len(set(got)) == k and (v, u) not in got
    ring = {divmod(int(i), w) for i in np.asarray(topk_neighbours_2d(h, w, 8, 1).index)[0, 3, 4]}
    assert ring == {(3 + a, 4 + b) for a in (-1, 0, 1) for b in (-1, 0, 1)} - {(3, 4)}
    traced = jax.jit(lambda: topk_neighbours_2d(h, w, k, radius).index)()  # usable inside jit
    np.testing.assert_array_equal(traced, nb.index)


@pytest.mark.parametrize("jit", [False, True])
def test_fixed_slots_are_the_image_ring_and_the_rest_the_3d_nearest_others(jit):
    # Two fronto-parallel planes, near (1 m) left of column 4 and far (3 m) from it on; pixel (3, 3) is on the near
    # side, so its 3-D nearest are all near-plane pixels, and with the 4-ring fixed it also sees (3, 4) across.
    h, w, k, radius = 7, 8, 6, 2
    depth = np.where(np.arange(w) < 4, 1.0, 3.0).astype(np.float32) * np.ones((h, 1), np.float32)
    K = jnp.asarray([[[8.0, 0, w / 2], [0, 8.0, h / 2], [0, 0, 1]]])
    d = jnp.asarray(depth[None, ..., None])
    points = _backproject(d, K)
    search = (lambda *a, **kw: _window(*a, **kw)) if jit else topk_neighbours_3d
    plain = search(points, d > 0, k=k, radius=radius)
    mixed = search(points, d > 0, k=k, radius=radius, fixed=4)
    at = lambda nb: [divmod(int(i), w) for i in np.asarray(nb.index)[0, 3, 3]]  # noqa: E731
    assert set(at(mixed)[:4]) == {(2, 3), (4, 3), (3, 2), (3, 4)}  # the 4-ring, whatever its 3-D distance
    assert all(u < 4 for _, u in at(plain)) and (3, 4) in at(mixed)
    # The other slots: the k - 4 3-D nearest of the candidates outside the ring, each slot group sorted by distance.
    others = [(3 + dv, 3 + du) for dv, du in window_offsets(radius)[4:]]
    flat = np.asarray(points)[0]
    dist = sorted(np.linalg.norm(flat[a, b] - flat[3, 3]) for a, b in others)[:k - 4]
    np.testing.assert_allclose(np.asarray(mixed.distance)[0, 3, 3, 4:], dist, rtol=1e-5)
    assert np.all(np.diff(np.asarray(mixed.distance)[0, 3, 3, :4]) >= 0)
    # fixed = 0 is the plain search, bit for bit; fixed = k picks the k image-nearest candidates.
    np.testing.assert_array_equal(search(points, d > 0, k=k, radius=radius, fixed=0).index, plain.index)
    all_fixed = search(points, d > 0, k=k, radius=radius, fixed=k)
    assert set(np.asarray(all_fixed.index)[0, 3, 3].tolist()) == set(
        np.asarray(topk_neighbours_2d(h, w, k, radius).index)[0, 3, 3].tolist())
    with pytest.raises(InputDataError, match="fixed = 7"):
        topk_neighbours_3d(points, d > 0, k=k, radius=radius, fixed=7)


def test_gather_values_and_gradients():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(2, 4, 5, 3)).astype(np.float32)
    index = rng.integers(0, 20, (2, 4, 5, 6)).astype(np.int32)
    out = np.asarray(_gather(jnp.asarray(x), jnp.asarray(index)))
    np.testing.assert_array_equal(out, x.reshape(2, 20, 3)[np.arange(2)[:, None, None, None], index])
    weights = rng.normal(size=out.shape).astype(np.float32)
    grad = jax.jit(jax.grad(lambda a: jnp.sum(gather_neighbours(a, jnp.asarray(index)) * weights)))(jnp.asarray(x))
    expected = np.zeros((2, 20, 3), np.float32)
    for b in range(2):
        np.add.at(expected[b], index[b].ravel(), weights[b].reshape(-1, 3))
    np.testing.assert_allclose(grad, expected.reshape(x.shape), rtol=1e-5, atol=1e-6)
    shared = np.asarray(_gather(jnp.asarray(x), jnp.asarray(index[:1])))  # batch-1 index broadcasts
    np.testing.assert_array_equal(shared[1], x[1].reshape(20, 3)[index[0]])


def test_bad_arguments_raise():
    with pytest.raises(InputDataError):
        topk_neighbours_3d(jnp.zeros((1, 4, 4, 3)), jnp.ones((1, 4, 4, 1)), k=9, radius=1)  # only 8 candidates
    with pytest.raises(InputDataError):
        topk_neighbours_3d(jnp.zeros((1, 4, 4, 3)), jnp.ones((1, 4, 4)), k=2, radius=1)
    with pytest.raises(InputDataError):
        gather_neighbours(jnp.zeros((1, 4, 4, 3)), jnp.zeros((1, 4, 5, 2), jnp.int32))
    with pytest.raises(InputDataError):
        window_offsets(0)


def test_neighbours_compile_once(assert_compiles_once):
    rng = np.random.default_rng(4)
    args = [(jnp.asarray(rng.normal(size=(1, 6, 7, 3)), jnp.float32), jnp.asarray(rng.uniform(size=(1, 6, 7, 1)) > 0.2))
            for _ in range(2)]
    assert_compiles_once(lambda p, v: topk_neighbours_3d(p, v, 5, 2), *args)
    assert_compiles_once(lambda p, v: topk_neighbours_exact(p.reshape(1, -1, 3), v.reshape(1, -1), 5), *args)
    assert_compiles_once(lambda p, v: gather_neighbours(p, topk_neighbours_2d(6, 7, 5, 2).index), *args)


def _brute_window(points: np.ndarray, valid: np.ndarray, k: int, radius: int, dilation: int) -> tuple:
    """Numpy reference of the window search: (index sets (N, H, W, k) with -1 for unfilled slots, near_tie bool
    (N, H, W)): the k smallest float32 squared distances per pixel, near_tie where the k-th and (k+1)-th differ
    by less than 2^-15 relative (there either candidate is a correct answer under the keys' resolution)."""
    n, h, w, _ = points.shape
    offsets = window_offsets(radius, dilation)
    index = np.full((n, h, w, k), -1)
    near_tie = np.zeros((n, h, w), bool)
    for b, v, u in np.ndindex(n, h, w):
        if not valid[b, v, u]:
            continue
        found = []
        for dv, du in offsets:
            a, c = v + dv, u + du
            if 0 <= a < h and 0 <= c < w and valid[b, a, c]:
                diff = (points[b, a, c] - points[b, v, u]).astype(np.float32)
                found.append((np.float32(diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]), a * w + c))
        found.sort(key=lambda item: item[0])
        index[b, v, u, :min(k, len(found))] = [i for _, i in found[:k]]
        if len(found) > k:
            near_tie[b, v, u] = found[k][0] - found[k - 1][0] < 2.0**-15 * found[k - 1][0]
    return np.sort(index, axis=-1), near_tie


@pytest.mark.parametrize("k, radius, dilation", [(1, 1, 1), (8, 1, 1), (3, 2, 1), (12, 2, 2), (8, 4, 1)])
def test_window_equals_brute_force(k, radius, dilation):
    # Every k (one slot, all candidates, a chunk of 16 for 24 candidates), with holes and dilation.
    rng = np.random.default_rng(k + radius)
    points = rng.normal(size=(2, 9, 11, 3)).astype(np.float32)
    valid = rng.uniform(size=(2, 9, 11)) > 0.2
    nb = _window(jnp.asarray(points), jnp.asarray(valid[..., None]), k=k, radius=radius, dilation=dilation)
    got = np.sort(np.where(nb.valid, nb.index, -1), axis=-1)
    expected, near_tie = _brute_window(points, valid, k, radius, dilation)
    assert near_tie.mean() < 0.01
    np.testing.assert_array_equal(got[~near_tie], expected[~near_tie])
    distance, found = np.asarray(nb.distance), np.asarray(nb.valid)
    both = found[..., 1:] & found[..., :-1]  # sorted, up to the keys' resolution
    assert (np.diff(distance, axis=-1)[both] >= -2.0**-15 * distance[..., 1:][both]).all()


def test_keys_order_by_distance_beyond_their_resolution_and_by_slot_within():
    # k = 1 at the centre of a 3x3 grid, every point on the z axis, the query at the origin: pixel (0, 1) (slot 0,
    # the first image-nearest candidate) at z_first, pixel (1, 2) (a later slot) at z_other, the rest farther.
    bits = slot_bits(8)

    def cell(z: float) -> int:  # the part of the squared distance that the keys keep
        return int(np.array(np.float32(z) * np.float32(z)).view(np.int32)) >> bits

    def chosen(z_first: float, z_other: float) -> tuple[int, int]:
        points = np.zeros((1, 3, 3, 3), np.float32)
        points[0, :, :, 2] = 2.0
        points[0, 1, 1, 2], points[0, 0, 1, 2], points[0, 1, 2, 2] = 0.0, z_first, z_other
        nb = topk_neighbours_3d(jnp.asarray(points), jnp.ones((1, 3, 3, 1), bool), k=1, radius=1)
        return divmod(int(nb.index[0, 1, 1, 0]), 3)

    assert tuple(window_offsets(1)[0]) == (-1, 0)  # slot 0 is pixel (0, 1) seen from (1, 1)
    ulp = float(np.spacing(np.float32(1.25)))
    z, within, beyond = 1.25 + 2 * ulp, 1.25 + ulp, 1.25 - ulp  # float32 neighbours of 1.25
    assert cell(within) == cell(z) and cell(beyond) < cell(z)  # the setup: within and beyond the resolution
    assert chosen(z, 1.2) == (1, 2) and chosen(z, beyond) == (1, 2)  # nearer: chosen, even by 3 float32 steps
    assert chosen(within, z) == (0, 1)  # control: slot 0 nearer and first
    assert chosen(z, within) == (0, 1)  # nearer within the resolution: a tie, resolved towards slot 0
