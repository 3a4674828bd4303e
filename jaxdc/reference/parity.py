"""JAX vs PyTorch parity cases: identical inputs (and parameters) through both implementations.

Each `case_*` function runs one operation in JAX (`jaxdc.*`) and in the torch reference
(`jaxdc.reference.*`) on the same numpy inputs and returns numpy results of both, so the parity
tests (tests/reference/) and `jaxdc bench --parity` judge exactly the same computation. `run_parity`
turns them into `Comparison` rows with these tolerances:

- elementwise ops (back-projection, warp): max |jax - torch| <= 1e-5;
- losses, their gradients w.r.t. depth, one propagation step, T-step propagation, the encoder-decoder's
  outputs, metrics: relative error max |jax - torch| / max |torch| <= 1e-4;
- neighbour sets: the fraction of pixels whose set of chosen neighbours differs, near ties aside (0 expected;
  `near_tie_pixels` finds the pixels where float32 rounding may pick either of two candidates).

Everything runs in float32 (the precision training uses) except one check: the gradient of the T-step
propagation w.r.t. the guidance features, whose float32 rounding error is itself ~1e-3 to 1e-2 relative in
any implementation (torch float32 vs torch float64 alike); it is compared in float64 and the float32 value
is reported without a verdict. The T-step gradients use a centre crop (GRADIENT_CROP) of larger images.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import torch
from flax import nnx

from jaxdc import geometry, losses
from jaxdc.eval import metrics as jax_metrics
from jaxdc.model.config import ModelConfig
from jaxdc.model.encoder_decoder import EncoderDecoder
from jaxdc.model.propagation import Propagation, node_channels
from jaxdc.model.scaffold import scaffold_depth
from jaxdc.reference import geometry as ref_geometry
from jaxdc.reference import losses as ref_losses
from jaxdc.reference import metrics as ref_metrics
from jaxdc.reference.convert import load_parameters
from jaxdc.reference.encoder_decoder import EncoderDecoder as RefEncoderDecoder
from jaxdc.reference.propagation import Propagation as RefPropagation
from jaxdc.reference.propagation_factored import FactoredPropagation
from jaxdc.reference.scene import crop_scene, make_scene

ELEMENTWISE_TOL = 1e-5  # max abs
RELATIVE_TOL = 1e-4  # max abs / max |reference|
NEIGHBOUR_TOL = 0.0  # fraction of pixels whose neighbour sets differ
INFO = math.inf  # tolerance of rows that are reported without a verdict
GRADIENT_CROP = (96, 128)  # largest H, W of the T-step gradient checks (memory of the per-edge torch backward)


@dataclasses.dataclass(frozen=True)
class Comparison:
    """One parity check: `error` measured the way `kind` says, against `tolerance`."""

    name: str
    kind: str  # "max_abs", "relative" or "set_mismatch"
    error: float
    tolerance: float

    @property
    def ok(self) -> bool:
        return self.error <= self.tolerance


def max_abs(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))))


def relative(a, b) -> float:
    """max |a - b| / max |b| (max-norm relative error; b is the torch reference)."""
    scale = float(np.max(np.abs(np.asarray(b, np.float64))))
    return max_abs(a, b) / max(scale, 1e-30)


def _t(x: np.ndarray, grad: bool = False) -> torch.Tensor:
    return torch.tensor(np.asarray(x), requires_grad=grad)


def case_backproject(scene: dict) -> tuple[np.ndarray, np.ndarray]:
    """(N, H, W, 3) points from both implementations."""
    ours = geometry.backproject(jnp.asarray(scene["depth"]), jnp.asarray(scene["K"]))
    theirs = ref_geometry.backproject(_t(scene["depth"]), _t(scene["K"]))
    return np.asarray(ours), theirs.numpy()


def case_inverse_warp(scene: dict) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """((warped, valid) JAX, (warped, valid) torch) of the first adjacent frame, grid_sample on the torch side."""
    args = (scene["rgb_adj"][:, 0], scene["depth"], scene["K"], scene["pose"][:, 0])
    ours = geometry.inverse_warp(*(jnp.asarray(a) for a in args))
    theirs = ref_geometry.inverse_warp(*(_t(a) for a in args))
    return tuple(np.asarray(x) for x in ours), tuple(x.numpy() for x in theirs)


def case_neighbours(scene: dict, k: int, radius: int, dilation: int = 1):
    """Window top-k neighbours of the back-projected depth: (JAX Neighbours, torch Neighbours) as numpy."""
    valid = (scene["depth"] > 0).astype(np.float32)
    points = np.asarray(geometry.backproject(jnp.asarray(scene["depth"]), jnp.asarray(scene["K"])))
    ours = geometry.topk_neighbours_3d(jnp.asarray(points), jnp.asarray(valid), k, radius, dilation)
    theirs = ref_geometry.window_topk_neighbours(_t(points), _t(valid), k, radius, dilation)
    return tuple(np.asarray(x) for x in ours), tuple(x.numpy() for x in theirs)


def neighbour_set_mismatch(ours, theirs, ignore: np.ndarray | None = None) -> float:
    """Fraction of pixels whose sets of valid neighbour indices differ (order within a set ignored).

    ignore: optional (N, H, W) bool of pixels left out of the count (near ties, see `near_tie_pixels`).
    """
    index_a = np.where(ours[2], ours[0], -1)
    index_b = np.where(theirs[2], theirs[0], -1)
    differ = np.any(np.sort(index_a, axis=-1) != np.sort(index_b, axis=-1), axis=-1)
    if ignore is not None:
        differ &= ~ignore
    return float(differ.mean())


def near_tie_pixels(scene: dict, k: int, radius: int, dilation: int = 1, rel: float = 1e-5) -> np.ndarray:
    """(N, H, W) bool: the k-th and (k+1)-th nearest candidates' distances differ by < rel (relative).

    At such a pixel float32 rounding (which differs between XLA's and torch's kernels) may pick either
    candidate, and the JAX search counts squared distances within 2^-16 relative (80 candidates; 8e-6
    relative in distance, below rel) as equal, so the neighbour sets of two correct implementations can
    differ there ("ties aside").
    """
    if k + 1 > (2 * radius + 1) ** 2 - 1:
        return np.zeros(scene["depth"].shape[:3], bool)
    valid = jnp.asarray((scene["depth"] > 0).astype(np.float32))
    points = geometry.backproject(jnp.asarray(scene["depth"]), jnp.asarray(scene["K"]))
    found = geometry.topk_neighbours_3d(points, valid, k + 1, radius, dilation)
    distance, filled = np.asarray(found.distance), np.asarray(found.valid)
    gap = (distance[..., k] - distance[..., k - 1]) / np.maximum(distance[..., k - 1], 1e-12)
    return filled[..., k] & (gap < rel)


# The loss options that are not the paper's: name -> (LossConfig fields, the term they change).
LOSS_OPTIONS = {
    "SSIM error": ({"photometric_ssim": 0.85}, "photometric"),
    "per-pixel minimum": ({"photometric_reduction": "min"}, "photometric"),
    "SSIM error, per-pixel minimum": ({"photometric_ssim": 0.85, "photometric_reduction": "min"}, "photometric"),
    "edge-aware": ({"smoothness_edge_aware": 10.0}, "smoothness"),
    "robust": ({"smoothness_robust": 0.01}, "smoothness"),
}


def _loss_functions(config: losses.LossConfig):
    """name -> (JAX loss of depth, torch loss of depth) on a fixed scene."""
    def photometric(module, scene, depth, to):
        return module.photometric_loss(depth, to(scene["rgb"]), to(scene["rgb_adj"]), to(scene["sparse"]),
                                       to(scene["K"]), to(scene["pose"]), to(scene["pose_valid"]), config)

    return {
        "sparse_mse": lambda module, scene, depth, to: module.sparse_mse(depth, to(scene["sparse"])),
        "photometric": photometric,
        "smoothness": lambda module, scene, depth, to: module.smoothness_loss(
            depth, to(scene["rgb"]), config.smoothness_edge_aware, config.smoothness_robust),
    }


def case_losses(scene: dict, config: losses.LossConfig,
                terms: tuple[str, ...] = ("sparse_mse", "photometric", "smoothness")) -> dict[str, tuple[tuple, tuple]]:
    """name -> ((value, d loss / d depth) JAX, (value, gradient) torch) of the named terms at the prediction."""
    results = {}
    functions = _loss_functions(config)
    for name in terms:
        fn = functions[name]
        # jit: one compilation instead of one per primitive (eager JAX compiles every op).
        value, grad = jax.jit(jax.value_and_grad(lambda d: fn(losses, scene, d, jnp.asarray)))(
            jnp.asarray(scene["prediction"]))
        depth = _t(scene["prediction"], grad=True)
        ref_value = fn(ref_losses, scene, depth, _t)
        ref_value.backward()
        results[name] = ((float(value), np.asarray(grad)), (ref_value.item(), depth.grad.numpy()))
    return results


def case_total_loss(scene: dict, config: losses.LossConfig, steps: int = 3) -> tuple[float, float]:
    """Eq. 12 over `steps` perturbed copies of the depth (the model's `depths` output), both implementations."""
    rng = np.random.default_rng(1)
    depths = scene["depth"][None] * rng.uniform(0.95, 1.05, (steps,) + scene["depth"].shape)
    depths = depths.astype(np.float32)
    batch = {key: scene[key] for key in ("rgb", "sparse", "K", "rgb_adj", "pose", "pose_valid")}
    batch["gt"] = scene["depth"]  # read only by the gt_ceiling diagnostic
    ours, _ = jax.jit(losses.total_loss, static_argnums=2)(
        {"d0": jnp.asarray(scene["depth"]), "depths": jnp.asarray(depths)},
        {key: jnp.asarray(value) for key, value in batch.items()}, config)
    theirs = ref_losses.total_loss({"d0": _t(scene["depth"]), "depths": _t(depths)},
                                   {key: _t(value) for key, value in batch.items()}, config)
    return float(ours), float(theirs)


def case_metrics(scene: dict, protocol: str = "nyu") -> tuple[np.ndarray, np.ndarray]:
    """The metrics (in METRIC_NAMES order) of a perturbed prediction of sample 0, numpy vs torch."""
    chosen = jax_metrics.get_protocol(protocol)
    gt = scene["depth"][0]
    pred = gt * np.random.default_rng(2).uniform(0.8, 1.2, gt.shape).astype(np.float32)
    ours = jax_metrics.image_metrics(pred, gt, chosen)
    theirs = ref_metrics.image_metrics(_t(pred), _t(gt), chosen)
    names = jax_metrics.METRIC_NAMES
    return np.array([ours[n] for n in names]), np.array([float(theirs[n]) for n in names])


def make_propagation(config: ModelConfig, seed: int = 0, factored: bool = False
                     ) -> tuple[Propagation, RefPropagation]:
    """A JAX propagation module with random parameters and its torch reference holding the same ones: the
    per-edge reference, or with `factored` the torch twin of the JAX module's factored form.

    The zero-initialised biases are replaced by random ones so that the parity checks exercise them.
    """
    module = Propagation(config, rngs=nnx.Rngs(seed))
    rng = np.random.default_rng(seed)
    for path, leaf in nnx.to_flat_state(nnx.state(module, nnx.Param)):
        if path[-1] == "bias":
            leaf[...] = jnp.asarray(rng.normal(0, 0.1, leaf[...].shape), jnp.float32)
    reference = (FactoredPropagation if factored else RefPropagation).from_config(config)
    return module, load_parameters(reference, module)


def case_encoder_decoder(scene: dict, config: ModelConfig, seed: int = 0):
    """(d0, guidance) of the JAX encoder-decoder and of its torch reference with the same parameters.

    Every parameter is redrawn at random (the zero-initialised D0 head and the unit GroupNorm scales
    included), so every layer matters to the outputs. The scaffold input, when the config uses one, is
    the JAX scaffold of the scene's sparse map (the same array for both).
    """
    module = EncoderDecoder(config, rngs=nnx.Rngs(seed))
    rng = np.random.default_rng(seed)
    for _, leaf in nnx.to_flat_state(nnx.state(module, nnx.Param)):
        shape = leaf[...].shape
        fan_in = max(1, int(np.prod(shape[:-1])))
        leaf[...] = jnp.asarray(rng.normal(0, 1 / math.sqrt(fan_in), shape), jnp.float32)
    reference = load_parameters(RefEncoderDecoder(config), module)
    rgb, sparse = scene["rgb"], scene["sparse"]
    scaffold = np.asarray(scaffold_depth(jnp.asarray(sparse))) if config.scaffold else None
    inputs = (rgb, sparse) + ((scaffold,) if config.scaffold else ())
    ours = nnx.jit(lambda m, *a: m(*a))(module, *(jnp.asarray(a) for a in inputs))
    with torch.no_grad():
        theirs = reference(*(_t(a) for a in inputs))
    return tuple(np.asarray(x) for x in ours), tuple(x.numpy() for x in theirs)


def propagation_inputs(scene: dict, channels: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """(guidance (N, H, W, C) ~ N(0, 1), depth, sparse, K) for the propagation, numpy float32."""
    guidance = np.random.default_rng(seed).normal(size=scene["depth"].shape[:3] + (channels,)).astype(np.float32)
    return guidance, scene["depth"], scene["sparse"], scene["K"]


def case_propagation_step(scene: dict, config: ModelConfig, per_edge: bool = False, factored: bool = False):
    """One step (x', depth') of the JAX module (efficient or per-edge form) and of the torch reference (per edge,
    or with `factored` the torch factored twin)."""
    module, reference = make_propagation(config, factored=factored)
    guidance, depth, sparse, K = propagation_inputs(scene, node_channels(config))
    step = nnx.jit(lambda m, *a: m.step(*a, per_edge=per_edge))
    ours = step(module, *(jnp.asarray(a) for a in (guidance, depth, sparse, K)))
    with torch.no_grad():
        theirs = reference.step(*(_t(a) for a in (guidance, depth, sparse, K)))
    return tuple(np.asarray(x) for x in ours), tuple(x.numpy() for x in theirs)


def case_propagation(scene: dict, config: ModelConfig, float64: bool = False, gradients: bool = True,
                     factored: bool = False):
    """All T steps: ((T, N, H, W, 1) depths, d sum(w * depths) / d (guidance, depth0)) for JAX and torch.

    The objective weights each output pixel with fixed random w, so every output matters to the gradient.
    gradients=False: depths only (torch under no_grad), the gradient tuples are empty; memory is then that of
    a forward pass (the per-edge torch backward keeps ~75 KB per pixel for T = 6).
    float64: run both implementations in double precision (JAX under `jax.enable_x64`, parameters cast).
    Needed for the gradient w.r.t. the guidance after several steps: its float32 rounding error is ~1e-3
    relative in every implementation (torch float32 vs torch float64 alike), so only float64 tells whether
    the two compute the same function.
    factored: the torch side is the factored twin instead of the per-edge reference.
    """
    module, reference = make_propagation(config, factored=factored)
    dtype = np.float64 if float64 else np.float32
    guidance, depth, sparse, K = (a.astype(dtype) for a in propagation_inputs(scene, node_channels(config)))
    w = np.random.default_rng(3).normal(size=(config.propagation_steps,) + depth.shape).astype(dtype)
    with jax.enable_x64(float64):
        if float64:
            nnx.update(module, jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), nnx.state(module, nnx.Param)))
            reference = reference.double()

        def forward(m, g, d):
            return m(g, d, jnp.asarray(sparse), jnp.asarray(K))

        @nnx.jit
        def forward_backward(m, g, d):
            def objective(g, d):
                depths = forward(m, g, d)
                return jnp.sum(depths * w), depths
            (_, depths), grads = jax.value_and_grad(objective, argnums=(0, 1), has_aux=True)(g, d)
            return depths, grads

        args = (module, jnp.asarray(guidance), jnp.asarray(depth))
        depths, grads = forward_backward(*args) if gradients else (nnx.jit(forward)(*args), ())
        depths, grads = np.asarray(depths), tuple(np.asarray(x) for x in grads)
    g, d = _t(guidance, grad=gradients), _t(depth, grad=gradients)
    with torch.set_grad_enabled(gradients):
        ref_depths = reference(g, d, _t(sparse), _t(K))
    ref_grads = ()
    if gradients:
        (ref_depths * _t(w)).sum().backward()
        ref_grads = (g.grad.numpy(), d.grad.numpy())
    return (depths, grads), (ref_depths.detach().numpy(), ref_grads)


def run_parity(height: int, width: int, seed: int = 0, batch: int = 1) -> list[Comparison]:
    """Every parity case at the given image size, as Comparison rows (geometry, losses, gradients, metrics).

    The T-step propagation gradients are checked on the centre crop GRADIENT_CROP of larger images.
    """
    steep = make_scene(seed, batch, height, width)
    # The propagation checks run on a surface whose 3-D neighbour sets are tie-free at every size, so a
    # rounding-level choice between two equidistant candidates cannot make the outputs differ.
    gentle = make_scene(seed, batch, height, width, gentle=True)
    rows = [Comparison("backproject", "max_abs", max_abs(*case_backproject(steep)), ELEMENTWISE_TOL)]
    (warp, valid), (ref_warp, ref_valid) = case_inverse_warp(steep)
    rows.append(Comparison("inverse_warp values", "max_abs", max_abs(warp, ref_warp), ELEMENTWISE_TOL))
    rows.append(Comparison("inverse_warp valid", "max_abs", max_abs(valid, ref_valid), 0.0))
    ours, theirs = case_neighbours(steep, k=8, radius=3)
    ties = near_tie_pixels(steep, k=8, radius=3)
    rows.append(Comparison("neighbours k=8 r=3 (sets, near ties aside)", "set_mismatch",
                           neighbour_set_mismatch(ours, theirs, ignore=ties), NEIGHBOUR_TOL))
    # Informational: how many pixels sit at a near tie (either choice is right there).
    rows.append(Comparison("neighbours: pixels at a near tie", "fraction", float(ties.mean()), INFO))
    model_config = ModelConfig()
    for per_edge in (False, True):
        (x, d), (ref_x, ref_d) = case_propagation_step(gentle, model_config, per_edge)
        form = "per-edge" if per_edge else "efficient"
        rows.append(Comparison(f"propagation step ({form}) features", "relative", relative(x, ref_x), RELATIVE_TOL))
        rows.append(Comparison(f"propagation step ({form}) depth", "relative", relative(d, ref_d), RELATIVE_TOL))
    (x, d), (ref_x, ref_d) = case_propagation_step(gentle, model_config, factored=True)
    rows.append(Comparison("propagation step (efficient vs torch factored twin) features", "relative",
                           relative(x, ref_x), RELATIVE_TOL))
    rows.append(Comparison("propagation step (efficient vs torch factored twin) depth", "relative",
                           relative(d, ref_d), RELATIVE_TOL))
    (d0, guidance), (ref_d0, ref_guidance) = case_encoder_decoder(steep, dataclasses.replace(model_config,
                                                                                         scaffold=True))
    rows.append(Comparison("encoder-decoder D0", "relative", relative(d0, ref_d0), RELATIVE_TOL))
    rows.append(Comparison("encoder-decoder guidance", "relative", relative(guidance, ref_guidance), RELATIVE_TOL))
    ablation = dataclasses.replace(model_config, perception_3d=False)
    (x, d), (ref_x, ref_d) = case_propagation_step(gentle, ablation)
    rows.append(Comparison("propagation step (2-D neighbours ablation) depth", "relative", relative(d, ref_d),
                           RELATIVE_TOL))
    steps = model_config.propagation_steps
    (depths, _), (ref_depths, _) = case_propagation(gentle, model_config, gradients=False)
    rows.append(Comparison(f"propagation T={steps} depths", "relative", relative(depths, ref_depths), RELATIVE_TOL))
    # Gradients on a crop: the per-edge torch backward needs ~75 KB per pixel (float32, T = 6).
    crop = crop_scene(gentle, *GRADIENT_CROP)
    where = "x".join(str(v) for v in crop["depth"].shape[1:3])
    for float64 in (False, True):
        (_, grads), (_, ref_grads) = case_propagation(crop, model_config, float64)
        precision = "float64" if float64 else "float32"
        for name, grad, ref_grad in zip(("guidance", "depth0"), grads, ref_grads):
            # The float32 guidance gradient's own rounding error exceeds 1e-4 (see case_propagation): shown only.
            tolerance = INFO if (name, float64) == ("guidance", False) else RELATIVE_TOL
            rows.append(Comparison(f"propagation T={steps} d/d {name} ({precision}, {where})", "relative",
                                   relative(grad, ref_grad), tolerance))
    config = losses.LossConfig()
    for name, ((value, grad), (ref_value, ref_grad)) in case_losses(steep, config).items():
        rows.append(Comparison(f"{name} loss", "relative", relative(value, ref_value), RELATIVE_TOL))
        rows.append(Comparison(f"d {name} / d depth", "relative", relative(grad, ref_grad), RELATIVE_TOL))
    rows.append(Comparison("total_loss (3 steps)", "relative", relative(*case_total_loss(steep, config)),
                           RELATIVE_TOL))
    for option, (fields, term) in LOSS_OPTIONS.items():
        (value, grad), (ref_value, ref_grad) = case_losses(steep, losses.LossConfig(**fields), (term,))[term]
        rows.append(Comparison(f"{term} loss ({option})", "relative", relative(value, ref_value), RELATIVE_TOL))
        rows.append(Comparison(f"d {term} / d depth ({option})", "relative", relative(grad, ref_grad), RELATIVE_TOL))
    ours, theirs = case_metrics(steep)
    worst = max(relative(a, b) for a, b in zip(ours, theirs))  # per metric: they have different units
    rows.append(Comparison("metrics (nyu, worst of 8)", "relative", worst, RELATIVE_TOL))
    return rows
