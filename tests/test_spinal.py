"""The float spinal SNN: equal to an snnTorch-built reference, strict upstream loading."""

from __future__ import annotations

import numpy as np
import pytest
import snntorch as snn
import torch
from snntorch import surrogate
from torch import nn

from quantize.spinal import UPSTREAM_PREFIX, SpinalSNN, build_model, load_state_dict_file
from spinal_hw.config import NetworkConfig
from spinal_hw.errors import CheckpointError

from .conftest import random_network


class SnnTorchReference(nn.Module):
    """The upstream spinal module written with snnTorch, stepped time-major as upstream."""

    def __init__(self, net: NetworkConfig):
        super().__init__()
        ln = (lambda n: nn.LayerNorm(n)) if net.layer_norm else (lambda n: nn.Identity())
        grad = surrogate.fast_sigmoid(slope=25)
        h = net.hidden
        self.net = net
        self.layer_norm1 = ln(net.d_in)
        self.fc1 = nn.Linear(net.d_in, h)
        self.lif_in = snn.Leaky(beta=torch.rand(h), threshold=torch.rand(h) + 0.1,
                                learn_beta=True, spike_grad=grad, reset_mechanism="subtract")
        self.mlp_resnet_blocks = nn.ModuleList()
        for _ in range(net.blocks):
            block = nn.Module()
            block.ffn = nn.Sequential(ln(h), nn.Linear(h, h), snn.Leaky(
                beta=torch.rand(h), threshold=1.0, spike_grad=grad, reset_mechanism="subtract"))
            self.mlp_resnet_blocks.append(block)
        self.layer_norm2 = ln(h)
        self.fc2 = nn.Linear(h, net.integrator)
        self.li_out = snn.Leaky(beta=torch.rand(()), threshold=1.0, learn_beta=True,
                                spike_grad=grad, reset_mechanism="none")
        self.fc3 = nn.Linear(net.integrator, net.d_out)
        with torch.no_grad():
            for m in self.modules():
                if isinstance(m, nn.Linear):
                    m.weight.mul_(3.0)
                if isinstance(m, nn.LayerNorm):
                    m.weight.uniform_(0.5, 1.5)
                    m.bias.uniform_(-0.2, 0.2)

    def forward(self, x):
        mem_in = self.lif_in.init_leaky()
        mem_blk = [b.ffn[2].init_leaky() for b in self.mlp_resnet_blocks]
        mem_out = self.li_out.init_leaky()
        actions, spikes = [], []
        for t in range(x.shape[1]):
            spk, mem_in = self.lif_in(self.fc1(self.layer_norm1(x[:, t])), mem_in)
            step_spk = [spk]
            y = spk
            for k, block in enumerate(self.mlp_resnet_blocks):
                ln, lin, lif = block.ffn
                spk, mem_blk[k] = lif(lin(ln(y)), mem_blk[k])
                step_spk.append(spk)
                y = y + spk if self.net.residual else spk
            _, mem_out = self.li_out(self.fc2(self.layer_norm2(y)), mem_out)
            actions.append(self.fc3(mem_out))
            spikes.append(step_spk)
        per_layer = [torch.stack([s[k] for s in spikes], 1) for k in range(len(spikes[0]))]
        return torch.stack(actions, 1), per_layer


@pytest.mark.parametrize("seed", range(12))
def test_float_model_equals_snntorch_reference(seed):
    rng = np.random.default_rng(seed)
    net = random_network(rng, timesteps=[1, 2, 4, 8][seed % 4])
    torch.manual_seed(seed)
    ref = SnnTorchReference(net)
    model = SpinalSNN.from_state_dict(ref.state_dict(), NetworkConfig(
        timesteps=net.timesteps, residual=net.residual), source="reference")
    assert model.net.layer_norm == net.layer_norm
    x = torch.randn(16, net.timesteps, net.d_in)
    with torch.no_grad():
        ref_actions, ref_spk = ref(x)
        trace = model.trace(x)
    assert torch.allclose(trace.actions, ref_actions, atol=1e-5, rtol=0)
    for ours, theirs in zip(trace.spk, ref_spk, strict=True):
        assert torch.equal(ours, theirs)
    assert sum(float(s.sum()) for s in trace.spk) > 0, "reference network never spiked"


def test_surrogate_gradient_equals_snntorch_fast_sigmoid():
    x = torch.linspace(-1, 1, 41, requires_grad=True)
    from quantize.spinal import spike_fn

    spike_fn(x).sum().backward()
    ours = x.grad.clone()
    x.grad = None
    surrogate.fast_sigmoid(slope=25)(x).sum().backward()
    assert torch.allclose(ours, x.grad)
    assert torch.equal(spike_fn(torch.tensor([0.0, 1e-7])), torch.tensor([0.0, 1.0]))


def test_beta_is_clamped_to_unit_interval():
    net = NetworkConfig(d_in=3, hidden=4, blocks=0, integrator=2, d_out=1, timesteps=3)
    model = build_model(net, 0)
    with torch.no_grad():
        model.lif_in.beta.fill_(1.7)
        model.lif_in.threshold.fill_(1e6)
        model.fc1.weight.zero_()
        model.fc1.bias.fill_(1.0)
        mem = model.trace(torch.zeros(1, 3, 3)).mem[0]
    assert torch.allclose(mem[0, :, 0], torch.tensor([1.0, 2.0, 3.0]))


def test_persistent_state_carries_membranes_across_calls():
    net = NetworkConfig(d_in=5, hidden=6, blocks=1, integrator=4, d_out=2, timesteps=2,
                        persistent_state=True)
    model = build_model(net, 1)
    x = torch.randn(3, 4, 5)
    with torch.no_grad():
        whole = model.trace(x).actions
        model.reset_state()
        first = model.trace(x[:, :2]).actions
        second = model.trace(x[:, 2:]).actions
        model.reset_state()
        fresh = model.trace(x[:, 2:]).actions
    assert torch.allclose(torch.cat([first, second], 1), whole, atol=1e-6)
    assert not torch.allclose(second, fresh)


def test_upstream_prefix_is_optional_and_other_tiers_are_ignored(tmp_path):
    net = NetworkConfig(d_in=7, hidden=9, blocks=2, integrator=5, d_out=3)
    model = build_model(net, 0)
    plain = model.state_dict()
    whole = {UPSTREAM_PREFIX + k: v for k, v in plain.items()}
    whole["edit_model.robot_state_encoder.weight_ih_l0"] = torch.zeros(3)
    path = tmp_path / "steps_10_pytorch_model.pt"
    torch.save(whole, path)
    for state in (plain, load_state_dict_file(path)):
        loaded = SpinalSNN.from_state_dict(state, NetworkConfig(), source="ckpt")
        assert (loaded.net.d_in, loaded.net.hidden, loaded.net.blocks) == (7, 9, 2)
        x = torch.randn(2, 4, 7)
        with torch.no_grad():
            assert torch.equal(loaded(x), model(x))


def _state():
    return build_model(NetworkConfig(d_in=4, hidden=6, blocks=1, integrator=5, d_out=2),
                       0).state_dict()


@pytest.mark.parametrize("mutate, message", [
    (lambda s: s.pop("fc2.bias"), "missing key 'fc2.bias'"),
    (lambda s: s.__setitem__("fc9.weight", torch.zeros(1)), "unexpected key 'fc9.weight'"),
    (lambda s: s.__setitem__("fc1.bias", torch.zeros(7)),
     r"key 'fc1.bias' has shape \[7\], expected \[6\]"),
    (lambda s: s["fc3.weight"].__setitem__((0, 0), float("nan")),
     "key 'fc3.weight' holds NaN or Inf"),
    (lambda s: s["lif_in.beta"].__setitem__(0, float("inf")), "key 'lif_in.beta' holds NaN"),
    (lambda s: s.__setitem__("li_out.reset_mechanism_val", torch.tensor(0)),
     "'li_out.reset_mechanism_val' is 0, expected 2"),
    (lambda s: s.__setitem__("mlp_resnet_blocks.2.ffn.1.weight", torch.zeros(6, 6)),
     r"mlp_resnet_blocks indices \[0, 2\]"),
])
def test_bad_checkpoints_name_the_key(mutate, message):
    state = _state()
    mutate(state)
    with pytest.raises(CheckpointError, match=message) as info:
        SpinalSNN.from_state_dict(state, NetworkConfig(), source="bad.pt")
    assert str(info.value).startswith("bad.pt: ")


def test_checkpoint_contradicting_config_is_an_error():
    from spinal_hw.errors import ConfigError

    with pytest.raises(ConfigError, match=r"network\.hidden is 8 in the config but 6 in bad\.pt"):
        SpinalSNN.from_state_dict(_state(), NetworkConfig(hidden=8), source="bad.pt")


def test_unreadable_checkpoint_file(tmp_path):
    path = tmp_path / "junk.pt"
    path.write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match=r"junk\.pt: not a readable torch state_dict"):
        load_state_dict_file(path)
    with pytest.raises(CheckpointError, match="no such checkpoint file"):
        load_state_dict_file(tmp_path / "absent.pt")
