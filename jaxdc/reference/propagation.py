"""PyTorch reference of the 3-D perceptual attention propagation (`jaxdc.model.propagation`), per edge.

Written the way published PyTorch propagation code does it: find the neighbours (`F.unfold` candidates +
`torch.topk`), gather the neighbour features, concatenate the edge inputs [x_i || x_j || e_ij] and run the
full MLPs psi (attention logit) and phi (feature update) on every edge, then softmax over {i} u N(i) and the
beta-weighted sums (paper Eqs. 2, 5, 6). The maths (edge position e_ij, self terms, sparse re-insertion,
weights shared by all steps) is exactly that of the JAX module's docstring; the parameter layout mirrors it
(`psi.first`, `psi.middle.<i>`, `psi.last`, same for `phi`) so `jaxdc.reference.convert` can load a Flax state.
The 2-D-neighbour ablation (perception_3d=False) runs the same window search on the pixel grid [u, v, 0]
(image distance, every in-image pixel admissible, ties in raster order) with e_ij = [du, dv, 0] / R, as the
JAX module does.

Shapes: guidance (N, H, W, C), depth and sparse (N, H, W, 1) metres, K (N, 3, 3).
"""

from __future__ import annotations

import torch
import torch.nn as nn

from jaxdc.model.propagation import node_channels
from jaxdc.reference.geometry import DEPTH_EPS, Neighbours, backproject, gather_neighbours, window_topk_neighbours

POSITION_DIMS = 3  # channels of the edge position e_ij


class EdgeMLP(nn.Module):
    """MLP on [x_i || y_ij || e_ij] (2C + 3 channels): Linear, (ReLU, Linear) * (layers - 1)."""

    def __init__(self, channels: int, hidden: int, out: int, layers: int):
        super().__init__()
        self.first = nn.Linear(2 * channels + POSITION_DIMS, hidden)
        self.middle = nn.ModuleList([nn.Linear(hidden, hidden) for _ in range(layers - 2)])
        self.last = nn.Linear(hidden, out)

    def hidden(self, first: torch.Tensor) -> torch.Tensor:
        """Activations before the last layer, from the first layer's pre-activation."""
        h = torch.relu(first)
        for layer in self.middle:
            h = torch.relu(layer(h))
        return h

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        return self.last(self.hidden(self.first(inputs)))


class Propagation(nn.Module):
    """T steps of attention propagation over 3-D window neighbours (reference for `jaxdc.model.Propagation`)."""

    def __init__(self, channels: int, hidden: int, layers: int, steps: int, k: int, radius: int,
                 dilation: int = 1, attention: bool = True, replace_sparse: bool = True, perception_3d: bool = True,
                 logit_scale: float = 1.0):
        super().__init__()
        self.steps, self.k, self.radius, self.dilation = steps, k, radius, dilation
        self.replace_sparse, self.perception_3d, self.logit_scale = replace_sparse, perception_3d, logit_scale
        self.psi = EdgeMLP(channels, hidden, 1, layers) if attention else None
        self.phi = EdgeMLP(channels, hidden, channels, layers)

    @classmethod
    def from_config(cls, config) -> Propagation:
        """From a `jaxdc.model.config.ModelConfig`."""
        return cls(node_channels(config), config.mlp_hidden, config.mlp_layers, config.propagation_steps,
                   config.num_neighbours, config.window_radius, config.window_dilation, config.attention,
                   config.replace_sparse, config.perception_3d, config.attention_logit_scale)

    def _insert_sparse(self, depth: torch.Tensor, sparse: torch.Tensor) -> torch.Tensor:
        return torch.where(sparse > 0, sparse, depth) if self.replace_sparse else depth

    def forward(self, guidance: torch.Tensor, depth: torch.Tensor, sparse: torch.Tensor,
                K: torch.Tensor) -> torch.Tensor:
        """All steps: (T, N, H, W, 1) depth after each step.

        The last step's new features would never be used, so (as in JAX, where XLA drops that dead code)
        it does not compute them, so each form's torch and JAX implementations do the same work.
        """
        x, depth, depths = guidance, self._insert_sparse(depth, sparse), []
        for t in range(self.steps):
            x, depth = self.step(x, depth, sparse, K, features=t < self.steps - 1)
            depths.append(depth)
        return torch.stack(depths)

    def neighbours(self, depth: torch.Tensor, K: torch.Tensor) -> tuple[Neighbours, torch.Tensor, torch.Tensor]:
        """(neighbours, positions (N, H, W, 3), scale (N, H, W, 1)) with e_ij = (positions_j - positions_i) * scale_i."""
        extent = float(self.radius * self.dilation)
        if self.perception_3d:
            points = backproject(depth, K)
            # Neighbour indices carry no gradient (as in JAX: integer top-k); values below do.
            with torch.no_grad():
                nbrs = window_topk_neighbours(points, depth > 0, self.k, self.radius, self.dilation)
            focal = 0.5 * (K[:, 0, 0] + K[:, 1, 1])
            return nbrs, points, focal.view(-1, 1, 1, 1) / (depth.clamp(min=DEPTH_EPS) * extent)
        n, height, width, _ = depth.shape
        v, u = torch.meshgrid(torch.arange(height, dtype=depth.dtype, device=depth.device),
                              torch.arange(width, dtype=depth.dtype, device=depth.device), indexing="ij")
        grid = torch.stack([u, v, torch.zeros_like(u)], dim=-1).expand(n, -1, -1, -1)
        nbrs = window_topk_neighbours(grid, torch.ones_like(depth), self.k, self.radius, self.dilation,
                                      raster_ties=True)
        return nbrs, grid, torch.full_like(depth, 1.0 / extent)

    def step(self, x: torch.Tensor, depth: torch.Tensor, sparse: torch.Tensor, K: torch.Tensor,
             features: bool = True) -> tuple[torch.Tensor | None, torch.Tensor]:
        """One step: (x (N, H, W, C), depth (N, H, W, 1)) -> (x', depth'); x' is None without `features`."""
        nbrs, points, scale = self.neighbours(depth, K)
        c = x.shape[-1]
        gathered = gather_neighbours(torch.cat([x, depth, points], dim=-1), nbrs.index)
        x_j, d_j, p_j = gathered[..., :c], gathered[..., c:c + 1], gathered[..., c + 1:]
        e = (p_j - points.unsqueeze(-2)) * scale.unsqueeze(-2)
        x_i = x.unsqueeze(-2).expand_as(x_j)
        zeros_e = torch.zeros_like(points)
        logits = None
        if self.psi is not None:
            self_logit = self.psi(torch.cat([x, x, zeros_e], dim=-1))
            edge_logit = self.psi(torch.cat([x_i, x_j, e], dim=-1))[..., 0]
            logits = torch.cat([self_logit, edge_logit], dim=-1)
        beta = self.weights(logits, nbrs.valid)
        x_new = None
        if features:
            phi_self = self.phi(torch.cat([x, torch.zeros_like(x), zeros_e], dim=-1))
            phi_edge = self.phi(torch.cat([x_i, x_j - x_i, e], dim=-1))
            x_new = self.mix(beta, phi_self, phi_edge)
        return x_new, self._insert_sparse(self.mix(beta, depth, d_j), sparse)

    def weights(self, logits: torch.Tensor | None, valid: torch.Tensor) -> torch.Tensor:
        """beta (N, H, W, 1 + k) over [self, neighbours]: softmax of logit_scale * logits over the valid slots, or
        uniform over them when attention is off (logits None)."""
        mask = torch.cat([torch.ones_like(valid[..., :1]), valid], dim=-1)
        if logits is None:
            return mask.float() / mask.float().sum(dim=-1, keepdim=True)
        return torch.softmax((self.logit_scale * logits).masked_fill(~mask, -torch.inf), dim=-1)

    @staticmethod
    def mix(beta: torch.Tensor, v_i: torch.Tensor, v_j: torch.Tensor) -> torch.Tensor:
        """beta_ii v_i + sum_j beta_ij v_j: beta (..., 1 + k), v_i (..., F), v_j (..., k, F) -> (..., F)."""
        return beta[..., :1] * v_i + (beta[..., 1:, None] * v_j).sum(dim=-2)
