"""A synthetic regression task that gives an untrained spinal SNN trained-like weights.

Quantisation is judged on networks whose activity and weight statistics look like a trained
policy's, not like a fresh initialisation. Until a behaviour-cloned policy is shipped, the
toolkit fits the spinal network to a fixed random teacher with the same surrogate-gradient
training the policy uses: the action at step ``t`` is ``tanh(2 P mean_{s<=t} LN(x_s))`` for
a fixed random projection ``P`` (so the integrator's memory is needed), with an L1 loss as
upstream.
"""

from __future__ import annotations

import numpy as np
import torch

from .latents import synthetic_latents
from .spinal import SpinalSNN

__all__ = ["fit_teacher", "teacher_actions"]


def teacher_actions(x: torch.Tensor, projection: torch.Tensor) -> torch.Tensor:
    xh = torch.nn.functional.layer_norm(x, (x.shape[-1],))
    steps = torch.arange(1, x.shape[1] + 1, dtype=x.dtype)[None, :, None]
    return torch.tanh(2 * (torch.cumsum(xh, 1) / steps) @ projection.T)


def fit_teacher(model: SpinalSNN, steps: int, seed: int, batch: int = 64,
                lr: float = 1e-3) -> list[float]:
    """Train ``model`` in place for ``steps`` Adam steps; returns the loss curve."""
    net = model.net
    rng = np.random.default_rng(seed)
    projection = torch.from_numpy(
        rng.standard_normal((net.d_out, net.d_in)) / np.sqrt(net.d_in)).float()
    opt = torch.optim.Adam(model.parameters(), lr)
    losses = []
    for step in range(steps):
        x = torch.from_numpy(synthetic_latents(batch, net.timesteps, net.d_in,
                                               seed * 1_000_003 + step + 1))
        model.reset_state()
        loss = (model(x) - teacher_actions(x, projection)).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    model.reset_state()
    return losses
