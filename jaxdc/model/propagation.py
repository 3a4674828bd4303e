"""3-D perceptual spatial propagation with attention weights (paper Eqs. 2-6).

One step, for every pixel i with guidance feature x_i (C channels; C + 4 with `image_guidance`) and depth d_i:
  1. back-project the current depth with K: p_i = backproject(d, K)_i (metres);
  2. k nearest window candidates in 3-D (`topk_neighbours_3d`, re-estimated every step) -> N(i) (with
     `fixed_neighbours` = m > 0, not the paper: the m image-nearest candidates and the k - m 3-D nearest others);
  3. edge position e_ij = (p_j - p_i) * f / (d_i * R), f = (fx + fy) / 2, R = window_radius * window_dilation:
     the 3-D offset in units of the window's half-width at the query's depth (a window neighbour on the
     same fronto-parallel plane has |e| <= ~1.4; a depth jump of one window width gives e_z ~ 1), so it is
     scale-free and O(1) for the MLPs; the self edge has e_ii = 0;
  4. attention (Eq. 5): beta_ij = softmax over j in {i} u N(i) of s psi(x_i || x_j || e_ij), psi an MLP with one
     output, s = `attention_logit_scale` (1 in the paper); the self term is psi(x_i || x_i || 0); invalid
     neighbour slots get -inf logits;
  5. feature update (Eq. 6): x_i <- beta_ii phi(x_i || 0 || 0) + sum_j beta_ij phi(x_i || x_j - x_i || e_ij),
     phi an MLP with C outputs;
  6. depth update (Eq. 2 with beta as the affinity): d_i <- beta_ii d_i + sum_j beta_ij d_j, then (optionally)
     the sparse measurements are re-inserted.
So position enters psi and phi only as the relative edge position e_ij (translation-invariant, absolute
positions are never fed), concatenated after the two feature blocks. Weights of psi and phi are shared by
all T steps (the step is an iteration of one operator, as in CSPN/NLSPN). With remat, each step is a
`jax.checkpoint`: only the (x, d) carried between steps is stored for the backward pass.

Ablations: attention=False -> beta uniform over self and the valid neighbours (psi is not built);
perception_3d=False -> neighbours by image distance (`topk_neighbours_2d`, a fixed pattern) and the edge
position is the image offset [du, dv, 0] / R instead of the 3-D one, so no 3-D information is used at all
(the paper's "neighbour estimation confined to the 2-D image, without the 3-D coordinates").

Efficient form (default): the first linear layer of psi and phi acts on a concatenation, so
W [x_i; x_j; e] = W_a x_i + W_b x_j + W_e e: W_a x and W_b x are computed once per pixel (1x1 projections)
and only W_b x is gathered (for phi, W [x_i; x_j - x_i; e] = (W_a - W_b) x_i + W_b x_j + W_e e). The last
linear layer of phi commutes with the beta-weighted sum (the betas sum to 1), so it runs once per pixel
after the sum instead of once per edge. The middle layers (mlp_layers > 2) run per edge at width mlp_hidden.
Only depths are returned, so the last step's feature update is never computed (see `__call__`).
`per_edge=True` runs the same maths literally (gather x_j, concatenate, full MLP per edge) as a reference.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from jaxdc.geometry import DEPTH_EPS, backproject, gather_neighbours, pixel_grid, topk_neighbours_2d, \
    topk_neighbours_3d
from jaxdc.model.config import ModelConfig

POSITION_DIMS = 3  # channels of the edge position e_ij
IMAGE_CHANNELS = 4  # what `image_guidance` appends to the guidance: RGB in [0, 1] and the sparse mask


def node_channels(config: ModelConfig) -> int:
    """Channels of the propagation's node features x: C, plus IMAGE_CHANNELS with `config.image_guidance`."""
    return config.guidance_channels + (IMAGE_CHANNELS if config.image_guidance else 0)


class EdgeMLP(nnx.Module):
    """MLP on edge inputs [x_i || y_ij || e_ij] (C + C + 3 channels): Linear, (ReLU, Linear) * (layers - 1)."""

    def __init__(self, channels: int, hidden: int, out: int, layers: int, *, rngs: nnx.Rngs):
        if layers < 2:
            raise ValueError(f"ModelConfig.mlp_layers must be >= 2, got {layers}")
        self.channels = channels
        self.first = nnx.Linear(2 * channels + POSITION_DIMS, hidden, rngs=rngs)
        self.middle = nnx.List([nnx.Linear(hidden, hidden, rngs=rngs) for _ in range(layers - 2)])
        self.last = nnx.Linear(hidden, out, rngs=rngs)

    def split_first(self) -> tuple[jax.Array, jax.Array, jax.Array]:
        """The first layer's kernel split by input block: (W_a (C, h), W_b (C, h), W_e (3, h))."""
        kernel, c = self.first.kernel[...], self.channels
        return kernel[:c], kernel[c:2 * c], kernel[2 * c:]

    def hidden(self, first: jax.Array) -> jax.Array:
        """Activations before the last layer, from the first layer's pre-activation."""
        h = jax.nn.relu(first)
        for layer in self.middle:
            h = jax.nn.relu(_on_rows(layer, h))
        return h

    def output(self, hidden: jax.Array) -> jax.Array:
        """The last layer."""
        return _on_rows(self.last, hidden)

    def __call__(self, inputs: jax.Array) -> jax.Array:
        return self.output(self.hidden(_on_rows(self.first, inputs)))


class Propagation(nnx.Module):
    """T steps of 3-D perceptual attention propagation; see the module docstring for the exact maths."""

    def __init__(self, config: ModelConfig, *, rngs: nnx.Rngs):
        c, h = node_channels(config), config.mlp_hidden
        self.steps = config.propagation_steps
        self.k = config.num_neighbours
        self.radius = config.window_radius
        self.dilation = config.window_dilation
        self.perception_3d = config.perception_3d
        self.fixed = config.fixed_neighbours
        self.replace_sparse = config.replace_sparse
        self.remat = config.remat
        self.block_pixels = config.propagation_block_pixels
        self.logit_scale = config.attention_logit_scale
        self.psi = EdgeMLP(c, h, 1, config.mlp_layers, rngs=rngs) if config.attention else None
        if self.psi is not None and self.logit_scale != 1.0:
            # Initial logits unchanged (the softmax sees scale * kernel / scale); Adam's steps on the kernel,
            # of about the learning rate whatever the gradient's size, move the logits `scale` times faster.
            self.psi.last.kernel[...] = self.psi.last.kernel[...] / self.logit_scale
        self.phi = EdgeMLP(c, h, c, config.mlp_layers, rngs=rngs)

    def __call__(self, guidance: jax.Array, depth: jax.Array, sparse: jax.Array, K: jax.Array,
                 per_edge: bool = False) -> jax.Array:
        """Runs all steps.

        Args:
          guidance: (N, H, W, C) float32 initial node features x^0.
          depth: (N, H, W, 1) float32 initial depth D0 in metres (> 0).
          sparse: (N, H, W, 1) float32 sparse measurements (0 = none), re-inserted when replace_sparse.
          K: (N, 3, 3) intrinsics.
          per_edge: use the literal per-edge reference form instead of the efficient one (same values).
        Returns:
          (T, N, H, W, 1) float32 depth after each step.
        """
        depth = self.insert_sparse(depth, sparse)
        # The step body is traced twice, for a lax.scan over the first T - 1 steps and for the last step
        # (compile time independent of T). Only depths are returned, so the last step's new features are
        # dead code: called on its own rather than as a scan iteration, its phi branch is dropped, in the
        # forward and the backward pass. The module is rebuilt from its state inside the body, which works
        # both under nnx transforms and after nnx.split/merge.
        graphdef, state = nnx.split(self)

        def body(carry: tuple[jax.Array, jax.Array], _) -> tuple[tuple[jax.Array, jax.Array], jax.Array]:
            x_new, d_new = nnx.merge(graphdef, state).step(*carry, sparse, K, per_edge)
            return (x_new, d_new), d_new

        if self.remat:
            body = jax.checkpoint(body)
        carry, depths = (guidance, depth), []
        if self.steps > 1:
            carry, scanned = jax.lax.scan(body, carry, None, length=self.steps - 1)
            depths = [scanned]
        _, last = body(carry, None)
        return jnp.concatenate(depths + [last[None]])

    def insert_sparse(self, depth: jax.Array, sparse: jax.Array) -> jax.Array:
        """depth (N,H,W,1) with the sparse measurements (N,H,W,1) re-inserted when replace_sparse (else as is)."""
        return jnp.where(sparse > 0, sparse, depth) if self.replace_sparse else depth

    def neighbours(self, depth: jax.Array, K: jax.Array
                   ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        """Neighbour slots of the current depth map and the inputs of the edge positions.

        Returns (index, valid, positions, scale): index int32 and valid bool (N or 1, H, W, k) (batch 1 for
        the fixed 2-D pattern), positions (N, H, W, 3) and scale (N, H, W, 1) or (1, 1, 1, 1) such that
        e_ij = (positions_j - positions_i) * scale_i (see the module docstring).
        """
        n, height, width, _ = depth.shape
        extent = float(self.radius * self.dilation)
        if self.perception_3d:
            points = backproject(depth, K)
            nbrs = topk_neighbours_3d(points, depth > 0, self.k, self.radius, self.dilation, self.fixed)
            focal = 0.5 * (K[:, 0, 0] + K[:, 1, 1])
            scale = focal[:, None, None, None] / (jnp.maximum(depth, DEPTH_EPS) * extent)
            return nbrs.index, nbrs.valid, points, scale
        nbrs = topk_neighbours_2d(height, width, self.k, self.radius, self.dilation)
        grid = jnp.concatenate([pixel_grid(height, width), jnp.zeros((height, width, 1))], axis=-1)
        positions = jnp.broadcast_to(grid, (n, height, width, POSITION_DIMS))
        return nbrs.index, nbrs.valid, positions, jnp.full((1, 1, 1, 1), 1.0 / extent)

    def _broadcast_neighbours(self, depth: jax.Array, K: jax.Array
                              ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        """`neighbours` with index, valid (N, H, W, k) and scale (N, H, W, 1) broadcast to the batch."""
        index, valid, positions, scale = self.neighbours(depth, K)
        index = jnp.broadcast_to(index, depth.shape[:3] + (self.k,))
        return index, jnp.broadcast_to(valid, index.shape), positions, jnp.broadcast_to(scale, depth.shape)

    @staticmethod
    def _slot_mask(valid: jax.Array) -> jax.Array:
        """(..., 1 + k) bool over [self, neighbours]: the self slot is always valid."""
        return jnp.concatenate([jnp.ones(valid.shape[:-1] + (1,), bool), valid], axis=-1)

    def _weights(self, logits: jax.Array | None, valid: jax.Array) -> jax.Array:
        """beta (N, H, W, 1 + k) over [self, neighbours]: softmax of logit_scale * logits, or uniform when attention
        is off."""
        mask = self._slot_mask(valid)
        if logits is None:
            return mask / jnp.sum(mask, axis=-1, keepdims=True)
        return jax.nn.softmax(jnp.where(mask, self.logit_scale * logits, -jnp.inf), axis=-1)

    def step(self, x: jax.Array, depth: jax.Array, sparse: jax.Array, K: jax.Array, per_edge: bool = False
             ) -> tuple[jax.Array, jax.Array]:
        """One propagation step: (x (N,H,W,C), depth (N,H,W,1)) -> (x', depth')."""
        index, valid, positions, scale = self._broadcast_neighbours(depth, K)
        run = self._step_per_edge if per_edge else self._step_efficient
        x_new, d_new = run(x, depth, index, valid, positions, scale)
        return x_new, self.insert_sparse(d_new, sparse)

    @staticmethod
    def _mix(beta: jax.Array, v_i: jax.Array, v_j: jax.Array) -> jax.Array:
        """beta_ii v_i + sum_j beta_ij v_j: beta (..., 1 + k), v_i (..., F), v_j (..., k, F) -> (..., F).

        The sum over j is an einsum (a dot_general): XLA's CPU backend runs it much faster than the
        multiply-and-reduce over the k axis, in the forward and the backward pass alike (benchmarks/README.md).
        """
        return beta[..., 0:1] * v_i + jnp.einsum("...k,...kf->...f", beta[..., 1:], v_j)

    def _per_edge_attention(self, x, depth, index, valid, positions, scale):
        """Reference form's edge inputs and weights: x_i, x_j (..., k, C), d_j (..., k, 1), e (..., k, 3), beta."""
        c = x.shape[-1]
        gathered = gather_neighbours(jnp.concatenate([x, depth, positions], axis=-1), index)
        x_j, d_j, p_j = gathered[..., :c], gathered[..., c:c + 1], gathered[..., c + 1:]
        e = (p_j - positions[..., None, :]) * scale[..., None, :]
        x_i = jnp.broadcast_to(x[..., None, :], x_j.shape)
        logits = None
        if self.psi is not None:
            self_logit = self.psi(jnp.concatenate([x, x, jnp.zeros_like(positions)], axis=-1))
            edge_logit = self.psi(jnp.concatenate([x_i, x_j, e], axis=-1))[..., 0]
            logits = jnp.concatenate([self_logit, edge_logit], axis=-1)
        return x_i, x_j, d_j, e, self._weights(logits, valid)

    def attention_weights(self, x: jax.Array, depth: jax.Array, K: jax.Array) -> tuple[jax.Array, jax.Array]:
        """The weights one step would use on (x (N,H,W,C), depth (N,H,W,1) metres), by the per-edge form.

        Returns (beta, mask), both (N, H, W, 1 + k) over [self, neighbours]: beta float32 (0 at an invalid
        slot), mask bool (the self slot and the valid neighbour slots). For diagnostics, not for training.
        """
        index, valid, positions, scale = self._broadcast_neighbours(depth, K)
        beta = self._per_edge_attention(x, depth, index, valid, positions, scale)[-1]
        return beta, self._slot_mask(valid)

    def _step_per_edge(self, x, depth, index, valid, positions, scale):
        """Reference form: gather x_j, concatenate the edge inputs, run psi and phi on every edge."""
        x_i, x_j, d_j, e, beta = self._per_edge_attention(x, depth, index, valid, positions, scale)
        zeros_x, zeros_e = jnp.zeros_like(x), jnp.zeros_like(positions)
        phi_self = self.phi(jnp.concatenate([x, zeros_x, zeros_e], axis=-1))
        phi_edge = self.phi(jnp.concatenate([x_i, x_j - x_i, e], axis=-1))
        return self._mix(beta, phi_self, phi_edge), self._mix(beta, depth, d_j)

    def _step_efficient(self, x, depth, index, valid, positions, scale):
        """Split first layers into per-pixel projections, gather those; last phi layer after the sum.

        The per-pixel own terms and the per-edge part run in blocks of whole image rows (of all N images) of at
        most `block_pixels` pixels (lax.map, each block a jax.checkpoint), so the (N, H, W, k, hidden) edge
        tensors exist for one block at a time.
        """
        phi_a, phi_b, phi_e = self.phi.split_first()
        phi_bias = self.phi.first.bias[...]
        # What a pixel contributes as a neighbour (W_b x, its depth and position) is projected once for the
        # whole image and gathered per edge, one table per consumer, so that the gradients reach their
        # scatters without a concatenation. A pixel's own terms are projected inside its row block: there
        # their weight gradient is a small dot on data in cache, where on the whole image XLA's CPU backend
        # transposes the gradient for that dot first (both choices measured: benchmarks/README.md).
        neighbour_w, own_w, own_b = [phi_b], [phi_a - phi_b, phi_a], [phi_bias, phi_bias]
        if self.psi is not None:
            psi_a, psi_b, psi_e = self.psi.split_first()
            psi_bias = self.psi.first.bias[...]
            neighbour_w.append(psi_b)
            own_w += [psi_a, psi_a + psi_b]
            own_b += [psi_bias, psi_bias]
        own_w, own_b = jnp.concatenate(own_w, axis=-1), jnp.concatenate(own_b)  # (C, 2h or 4h)
        h = phi_a.shape[-1]
        # [W_b^phi x, (W_b^psi x,) [depth, position]], each (N, H * W, F). Plain 4-D matmuls: on rows
        # (`_on_rows`) they were no faster and needed more temporaries (benchmarks/README.md).
        tables = [x @ w for w in neighbour_w] + [jnp.concatenate([depth, positions], axis=-1)]
        flat_tables = [t.reshape(t.shape[0], -1, t.shape[-1]) for t in tables]

        def block(rows):
            index, valid, positions, scale, depth, x = rows
            n = index.shape[0]
            flat_index = index.reshape(n, -1, 1)
            # From here the block's pixels of all images are one axis: (P, F) per pixel, (P, k, F) per edge (the
            # same values; XLA:CPU runs the (N, rows, W, [k,] F) form slower: benchmarks/README.md).
            gathered = [jnp.take_along_axis(t, flat_index, axis=1).reshape(-1, self.k, t.shape[-1])
                        for t in flat_tables]
            valid, positions, scale, depth, x = (a.reshape(-1, a.shape[-1])
                                                 for a in (valid, positions, scale, depth, x))
            d_j = gathered[-1][..., :1]
            e = (gathered[-1][..., 1:] - positions[..., None, :]) * scale[..., None, :]
            # own[..., :h]: phi's (W_a - W_b) x_i + b; own[..., h:2h]: phi's self edge W [x_i; 0; 0] + b; psi's
            # two follow: W_a x_i + b, and the self edge W [x_i; x_i; 0] + b = (W_a + W_b) x_i + b.
            own = x @ own_w + own_b  # x is (P, C) here
            logits = None
            if self.psi is not None:
                edge_first = own[..., None, 2 * h:3 * h] + gathered[1] + _matmul(e, psi_e)
                self_logit = self.psi.output(self.psi.hidden(own[..., 3 * h:]))
                edge_logit = self.psi.output(self.psi.hidden(edge_first))[..., 0]
                logits = jnp.concatenate([self_logit, edge_logit], axis=-1)
            beta = self._weights(logits, valid)
            self_hidden = self.phi.hidden(own[..., h:2 * h])
            edge_hidden = self.phi.hidden(own[..., None, :h] + gathered[0] + _matmul(e, phi_e))
            x_new, d_new = self.phi.output(self._mix(beta, self_hidden, edge_hidden)), self._mix(beta, depth, d_j)
            return tuple(a.reshape(index.shape[:-1] + a.shape[-1:]) for a in (x_new, d_new))

        rows = (index, valid, positions, scale, depth, x)
        blocks = row_blocks(*depth.shape[:3], self.block_pixels)
        if blocks == 1:
            return block(rows)
        split = lambda a: jnp.swapaxes(a.reshape(a.shape[:1] + (blocks, -1) + a.shape[2:]), 0, 1)  # noqa: E731
        merge = lambda a: jnp.swapaxes(a, 0, 1).reshape(a.shape[1:2] + (-1,) + a.shape[3:])  # noqa: E731
        outputs = jax.lax.map(jax.checkpoint(block), tuple(split(a) for a in rows))
        return tuple(merge(a) for a in outputs)


def _on_rows(fn, x: jax.Array) -> jax.Array:
    """fn (a dense layer) on x (..., F) reshaped to rows (M, F); the result reshaped back to (..., G).

    The same values. Given the block's (P, k, F) edge tensors as they are, XLA:CPU copies each dense layer's
    output gradient into a transposed layout before the weight-gradient dot; given 2-D ones it does not
    (benchmarks/README.md).
    """
    return fn(x.reshape(-1, x.shape[-1])).reshape(x.shape[:-1] + (-1,))


def _matmul(x: jax.Array, w: jax.Array) -> jax.Array:
    """x (..., F) @ w (F, G), on rows (see `_on_rows`)."""
    return _on_rows(lambda rows: rows @ w, x)


def row_blocks(batch: int, height: int, width: int, max_pixels: int) -> int:
    """How many blocks of whole rows (each holding those rows of all `batch` images): the fewest of equal static
    size (rows dividing height) with at most max_pixels pixels each, or one row per block when a row has more."""
    rows = max((r for r in range(1, height + 1) if height % r == 0 and batch * r * width <= max_pixels), default=1)
    return height // rows
