"""The layer-wise Q-Former: layer selection, upstream parameter names, attention math."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from neurovla_host.qformer import LayerwiseQFormer, parse_layer_range, select_layers
from spinal_hw.errors import InputError


def stack(n, b=2, length=5, hidden=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(b, length, hidden, generator=g) for _ in range(n)]


def test_layer_range_is_a_python_slice_over_the_hidden_state_stack():
    assert parse_layer_range("36:37", 37) == [36]
    assert parse_layer_range("-6:-1", 37) == [31, 32, 33, 34, 35]
    assert parse_layer_range("-1", 37) == [36]
    assert parse_layer_range("-2", 37) == [35]
    assert parse_layer_range(":", 4) == [0, 1, 2, 3]
    assert parse_layer_range("0:10:5", 37) == [0, 5]
    assert parse_layer_range(slice(1, 3), 5) == [1, 2]
    hs = stack(5)
    assert select_layers(hs, "-2:")[0] is hs[3]


@pytest.mark.parametrize("spec", ["36:37", "a:b", "1:2:3:4", ""])
def test_layer_range_that_selects_nothing_or_is_malformed_is_an_input_error(spec):
    with pytest.raises(InputError, match="layer range"):
        parse_layer_range(spec, 5)


def test_parameter_names_and_shapes_follow_upstream():
    q = LayerwiseQFormer(vlm_hidden=2048, width=768, num_queries=4, layers="-3:-1",
                         num_hidden_states=37)
    shapes = {k: tuple(v.shape) for k, v in q.state_dict().items()}
    block = {
        "norm1.weight": (768,), "norm1.bias": (768,),
        "cross_attn.in_proj_weight": (2304, 768), "cross_attn.in_proj_bias": (2304,),
        "cross_attn.out_proj.weight": (768, 768), "cross_attn.out_proj.bias": (768,),
        "norm2.weight": (768,), "norm2.bias": (768,),
        "mlp.0.weight": (3072, 768), "mlp.0.bias": (3072,),
        "mlp.2.weight": (768, 3072), "mlp.2.bias": (768,),
    }
    expected = {"proj.weight": (768, 2048), "proj.bias": (768,), "query_tokens": (4, 768)}
    for i in range(2):
        expected.update({f"layers.{i}.{k}": v for k, v in block.items()})
    assert shapes == expected
    assert q.layer_indices == [34, 35]
    assert q.layers[0].cross_attn.num_heads == 8


def test_output_is_k_tokens_and_reads_only_the_selected_layers():
    q = LayerwiseQFormer(vlm_hidden=12, width=16, num_queries=3, layers="-3:-1",
                         num_hidden_states=6, heads=2, seed=0).eval()
    hs = stack(6)
    out = q(hs)
    assert out.shape == (2, 3, 16)
    others = list(hs)
    others[0] = others[0] + 5.0
    others[5] = others[5] - 3.0  # '-3:-1' excludes the last state
    torch.testing.assert_close(q(others), out)
    chosen = list(hs)
    chosen[4] = chosen[4] + 1.0
    assert not torch.allclose(q(chosen), out)
    # the selected states alone are accepted too
    torch.testing.assert_close(q([hs[3], hs[4]]), out)
    with pytest.raises(InputError, match="expects 6 hidden states"):
        q(hs[:4])


def test_forward_equals_a_hand_computed_pre_ln_cross_attention():
    width, heads, k = 8, 2, 3
    q = LayerwiseQFormer(vlm_hidden=6, width=width, num_queries=k, layers="1:2",
                         num_hidden_states=2, heads=heads, seed=3).eval()
    with torch.no_grad():
        for p in q.parameters():  # non-trivial LN affine and biases
            p.add_(0.1 * torch.randn_like(p))
    h = torch.randn(2, 5, 6)
    blk = q.layers[0]
    mem = h @ q.proj.weight.T + q.proj.bias
    x = q.query_tokens.expand(2, -1, -1)
    n = F.layer_norm(x, (width,), blk.norm1.weight, blk.norm1.bias)
    wq, wk, wv = blk.cross_attn.in_proj_weight.chunk(3)
    bq, bk, bv = blk.cross_attn.in_proj_bias.chunk(3)
    d = width // heads

    def split(t):
        return t.view(2, -1, heads, d).transpose(1, 2)

    qq, kk, vv = split(n @ wq.T + bq), split(mem @ wk.T + bk), split(mem @ wv.T + bv)
    att = torch.softmax(qq @ kk.transpose(-1, -2) / d ** 0.5, dim=-1) @ vv
    att = att.transpose(1, 2).reshape(2, k, width)
    x = x + att @ blk.cross_attn.out_proj.weight.T + blk.cross_attn.out_proj.bias
    m = F.layer_norm(x, (width,), blk.norm2.weight, blk.norm2.bias)
    x = x + F.gelu(m @ blk.mlp[0].weight.T + blk.mlp[0].bias) @ blk.mlp[2].weight.T \
        + blk.mlp[2].bias
    torch.testing.assert_close(q([torch.zeros(2, 5, 6), h]), x, atol=1e-5, rtol=1e-5)


def test_padding_is_ignored_under_the_mask():
    q = LayerwiseQFormer(vlm_hidden=12, width=16, num_queries=2, layers=":",
                         num_hidden_states=3, heads=4, seed=1).eval()
    short = stack(3, b=1, length=4)
    padded = [torch.cat([h, 100 * torch.randn(1, 3, 12)], dim=1) for h in short]
    mask = torch.tensor([[1, 1, 1, 1, 0, 0, 0]])
    torch.testing.assert_close(q(padded, mask), q(short), atol=1e-5, rtol=1e-5)
    assert not torch.allclose(q(padded), q(short), atol=1e-3)


def test_same_seed_same_parameters_and_global_rng_untouched():
    state = torch.random.get_rng_state()
    a = LayerwiseQFormer(vlm_hidden=12, width=16, num_queries=2, layers="-1",
                         num_hidden_states=3, heads=2, seed=7)
    b = LayerwiseQFormer(vlm_hidden=12, width=16, num_queries=2, layers="-1",
                         num_hidden_states=3, heads=2, seed=7)
    c = LayerwiseQFormer(vlm_hidden=12, width=16, num_queries=2, layers="-1",
                         num_hidden_states=3, heads=2, seed=8)
    assert torch.equal(torch.random.get_rng_state(), state)
    for key, value in a.state_dict().items():
        assert torch.equal(value, b.state_dict()[key])
    assert not torch.equal(a.query_tokens, c.query_tokens)
