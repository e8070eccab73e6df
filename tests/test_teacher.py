"""The synthetic teacher task: its target is tanh(2 P mean_{s<=t} LN(x_s)), and fitting the
spinal SNN to it lowers the loss, the same way for the same seed."""

from __future__ import annotations

import numpy as np
import torch

from quantize.latents import synthetic_latents
from quantize.spinal import build_model
from quantize.teacher import fit_teacher, teacher_actions
from spinal_hw.config import NetworkConfig

NET = NetworkConfig(d_in=6, hidden=12, blocks=1, integrator=12, d_out=3, timesteps=4,
                    residual=False, layer_norm=True, persistent_state=True)


def test_the_teachers_action_at_step_t_reads_the_mean_of_the_normalised_tokens_so_far():
    x = torch.from_numpy(synthetic_latents(2, 4, 6, 1))
    projection = torch.from_numpy(np.random.default_rng(0).standard_normal((3, 6))).float()
    out = teacher_actions(x, projection)
    assert out.shape == (2, 4, 3)
    for t in range(4):
        xh = torch.nn.functional.layer_norm(x[:, :t + 1], (6,))
        want = torch.tanh(2 * xh.mean(1) @ projection.T)
        torch.testing.assert_close(out[:, t], want)
    # Causal: a later token leaves the earlier steps' actions as they were.
    later = x.clone()
    later[:, 3] += 5.0
    torch.testing.assert_close(teacher_actions(later, projection)[:, :3], out[:, :3])


def test_fitting_lowers_the_loss_is_fixed_by_the_seed_and_leaves_no_state():
    model = build_model(NET, 0)
    losses = fit_teacher(model, 60, seed=3, lr=1e-2)
    assert len(losses) == 60
    assert np.mean(losses[-10:]) < 0.8 * np.mean(losses[:10])
    assert model._state is None
    again = build_model(NET, 0)
    assert fit_teacher(again, 60, seed=3, lr=1e-2) == losses
    for a, b in zip(model.parameters(), again.parameters(), strict=True):
        torch.testing.assert_close(a, b)


def test_each_step_trains_on_new_latents_and_another_seed_draws_others(monkeypatch):
    import quantize.teacher as teacher

    drawn = []

    def recording(n, steps, d_in, seed):
        drawn.append(seed)
        return synthetic_latents(n, steps, d_in, seed)

    monkeypatch.setattr(teacher, "synthetic_latents", recording)
    fit_teacher(build_model(NET, 0), 5, seed=3, batch=4)
    fit_teacher(build_model(NET, 0), 5, seed=4, batch=4)
    assert len(set(drawn)) == 10
