"""The cerebellum: GRU + gated FiLM against a hand computation, and refinement write-back."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from neurovla_host.cerebellum import GRU_GatedFiLModulator, StateWriteBack, refine
from spinal_hw.errors import InputError

SMALL = dict(d_state=5, width=12, gru_hidden=6, gru_layers=2, fuse=7, head=9)


def perturbed(model, seed=0):
    """Non-trivial LayerNorm affines so that a missing affine cannot pass unnoticed."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.2 * torch.randn(p.shape, generator=g))
    return model


def hand_gru(gru, x):
    """torch.nn.GRU's equations written out; returns the last layer's last output."""
    seq = x
    for layer in range(gru.num_layers):
        w_ih, w_hh = getattr(gru, f"weight_ih_l{layer}"), getattr(gru, f"weight_hh_l{layer}")
        b_ih, b_hh = getattr(gru, f"bias_ih_l{layer}"), getattr(gru, f"bias_hh_l{layer}")
        h = torch.zeros(x.shape[0], gru.hidden_size)
        outs = []
        for t in range(seq.shape[1]):
            gi, gh = seq[:, t] @ w_ih.T + b_ih, h @ w_hh.T + b_hh
            ir, iz, inn = gi.chunk(3, dim=-1)
            hr, hz, hn = gh.chunk(3, dim=-1)
            r, z = torch.sigmoid(ir + hr), torch.sigmoid(iz + hz)
            n = torch.tanh(inn + r * hn)
            h = (1 - z) * n + z * h
            outs.append(h)
        seq = torch.stack(outs, dim=1)
    return seq[:, -1]


def lin(x, m):
    return x @ m.weight.T + m.bias


def ln(x, m):
    return F.layer_norm(x, m.normalized_shape, m.weight, m.bias, m.eps)


def test_upstream_widths_give_the_upstream_parameter_count():
    m = GRU_GatedFiLModulator()
    assert sum(p.numel() for p in m.parameters()) == 979_584  # "about 0.98 M"
    shapes = {k: tuple(v.shape) for k, v in m.state_dict().items()}
    assert shapes["robot_state_encoder.weight_ih_l0"] == (192, 8)
    assert shapes["robot_state_encoder.weight_hh_l1"] == (192, 64)
    assert shapes["action_pre_projector.1.weight"] == (256, 768)
    assert shapes["robot_state_pre_projector.1.weight"] == (256, 64)
    assert shapes["gate_projector.0.weight"] == (256, 256)
    for head in ("gamma_projector", "beta_projector"):
        assert shapes[f"{head}.0.weight"] == (512,)
        assert shapes[f"{head}.1.weight"] == (256, 512)
        assert shapes[f"{head}.3.weight"] == (768, 256)


def test_gated_film_equals_a_hand_computation():
    m = perturbed(GRU_GatedFiLModulator(**SMALL, seed=0))
    tokens, hist = torch.randn(3, 4, 12), torch.randn(3, 16, 5)
    g = hand_gru(m.robot_state_encoder, hist)
    state = m.robot_state_pre_projector
    s = torch.relu(lin(ln(g, state[0]), state[1]))
    action = m.action_pre_projector
    a = torch.relu(lin(ln(tokens.mean(1), action[0]), action[1]))
    gate = torch.sigmoid(lin(s, m.gate_projector[0]))
    fused = torch.cat([a * gate, s], dim=-1)

    def head(h):
        return lin(torch.relu(lin(ln(fused, h[0]), h[1])), h[3])

    gamma, beta = head(m.gamma_projector), head(m.beta_projector)
    expected = tokens * (1 + gamma[:, None]) + beta[:, None]
    torch.testing.assert_close(m(tokens, hist), expected, atol=1e-5, rtol=1e-5)


def test_closed_gate_blocks_the_action_path_and_zero_heads_are_identity():
    m = perturbed(GRU_GatedFiLModulator(**SMALL, seed=1))
    tokens, hist = torch.randn(2, 4, 12), torch.randn(2, 16, 5)
    with torch.no_grad():
        # sigmoid -> 0: the tokens no longer steer gamma and beta
        m.gate_projector[0].weight.zero_()
        m.gate_projector[0].bias.fill_(-1e4)
    g1, b1 = m.film(tokens, hist)
    g2, b2 = m.film(tokens + torch.randn(2, 1, 12), hist)
    torch.testing.assert_close(g1, g2)
    torch.testing.assert_close(b1, b2)
    with torch.no_grad():
        for h in (m.gamma_projector, m.beta_projector):
            h[3].weight.zero_()
            h[3].bias.zero_()
    torch.testing.assert_close(m(tokens, hist), tokens)


def test_state_history_shape_is_checked():
    m = GRU_GatedFiLModulator(**SMALL)
    with pytest.raises(InputError, match=r"state history must be \[2, H, 5\]"):
        m(torch.randn(2, 4, 12), torch.randn(2, 16, 8))
    with pytest.raises(InputError, match=r"tokens must be \[B, K, 12\]"):
        m(torch.randn(2, 4, 10), torch.randn(2, 16, 5))


def test_refinement_writes_the_first_pass_actions_into_the_history():
    torch.manual_seed(0)
    m = GRU_GatedFiLModulator(d_state=8, width=12, gru_hidden=6, fuse=7, head=9)
    proj = torch.randn(12, 7)
    seen = []

    def spinal(x):
        seen.append(x)
        return torch.tanh(x @ proj)

    tokens, hist = torch.randn(2, 4, 12), torch.randn(2, 16, 8)
    out = refine(m, spinal, tokens, hist)
    assert len(out.actions) == 2 and out.all_actions.shape == (2, 8, 7)
    assert [t is s for t, s in zip(out.tokens, seen, strict=True)] == [True, True]
    torch.testing.assert_close(out.actions[1], spinal(m(tokens, out.histories[1])))
    assert out.histories[0] is hist
    h2, a1 = out.histories[1], out.actions[0]
    assert h2.shape == hist.shape
    # rolled: the 12 newest recorded states move to the front ...
    torch.testing.assert_close(h2[:, :12], hist[:, 4:])
    # ... and the 4 predicted states integrate the delta eef actions from the newest state
    last = hist[:, -1]
    for k in range(4):
        torch.testing.assert_close(h2[:, 12 + k, :6], last[:, :6] + a1[:, : k + 1, :6].sum(1))
        torch.testing.assert_close(h2[:, 12 + k, 6:], last[:, 6:])  # gripper held
    assert not torch.allclose(out.actions[0], out.actions[1])


def test_write_back_pairs_scale_and_short_history():
    wb = StateWriteBack(state_dims=(1,), action_dims=(6,), scale=(0.5,))
    hist = torch.zeros(1, 2, 3)
    actions = torch.zeros(1, 3, 7)
    actions[0, :, 6] = torch.tensor([1.0, 2.0, 4.0])
    new = wb(hist, actions)  # K = 3 > H = 2: the last two predicted states remain
    assert new.shape == (1, 2, 3)
    torch.testing.assert_close(new[0, :, 1], torch.tensor([1.5, 3.5]))
    torch.testing.assert_close(new[0, :, [0, 2]], torch.zeros(2, 2))
    with pytest.raises(InputError, match="must pair up"):
        StateWriteBack(state_dims=(0, 1), action_dims=(0,))
    with pytest.raises(InputError, match=r"state index 5 is outside 0\.\.2"):
        StateWriteBack(state_dims=(5,), action_dims=(0,))(hist, actions)
    with pytest.raises(InputError, match="at least one pass"):
        refine(GRU_GatedFiLModulator(**SMALL), lambda x: x, torch.zeros(1, 2, 12),
               torch.zeros(1, 3, 5), passes=0)


def test_an_upstream_shaped_state_dict_loads_strictly():
    saved = GRU_GatedFiLModulator(seed=1).state_dict()
    fresh = GRU_GatedFiLModulator(seed=2)
    fresh.load_state_dict(saved, strict=True)
    tokens, history = torch.randn(2, 4, 768), torch.randn(2, 16, 8)
    torch.testing.assert_close(fresh(tokens, history),
                               GRU_GatedFiLModulator(seed=1)(tokens, history))
