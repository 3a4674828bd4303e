"""The whole network under jit via nnx.split/merge (the train step's pattern): shapes, gradients, one compile."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from jaxdc.errors import InputDataError
from jaxdc.model import DepthCompletionNet, ModelConfig, scaffold_depth
from jaxdc.model.encoder_decoder import BasicBlock, EncoderDecoder

# 24 x 40 is not a multiple of 16: the encoder-decoder's padding path is exercised too.
N, H, W, T = 2, 24, 40, 2
CONFIG = ModelConfig(encoder_depth=10, base_width=8, guidance_channels=8, mlp_hidden=8, propagation_steps=T,
                     scaffold=True)


def _batch(seed: int):
    rng = np.random.default_rng(seed)
    rgb = rng.uniform(size=(N, H, W, 3)).astype(np.float32)
    gt = rng.uniform(1.0, 4.0, size=(N, H, W, 1)).astype(np.float32)
    sparse = np.where(rng.random((N, H, W, 1)) < 0.06, gt, 0.0).astype(np.float32)
    K = np.tile(np.array([[30.0, 0, 19.5], [0, 30.0, 11.5], [0, 0, 1]], np.float32), (N, 1, 1))
    return {"rgb": rgb, "sparse": sparse, "K": K, "gt": gt}


@pytest.fixture(scope="module")
def run():
    """A jitted (params, batch) -> (loss, outputs, grads), built like the train step; counts its traces."""
    model = DepthCompletionNet(CONFIG, rngs=nnx.Rngs(0))
    graphdef, params = nnx.split(model)
    traces = []

    @jax.jit
    def step(params, batch):
        traces.append(1)

        def loss_fn(params):
            out = nnx.merge(graphdef, params)(batch["rgb"], batch["sparse"], batch["K"])
            loss = jnp.mean((out["depths"] - batch["gt"]) ** 2) + jnp.mean((out["d0"] - batch["gt"]) ** 2)
            return loss, out

        (loss, out), grads = jax.value_and_grad(loss_fn, has_aux=True)(params)
        return loss, out, grads

    results = [step(params, _batch(seed)) for seed in (0, 1)]
    return {"results": results, "traces": traces, "params": params}


def test_shapes_and_dtypes(run):
    loss, out, _ = run["results"][0]
    assert out["d0"].shape == (N, H, W, 1) and out["d0"].dtype == jnp.float32
    assert out["depths"].shape == (T, N, H, W, 1) and out["depths"].dtype == jnp.float32
    assert out["guidance"].shape == (N, H, W, CONFIG.guidance_channels)
    assert np.isfinite(float(loss)) and all(np.isfinite(np.asarray(v)).all() for v in out.values())
    assert float(out["d0"].min()) > 0 and float(out["depths"].min()) > 0


def test_initial_depth_starts_at_the_scaffold(run):
    # The D0 head is zero-initialised, so before training D0 equals its reference (here the scaffold).
    _, out, _ = run["results"][0]
    np.testing.assert_allclose(np.asarray(out["d0"]), np.asarray(scaffold_depth(jnp.asarray(_batch(0)["sparse"]))),
                               rtol=2e-4)  # jit vs eager float32 rounding


def test_gradients_reach_every_parameter(run):
    _, _, grads = run["results"][0]
    flat = nnx.to_flat_state(nnx.state(grads, nnx.Param))
    assert len(flat) > 50
    dead = [path for path, leaf in flat if not np.any(np.asarray(leaf[...]) != 0)]
    assert not dead, f"parameters without gradient: {dead}"


def test_jitted_forward_compiles_once(run):
    assert len(run["traces"]) == 1  # two calls with new values, same shapes


@pytest.mark.parametrize("shapes,name", [
    (((N, H, W, 4), (N, H, W, 1), (N, 3, 3)), "rgb"),
    (((N, H, W), (N, H, W, 1), (N, 3, 3)), "rgb"),
    (((N, H, W, 3), (N, H, W + 1, 1), (N, 3, 3)), "sparse"),
    (((N, H, W, 3), (N, H, W, 1), (3, 3)), "K"),
])
def test_bad_input_shapes_raise(shapes, name):
    model = DepthCompletionNet(CONFIG, rngs=nnx.Rngs(0))
    with pytest.raises(InputDataError, match=rf"^{name}: expected shape"):
        model(*(jnp.zeros(s) for s in shapes))


def test_encoder_variants():
    count = lambda m: sum(isinstance(node, BasicBlock) for _, node in nnx.iter_graph(m))  # noqa: E731
    assert count(DepthCompletionNet(dataclasses.replace(CONFIG, encoder_depth=34), rngs=nnx.Rngs(0))) == 16
    assert count(DepthCompletionNet(dataclasses.replace(CONFIG, encoder_depth=18), rngs=nnx.Rngs(0))) == 8
    assert count(DepthCompletionNet(CONFIG, rngs=nnx.Rngs(0))) == 4
    with pytest.raises(ValueError, match="encoder_depth"):
        DepthCompletionNet(dataclasses.replace(CONFIG, encoder_depth=50), rngs=nnx.Rngs(0))


def test_image_guidance_appends_the_image_and_the_mask_for_the_propagation():
    # Same Rngs: the encoder-decoder is built first, so both networks have the same one and the first C channels
    # agree; the last four are the image and the sparse mask as given. The propagation reads them: zeroing the
    # image channels of x^0 changes its depths, while the same x^0 gives the network's depths bit for bit.
    batch = _batch(0)
    plain = DepthCompletionNet(CONFIG, rngs=nnx.Rngs(0))
    net = DepthCompletionNet(dataclasses.replace(CONFIG, image_guidance=True), rngs=nnx.Rngs(0))
    c = CONFIG.guidance_channels
    assert net.propagation.psi.first.kernel.shape[0] == 2 * (c + 4) + 3
    out = net(batch["rgb"], batch["sparse"], batch["K"])
    guidance = np.asarray(out["guidance"])
    assert guidance.shape == (N, H, W, c + 4)
    plain_guidance = plain(batch["rgb"], batch["sparse"], batch["K"])["guidance"]
    np.testing.assert_array_equal(guidance[..., :c], np.asarray(plain_guidance))
    np.testing.assert_array_equal(guidance[..., c:c + 3], batch["rgb"])
    np.testing.assert_array_equal(guidance[..., c + 3:], (batch["sparse"] > 0).astype(np.float32))
    again = net.propagation(out["guidance"], out["d0"], batch["sparse"], batch["K"])
    np.testing.assert_array_equal(np.asarray(again), np.asarray(out["depths"]))
    blind = net.propagation(out["guidance"].at[..., c:c + 3].set(0.0), out["d0"], batch["sparse"], batch["K"])
    assert np.abs(np.asarray(blind) - np.asarray(out["depths"])).max() > 1e-4


class _Recording(nnx.Module):
    """A layer that keeps each output it returns (eager calls only)."""

    def __init__(self, layer: nnx.Module):
        self.layer = layer
        self.outputs: list = []

    def __call__(self, x: jax.Array) -> jax.Array:
        self.outputs.append(self.layer(x))
        return self.outputs[-1]


@pytest.mark.parametrize("stride", [1, 2, 4, 8])
def test_d0_stride_upsamples_the_heads_coarse_correction(stride):
    # The D0 head reads the decoder at 1/stride of the input padded to 32 x 48, and D0 is the reference times
    # exp(r tanh(o / r)) of its output o upsampled bilinearly to 1/1 and cropped: rebuilt here from o itself. The
    # same o upsampled by nearest neighbour (a D0 with steps at the coarse cells' borders) is told apart. At stride 1
    # the head reads the cropped features, as before the option existed (the torch reference's parity test).
    config = dataclasses.replace(CONFIG, d0_stride=stride)
    net = EncoderDecoder(config, rngs=nnx.Rngs(0))
    net.depth_head.kernel[...] = 0.3 * jax.random.normal(jax.random.key(1), net.depth_head.kernel.shape)
    net.depth_head = _Recording(net.depth_head)
    batch = _batch(0)
    scaffold = scaffold_depth(jnp.asarray(batch["sparse"]))
    d0, guidance = net(jnp.asarray(batch["rgb"]), jnp.asarray(batch["sparse"]), scaffold)
    (o,) = net.depth_head.outputs
    assert o.shape == ((N, H, W, 1) if stride == 1 else (N, 32 // stride, 48 // stride, 1))
    assert guidance.shape == (N, H, W, CONFIG.guidance_channels)
    r = config.d0_log_range

    def rebuilt(method):
        up = o if stride == 1 else jax.image.resize(o, (N, 32, 48, 1), method=method)[:, :H, :W]
        return np.asarray(scaffold * jnp.exp(r * jnp.tanh(up / r)))

    np.testing.assert_allclose(np.asarray(d0), rebuilt("linear"), rtol=1e-6)
    if stride > 1:
        assert np.abs(np.asarray(d0) / rebuilt("nearest") - 1).max() > 1e-2
    assert ModelConfig(d0_stride=stride).problems() == []


def test_d0_stride_must_be_a_decoder_level():
    assert any("d0_stride" in problem for problem in ModelConfig(d0_stride=3).problems())
    assert any("d0_stride" in problem for problem in ModelConfig(d0_stride=16).problems())
