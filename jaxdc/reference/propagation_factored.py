"""PyTorch twin of the JAX module's factored propagation step (`Propagation._step_efficient`): the same algorithm.

The per-edge reference (`jaxdc.reference.propagation`) runs the literal MLPs on every edge. This twin computes
the same values the way the JAX module does, so that a benchmark can tell the implementation's gain (same
algorithm, same FLOPs) from the algorithm's:
- the first layer of psi and phi acts on [x_i || y_ij || e_ij], so W [x_i; y; e] = W_a x_i + W_b y + W_e e:
  W_b x is projected once per pixel and gathered per edge (phi's y = x_j - x_i gives (W_a - W_b) x_i + W_b x_j),
  and a pixel's own terms (W_a x_i, and the self edges W [x_i; 0; 0] for phi, W [x_i; x_i; 0] for psi) are
  per-pixel projections;
- phi's last layer commutes with the beta-weighted sum (the betas sum to 1), so it runs once per pixel after
  the sum; only the middle layers run per edge.
It differs from the JAX module in one respect only: no row blocks (torch code holds the whole image's edge
tensors, as a PyTorch implementation written this way would). Same parameters as the per-edge reference
(`psi.first`, ... : `jaxdc.reference.convert` loads a Flax state into it) and the same neighbours.

Shapes: guidance (N, H, W, C), depth and sparse (N, H, W, 1) metres, K (N, 3, 3).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from jaxdc.reference.geometry import gather_neighbours
from jaxdc.reference.propagation import EdgeMLP, Propagation


def split_first(mlp: EdgeMLP, channels: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The first layer's weight by input block, torch layout (out, in): (W_a (h, C), W_b (h, C), W_e (h, 3))."""
    weight = mlp.first.weight
    return weight[:, :channels], weight[:, channels:2 * channels], weight[:, 2 * channels:]


class FactoredPropagation(Propagation):
    """T steps of attention propagation in the factored form; `forward`, `neighbours` from the per-edge module."""

    def step(self, x: torch.Tensor, depth: torch.Tensor, sparse: torch.Tensor, K: torch.Tensor,
             features: bool = True) -> tuple[torch.Tensor | None, torch.Tensor]:
        """One step: (x (N, H, W, C), depth (N, H, W, 1)) -> (x', depth'); x' is None without `features`."""
        nbrs, points, scale = self.neighbours(depth, K)
        c = x.shape[-1]
        phi_a, phi_b, phi_e = split_first(self.phi, c)
        # What a pixel contributes as a neighbour, one table gathered once: [W_b^phi x, (W_b^psi x,) depth, p].
        neighbour = [F.linear(x, phi_b)] if features else []
        if self.psi is not None:
            psi_a, psi_b, psi_e = split_first(self.psi, c)
            neighbour.append(F.linear(x, psi_b))
        widths = [t.shape[-1] for t in neighbour]
        gathered = gather_neighbours(torch.cat(neighbour + [depth, points], dim=-1), nbrs.index)
        gathered_w = list(torch.split(gathered[..., :sum(widths)], widths, dim=-1))
        d_j, p_j = gathered[..., sum(widths):sum(widths) + 1], gathered[..., sum(widths) + 1:]
        e = (p_j - points.unsqueeze(-2)) * scale.unsqueeze(-2)
        logits = None
        if self.psi is not None:
            bias = self.psi.first.bias
            edge_first = F.linear(x, psi_a, bias).unsqueeze(-2) + gathered_w[-1] + F.linear(e, psi_e)
            self_logit = self.psi.last(self.psi.hidden(F.linear(x, psi_a + psi_b, bias)))
            edge_logit = self.psi.last(self.psi.hidden(edge_first))[..., 0]
            logits = torch.cat([self_logit, edge_logit], dim=-1)
        beta = self.weights(logits, nbrs.valid)
        x_new = None
        if features:
            bias = self.phi.first.bias
            edge_hidden = self.phi.hidden(F.linear(x, phi_a - phi_b, bias).unsqueeze(-2) + gathered_w[0]
                                          + F.linear(e, phi_e))
            self_hidden = self.phi.hidden(F.linear(x, phi_a, bias))
            x_new = self.phi.last(self.mix(beta, self_hidden, edge_hidden))
        return x_new, self._insert_sparse(self.mix(beta, depth, d_j), sparse)
