"""Checkpoints in upstream's exact layout load, quantise, run and verify.

Every upstream tensor here comes from modules built the way upstream's constructors build
them (REFERENCE section 2; snnTorch's own ``snn.Leaky`` for the spinal network, plain torch
modules for the cerebellum and the Q-Former), written independently of the project's
modules, at reduced widths so that the tests are fast. The spinal network's forward passes
are snnTorch's: once as upstream's ``MLPResNet.forward`` applies it (every ``Leaky`` once
to the whole ``[B, K, H]`` current), once stepped token by token (the K tokens as K time
steps, the semantics of :class:`~quantize.spinal.SpinalSNN`).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import warnings

import numpy as np
import pytest
import snntorch as snn
import torch
from snntorch import surrogate
from torch import nn

from neurovla_host.cerebellum import GRU_GatedFiLModulator
from neurovla_host.policy import (
    LEGACY_KEYS,
    build_policy,
    load_policy,
    save_policy,
    upstream_key,
)
from neurovla_host.qformer import LayerwiseQFormer
from quantize.spinal import SpinalSNN, load_state_dict_file
from spinal_hw.cli import main
from spinal_hw.config import NetworkConfig, load_config
from spinal_hw.errors import CheckpointError

from .conftest import CONFIGS, ROOT

PREFIX = "action_model.model."
D_IN, HIDDEN, BLOCKS, D_OUT, K = 12, 16, 2, 7, 4


def cli(*args) -> int:
    return main([str(a) for a in args])


# -- the spinal network, as upstream's constructor builds it ---------------------------------
class UpstreamBlock(nn.Module):
    """``MLPResNetBlock(dim)``: LN, Linear, a per-neuron-beta ``Leaky`` (threshold 1.0)."""

    def __init__(self, dim: int):
        super().__init__()
        beta = torch.rand(dim)
        torch.rand(dim)  # upstream draws a threshold it never passes on
        self.ffn = nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, dim),
                                 snn.Leaky(beta=beta, init_hidden=True,
                                           spike_grad=surrogate.fast_sigmoid()))


class UpstreamMLPResNet(nn.Module):
    """``MLPResNet(num_blocks, input_dim, hidden_dim, output_dim)`` with snnTorch 1.0.0."""

    def __init__(self, num_blocks: int, input_dim: int, hidden_dim: int, output_dim: int):
        super().__init__()
        beta_in, thr_in = torch.rand(hidden_dim), torch.rand(hidden_dim)
        grad = surrogate.fast_sigmoid()
        beta_out = torch.rand(1)
        self.layer_norm1 = nn.LayerNorm(input_dim)
        self.fc1 = nn.Linear(input_dim, hidden_dim)
        self.lif_in = snn.Leaky(beta=beta_in, threshold=thr_in, learn_beta=True,
                                spike_grad=grad, init_hidden=True)
        self.mlp_resnet_blocks = nn.ModuleList(UpstreamBlock(hidden_dim)
                                               for _ in range(num_blocks))
        self.layer_norm2 = nn.LayerNorm(hidden_dim)
        self.fc2 = nn.Linear(hidden_dim, hidden_dim)
        self.li_out = snn.Leaky(beta=beta_out, threshold=1.0, learn_beta=True,
                                spike_grad=grad, reset_mechanism="none")
        self.fc3 = nn.Linear(hidden_dim, output_dim)

    def hidden_leakies(self) -> list[snn.Leaky]:
        return [self.lif_in] + [b.ffn[2] for b in self.mlp_resnet_blocks]

    def forward(self, x):
        """Upstream's forward: its per-call reset calls ``reset_state`` where snnTorch has
        one and otherwise only detaches the membranes (snnTorch 1.0.0 has none)."""
        for lif in [*self.hidden_leakies(), self.li_out]:
            if callable(getattr(lif, "reset_state", None)):
                lif.reset_state()
            else:
                lif.mem = lif.mem.detach()
        mem = self.li_out.init_leaky()
        y = self.lif_in(self.fc1(self.layer_norm1(x)))
        for block in self.mlp_resnet_blocks:
            y = block.ffn(y)
        _, mem = self.li_out(self.fc2(self.layer_norm2(y)), mem)
        return self.fc3(mem)

    def stepped(self, x):
        """The same layers from zero membranes, one token per snnTorch time step:
        ``(actions [B, K, d_out], spike counts [B, layers, K])``."""
        for lif in self.hidden_leakies():
            lif.reset_mem()
        mem = self.li_out.reset_mem()
        actions, counts = [], []
        for t in range(x.shape[1]):
            y = self.lif_in(self.fc1(self.layer_norm1(x[:, t])))
            step = [y.sum(-1)]
            for block in self.mlp_resnet_blocks:
                y = block.ffn(y)
                step.append(y.sum(-1))
            _, mem = self.li_out(self.fc2(self.layer_norm2(y)), mem)
            actions.append(self.fc3(mem))
            counts.append(torch.stack(step, 1))
        return torch.stack(actions, 1), torch.stack(counts, 2)


def upstream_spinal(seed: int) -> UpstreamMLPResNet:
    """Built by upstream's constructor, then moved off the initialisation the way training
    would (wider weights, non-trivial LayerNorm affines) so that every layer spikes."""
    torch.manual_seed(seed)
    net = UpstreamMLPResNet(BLOCKS, D_IN, HIDDEN, D_OUT)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, nn.Linear):
                m.weight.mul_(3.0)
            if isinstance(m, nn.LayerNorm):
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
        net.li_out.beta.fill_(0.8)
    return net.eval()


UPSTREAM_SHAPES = {  # REFERENCE section 2, at these widths
    "lif_in.beta": [HIDDEN], "lif_in.threshold": [HIDDEN],
    "mlp_resnet_blocks.0.ffn.2.beta": [HIDDEN], "mlp_resnet_blocks.0.ffn.2.threshold": [],
    "li_out.beta": [1], "li_out.threshold": [],
}


def small_config(tmp_path, timesteps: int = K):
    cfg = tmp_path / f"upstream_t{timesteps}.yaml"
    cfg.write_text((CONFIGS / "compact.yaml").read_text()
                   .replace("d_in: 64", f"d_in: {D_IN}").replace("hidden: 128", f"hidden: {HIDDEN}")
                   .replace("integrator: 128", f"integrator: {HIDDEN}")
                   .replace("timesteps: 4", f"timesteps: {timesteps}"))
    return cfg


@pytest.fixture(scope="module")
def spinal_flow(tmp_path_factory):
    """An upstream spinal module, its checkpoint under upstream's prefix, and artifacts of
    it quantised through the CLI for K time steps and for one."""
    d = tmp_path_factory.mktemp("upstream")
    up = upstream_spinal(0)
    torch.save({PREFIX + k: v for k, v in up.state_dict().items()},
               d / "steps_10_pytorch_model.pt")
    for t in (K, 1):
        assert cli("quantize", d / "steps_10_pytorch_model.pt", "--config",
                   small_config(d, t), "-o", d / f"art{t}") == 0
    x = np.random.default_rng(1).normal(size=(24, K, D_IN)).astype(np.float32)
    np.save(d / "x.npy", x)
    return d, up, x


def test_upstream_built_spinal_state_dict_has_the_reference_shapes(spinal_flow):
    d, up, _ = spinal_flow
    theirs = {k: list(v.shape) for k, v in up.state_dict().items()}
    for key, shape in UPSTREAM_SHAPES.items():
        assert theirs[key] == shape, key  # the premise: snnTorch builds these shapes
    net = NetworkConfig(d_in=D_IN, hidden=HIDDEN, blocks=BLOCKS, integrator=HIDDEN,
                        d_out=D_OUT)
    fresh = {k: list(v.shape) for k, v in SpinalSNN(net).state_dict().items()}
    assert fresh == theirs
    # the artifact's float model is written back in upstream's shapes too
    written = load_state_dict_file(d / f"art{K}" / "float" / "spinal.pt")
    assert {k: list(v.shape) for k, v in written.items()} == theirs
    for key, value in up.state_dict().items():
        assert torch.equal(written[key], value), key


def test_quantised_upstream_checkpoint_runs_float_like_snntorch_stepped(spinal_flow, capsys):
    d, up, x = spinal_flow
    assert cli("run", "--artifact", d / f"art{K}", "--backend", "float", "--latents",
               d / "x.npy", "-o", d / "float.npz") == 0
    with torch.no_grad():
        actions, counts = copy.deepcopy(up).stepped(torch.from_numpy(x))
    with np.load(d / "float.npz") as out:
        np.testing.assert_allclose(out["actions"], actions.double().numpy(), atol=1e-5, rtol=0)
        assert np.array_equal(out["spike_counts"], counts.numpy().astype(np.int64))
    assert (counts.sum(dim=(0, 2)) > 0).all(), "a layer of the upstream network never spiked"


def test_upstream_forward_is_one_step_per_token(spinal_flow):
    """Upstream's ``MLPResNet.forward`` on ``[B, K, D]`` is K independent one-step
    inferences: the float backend of a T = 1 artifact on the tokens one by one."""
    d, up, x = spinal_flow
    np.save(d / "tokens.npy", x.reshape(-1, 1, D_IN))
    assert cli("run", "--artifact", d / "art1", "--backend", "float", "--latents",
               d / "tokens.npy", "-o", d / "tokens.npz") == 0
    fresh = copy.deepcopy(up)
    with torch.no_grad():
        theirs = fresh(torch.from_numpy(x)).double().numpy()
        again = fresh(torch.from_numpy(x)).double().numpy()
        stepped, _ = copy.deepcopy(up).stepped(torch.from_numpy(x))
    with np.load(d / "tokens.npz") as out:
        np.testing.assert_allclose(out["actions"].reshape(theirs.shape), theirs, atol=1e-5,
                                   rtol=0)
    # Not the K-step semantics, and not reset between calls under snnTorch 1.0.0: the hidden
    # membranes of the first call carry into the second.
    assert not np.allclose(theirs, stepped.double().numpy(), atol=1e-3)
    assert not np.allclose(theirs, again, atol=1e-3)


def test_quantised_upstream_checkpoint_verifies_bit_exact_on_verilator(spinal_flow, capsys):
    d, _, _ = spinal_flow
    capsys.readouterr()
    code = cli("verify", "--artifact", d / f"art{K}", "--sim", "verilator", "--vectors", 6,
               "--json")
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out
    assert out["bit_exact"] and out["mismatches"] == 0 and out["cycle_model_exact"]


@pytest.mark.parametrize("variant", ["li_out.beta []", "block threshold [H]", "lif_in [] []"])
def test_every_decay_and_threshold_shape_loads_and_quantises(variant, spinal_flow, tmp_path):
    _, up, x = spinal_flow
    state = {k: v.clone() for k, v in up.state_dict().items()}
    if variant == "li_out.beta []":  # the project's older checkpoints
        state["li_out.beta"] = state["li_out.beta"].reshape(())
        kept = dict(UPSTREAM_SHAPES)
    elif variant == "block threshold [H]":
        for k in range(BLOCKS):
            state[f"mlp_resnet_blocks.{k}.ffn.2.threshold"] = torch.linspace(0.8, 1.2, HIDDEN)
        kept = {**UPSTREAM_SHAPES, "mlp_resnet_blocks.0.ffn.2.threshold": [HIDDEN]}
    else:
        state["lif_in.beta"], state["lif_in.threshold"] = torch.tensor(0.7), torch.tensor(0.4)
        kept = {**UPSTREAM_SHAPES, "lif_in.beta": [], "lif_in.threshold": []}
    model = SpinalSNN.from_state_dict(state, NetworkConfig(timesteps=K), source="v.pt")
    shapes = {k: list(v.shape) for k, v in model.state_dict().items()}
    assert {k: shapes[k] for k in kept} == kept
    # the same network as the one snnTorch runs with these tensors
    ref = copy.deepcopy(up)
    leakies = {"lif_in": ref.lif_in, "li_out": ref.li_out,
               **{f"mlp_resnet_blocks.{k}.ffn.2": b.ffn[2]
                  for k, b in enumerate(ref.mlp_resnet_blocks)}}
    for name, lif in leakies.items():
        for attr in ("beta", "threshold"):
            value = state[f"{name}.{attr}"]
            learnable = attr in lif._parameters
            setattr(lif, attr, nn.Parameter(value) if learnable else value)
    xs = torch.from_numpy(x[:8])
    with torch.no_grad():
        torch.testing.assert_close(model(xs), ref.stepped(xs)[0], atol=1e-5, rtol=0)
    torch.save(state, tmp_path / "v.pt")
    assert cli("quantize", tmp_path / "v.pt", "--config", small_config(tmp_path),
               "-o", tmp_path / "art") == 0


def test_a_decay_of_another_shape_is_named(spinal_flow):
    _, up, _ = spinal_flow
    state = dict(up.state_dict())
    state["li_out.beta"] = torch.rand(3)
    with pytest.raises(CheckpointError, match=r"^v\.pt: key 'li_out\.beta' has shape \[3\], "
                                              r"expected \[\], \[1\] or \[16\]$"):
        SpinalSNN.from_state_dict(state, NetworkConfig(), source="v.pt")


# -- torch.load's own warnings ------------------------------------------------------------
def test_torch_load_warnings_are_not_shown_and_errors_stay_one_line(spinal_flow, tmp_path,
                                                                    capsys):
    _, up, _ = spinal_flow
    state = {PREFIX + k: v for k, v in up.state_dict().items()}
    torch.save(state, tmp_path / "p3.pt", pickle_protocol=3)  # torch warns, then reads it
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loaded = load_state_dict_file(tmp_path / "p3.pt")
    assert caught == [] and loaded.keys() == state.keys()
    torch.save(state, tmp_path / "p4.pt", pickle_protocol=4)  # torch warns, then fails
    capsys.readouterr()
    assert cli("quantize", tmp_path / "p4.pt", "-o", tmp_path / "art") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith(f"spinal-hw quantize: error: {tmp_path / 'p4.pt'}: not a readable "
                          f"torch state_dict (UnpicklingError; pickle protocol 4"), err
    assert not (tmp_path / "art").exists()


# -- the cerebellum and the Q-Former, as upstream's constructors build them ------------------
class UpstreamGRUFiLM(nn.Module):
    """``GRU_GatedFiLModulator(action_hidden_dim, robot_state_dim, projector_hidden_dim,
    gru_hidden_dim=64)`` in plain torch, with its forward."""

    def __init__(self, action_hidden_dim: int, robot_state_dim: int,
                 projector_hidden_dim: int, gru_hidden_dim: int = 64):
        super().__init__()
        p = projector_hidden_dim
        self.robot_state_encoder = nn.GRU(input_size=robot_state_dim, hidden_size=gru_hidden_dim,
                                          num_layers=2, batch_first=True)
        self.action_pre_projector = nn.Sequential(nn.LayerNorm(action_hidden_dim),
                                                  nn.Linear(action_hidden_dim, p), nn.ReLU())
        self.robot_state_pre_projector = nn.Sequential(nn.LayerNorm(gru_hidden_dim),
                                                       nn.Linear(gru_hidden_dim, p), nn.ReLU())
        self.gate_projector = nn.Sequential(nn.Linear(p, p), nn.Sigmoid())
        self.gamma_projector = nn.Sequential(nn.LayerNorm(2 * p), nn.Linear(2 * p, p),
                                             nn.ReLU(), nn.Linear(p, action_hidden_dim))
        self.beta_projector = nn.Sequential(nn.LayerNorm(2 * p), nn.Linear(2 * p, p),
                                            nn.ReLU(), nn.Linear(p, action_hidden_dim))

    def forward(self, tokens, states):
        out, _ = self.robot_state_encoder(states)
        s = self.robot_state_pre_projector(out[:, -1])
        a = self.action_pre_projector(tokens.mean(dim=1))
        fused = torch.cat([a * self.gate_projector(s), s], dim=-1)
        gamma = self.gamma_projector(fused)[:, None]
        beta = self.beta_projector(fused)[:, None]
        return tokens * (1 + gamma) + beta


def upstream_cerebellum(seed: int, width: int, state_dim: int, proj: int) -> UpstreamGRUFiLM:
    torch.manual_seed(seed)
    m = UpstreamGRUFiLM(action_hidden_dim=width, robot_state_dim=state_dim,
                        projector_hidden_dim=proj)
    with torch.no_grad():  # LayerNorm affines off their identity initialisation
        for p in m.parameters():
            p.add_(0.1 * torch.randn(p.shape))
    return m.eval()


class UpstreamCrossAttention(nn.Module):
    def __init__(self, hidden_dim: int, num_heads: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.norm1 = nn.LayerNorm(hidden_dim)
        self.cross_attn = nn.MultiheadAttention(embed_dim=hidden_dim, num_heads=num_heads,
                                                batch_first=True, dropout=0.1)
        self.norm2 = nn.LayerNorm(hidden_dim)
        self.mlp = nn.Sequential(nn.Linear(hidden_dim, int(hidden_dim * mlp_ratio)), nn.GELU(),
                                 nn.Linear(int(hidden_dim * mlp_ratio), hidden_dim))
        self.dropout = nn.Dropout(0.1)

    def forward(self, query, kv):
        query = query + self.cross_attn(self.norm1(query), kv, kv)[0]
        return query + self.dropout(self.mlp(self.norm2(query)))


class UpstreamQFormer(nn.Module):
    """``LayerwiseQFormer(input_hidden_dim, output_hidden_dim, num_query_tokens, num_layers,
    num_heads)`` in plain torch, with its forward (no mask)."""

    def __init__(self, input_hidden_dim: int, output_hidden_dim: int, num_query_tokens: int,
                 num_layers: int, num_heads: int):
        super().__init__()
        self.proj = nn.Linear(input_hidden_dim, output_hidden_dim)
        self.query_tokens = nn.Parameter(torch.randn(num_query_tokens, output_hidden_dim))
        self.layers = nn.ModuleList(UpstreamCrossAttention(output_hidden_dim, num_heads)
                                    for _ in range(num_layers))

    def forward(self, hidden_states):
        query = self.query_tokens.unsqueeze(0).expand(hidden_states[0].shape[0], -1, -1)
        for layer, h in zip(self.layers, hidden_states, strict=True):
            query = layer(query, self.proj(h))
        return query


def upstream_qformer(seed: int, vlm_hidden: int, width: int, queries: int, layers: int,
                     heads: int) -> UpstreamQFormer:
    torch.manual_seed(seed)
    m = UpstreamQFormer(vlm_hidden, width, queries, layers, heads)
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.1 * torch.randn(p.shape))
    return m.eval()


def test_upstream_cerebellum_loads_strictly_and_computes_the_same():
    up = upstream_cerebellum(0, width=24, state_dim=8, proj=16)
    ours = GRU_GatedFiLModulator(d_state=8, width=24, gru_hidden=64, gru_layers=2, fuse=16,
                                 head=16, seed=5)
    assert list(ours.state_dict()) == list(up.state_dict())
    assert len(up.state_dict()) == 30
    ours.load_state_dict(up.state_dict(), strict=True)
    tokens, states = torch.randn(3, K, 24), torch.randn(3, 16, 8)
    with torch.no_grad():
        torch.testing.assert_close(ours(tokens, states), up(tokens, states), atol=1e-6, rtol=0)


def test_upstream_qformer_loads_strictly_and_computes_the_same():
    up = upstream_qformer(0, vlm_hidden=20, width=24, queries=K, layers=2, heads=4)
    ours = LayerwiseQFormer(vlm_hidden=20, width=24, num_queries=K, layers="-2:",
                            num_hidden_states=5, heads=4, seed=3).eval()
    assert list(ours.state_dict()) == list(up.state_dict())
    ours.load_state_dict(up.state_dict(), strict=True)
    hidden = [torch.randn(2, 9, 20) for _ in range(5)]
    with torch.no_grad():
        torch.testing.assert_close(ours(hidden), up(hidden[-2:]), atol=1e-6, rtol=0)


# -- whole-policy checkpoints -------------------------------------------------------------
@pytest.fixture(scope="module")
def policy_config():
    base = load_config(CONFIGS / "compact.yaml")
    net = dataclasses.replace(base.network, d_in=D_IN, hidden=HIDDEN, integrator=HIDDEN)
    pol = dataclasses.replace(base.policy, state_dim=8, fuse=16, head=16, qformer_heads=4)
    return dataclasses.replace(base, network=net, policy=pol)


def upstream_policy_state(config, vlm_hidden: int, qformer_layers: int, qwen: dict):
    """A whole-policy state_dict in upstream's layout (``NeuroVLA`` framework module)."""
    pol = config.policy
    parts = {
        "layer_qformer.": upstream_qformer(1, vlm_hidden, D_IN, K, qformer_layers,
                                           pol.qformer_heads),
        "edit_model.": upstream_cerebellum(2, D_IN, pol.state_dim, pol.fuse),
        PREFIX: upstream_spinal(3),
    }
    state = {f"qwen_vl_interface.{k}": v for k, v in qwen.items()}
    for prefix, module in parts.items():
        state.update({prefix + k: v for k, v in module.state_dict().items()})
    return state, parts


def test_whole_upstream_policy_loads_with_one_line_about_the_skipped_vlm(policy_config,
                                                                        tmp_path):
    qwen = {"model.language_model.embed_tokens.weight": torch.randn(10, 4),
            "model.visual.patch_embed.proj.weight": torch.randn(4, 3),
            "lm_head.weight": torch.randn(10, 4)}
    layers = len(build_policy(policy_config).layer_qformer.layer_indices)
    state, parts = upstream_policy_state(policy_config, policy_config.policy.cortex_hidden,
                                         layers, qwen)
    torch.save(state, tmp_path / "steps_10_pytorch_model.pt")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        policy = load_policy(tmp_path / "steps_10_pytorch_model.pt", policy_config)
    assert len(caught) == 1
    line = str(caught[0].message)
    assert "\n" not in line
    assert line == (f"{tmp_path / 'steps_10_pytorch_model.pt'}: skipped 3 "
                    f"'qwen_vl_interface.*' tensors (upstream's Qwen2.5-VL): this policy's "
                    f"cortex is the built-in encoder, which keeps its seeded weights")
    seeded = build_policy(policy_config).state_dict()
    for key, value in policy.state_dict().items():
        expected = state.get(key, seeded.get(key))
        assert torch.equal(value, expected), key
    tokens, states = torch.randn(2, K, D_IN), torch.randn(2, 16, 8)
    with torch.no_grad():
        torch.testing.assert_close(policy.edit_model(tokens, states),
                                   parts["edit_model."](tokens, states), atol=1e-6, rtol=0)
        torch.testing.assert_close(policy.spinal(tokens), parts[PREFIX].stepped(tokens)[0],
                                   atol=1e-5, rtol=0)
    # save_policy writes upstream's names: the same keys but the VLM's
    save_policy(policy, tmp_path / "policy.pt")
    written = set(load_state_dict_file(tmp_path / "policy.pt"))
    assert {k for k in state if not k.startswith("qwen_vl_interface.")} <= written
    assert all(k.split(".")[0] in ("backbone", "layer_qformer", "edit_model", "action_model")
               for k in written)
    # and the spinal part of the upstream file quantises as it is
    cfg = small_config(tmp_path)
    assert cli("quantize", tmp_path / "steps_10_pytorch_model.pt", "--config", cfg, "-o",
               tmp_path / "art") == 0


def test_whole_upstream_policy_loads_into_the_qwen_adapter(policy_config, tmp_path):
    from transformers import Qwen2_5_VLConfig, Qwen2_5_VLForConditionalGeneration

    from neurovla_host.cortex import QwenVLBackbone

    def tiny_qwen(seed):
        cfg = Qwen2_5_VLConfig(
            text_config=dict(vocab_size=300, hidden_size=32, intermediate_size=64,
                             num_hidden_layers=2, num_attention_heads=4,
                             num_key_value_heads=2, max_position_embeddings=256,
                             pad_token_id=0,
                             rope_parameters={"rope_type": "default", "rope_theta": 10000.0,
                                              "mrope_section": [1, 1, 2]}),
            vision_config=dict(depth=1, hidden_size=16, intermediate_size=32, num_heads=2,
                               patch_size=14, spatial_merge_size=2, temporal_patch_size=2,
                               out_hidden_size=32, fullatt_block_indexes=[0], window_size=112),
            image_token_id=290, video_token_id=291, vision_start_token_id=292,
            vision_end_token_id=293)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            return Qwen2_5_VLForConditionalGeneration(cfg).eval()

    trained = QwenVLBackbone(tiny_qwen(0), image_size=56)
    layers = len(range(trained.num_hidden_states)[slice(-1, None)])
    assert policy_config.policy.qformer_layers == "-1:"
    state, _ = upstream_policy_state(policy_config, trained.hidden_size, layers,
                                     {k: v for k, v in trained.state_dict().items()})
    torch.save(state, tmp_path / "whole.pt")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing is skipped: no warning
        policy = load_policy(tmp_path / "whole.pt", policy_config,
                             QwenVLBackbone(tiny_qwen(1), image_size=56))
    assert policy.uses_qwen and "backbone" not in policy._modules
    loaded = policy.state_dict()
    assert loaded.keys() == state.keys()
    for key, value in state.items():
        assert torch.equal(loaded[key], value), key


# -- the project's older checkpoints ----------------------------------------------------------
# spinal_hw/policies/compact.pt's last-pass actions on the inputs below, computed by the code before
# the tiers took upstream's names (the file holds the older names and li_out.beta as []).
COMPACT_ACTIONS = [
    -0.405945, 0.384036, 0.003973, -0.980499, -0.970369, -0.003805, 0.941448,
    -0.432393, 0.209233, 0.003915, -0.998224, -0.994026, -0.006724, 0.979193,
    -0.433909, 0.178103, 0.021583, -1.053460, -1.063319, -0.001648, 1.038215,
    -0.673650, 0.782450, -0.012573, -1.021329, -1.018513, -0.005139, 1.013266,
]


def _compact_actions(policy, config):
    g = torch.Generator().manual_seed(0)
    images = torch.rand(1, 3, config.policy.image_size, config.policy.image_size, generator=g)
    history = torch.randn(1, config.policy.history, config.policy.state_dim, generator=g)
    with torch.no_grad():
        return policy.act(policy.cortex(images, ["pick up the cube"]), history).actions[-1]


def test_the_committed_older_policy_loads_with_identical_outputs(tmp_path):
    config = load_config(CONFIGS / "compact.yaml")
    path = ROOT / "spinal_hw" / "policies" / "compact.pt"
    old = torch.load(path, weights_only=True)
    assert any(k.startswith(tuple(LEGACY_KEYS)) for k in old), "no longer an old-layout file"
    assert old["action_model.model.li_out.beta"].shape == ()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy = load_policy(path, config)
    loaded = policy.state_dict()
    assert len(loaded) == len(old)
    for key, value in old.items():
        assert torch.equal(loaded[upstream_key(key)].reshape(value.shape), value), key
    assert loaded["action_model.model.li_out.beta"].shape == (1,)
    actions = _compact_actions(policy, config)
    torch.testing.assert_close(actions.flatten(), torch.tensor(COMPACT_ACTIONS), atol=2e-5,
                               rtol=0)
    save_policy(policy, tmp_path / "upstream_names.pt")
    again = load_policy(tmp_path / "upstream_names.pt", config)
    assert torch.equal(_compact_actions(again, config), actions)


def test_an_old_and_an_upstream_name_of_one_tensor_is_refused(policy_config, tmp_path):
    state = build_policy(policy_config).state_dict()
    state["cerebellum.gate.weight"] = state["edit_model.gate_projector.0.weight"].clone()
    torch.save(state, tmp_path / "both.pt")
    with pytest.raises(CheckpointError, match=r"both\.pt: keys 'edit_model\.gate_projector\.0"
                                              r"\.weight' and 'cerebellum\.gate\.weight' name "
                                              r"the same tensor"):
        load_policy(tmp_path / "both.pt", policy_config)
