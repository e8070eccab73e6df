"""The whole policy: one config sizes all four tiers, its checkpoint keeps upstream's spinal
prefix (so it quantises as is), and a checkpoint that does not fit the config is named."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from neurovla_host.policy import build_policy, load_policy, save_policy
from quantize.spinal import SpinalSNN, load_state_dict_file
from spinal_hw.config import load_config
from spinal_hw.errors import CheckpointError

from .conftest import CONFIGS


@pytest.fixture(scope="module")
def config():
    return load_config(CONFIGS / "compact.yaml")


def test_tiers_are_sized_by_the_config(config):
    policy = build_policy(config)
    tokens = policy.cortex(torch.rand(2, 3, 48, 80), ["pick", "place the cup"])
    net = config.network
    assert tokens.shape == (2, net.timesteps, net.d_in)
    refined = policy.act(tokens, torch.zeros(2, config.policy.history, config.policy.state_dim))
    assert len(refined.actions) == config.policy.passes
    assert refined.actions[-1].shape == (2, net.timesteps, net.d_out)
    prefixes = {k.split(".")[0] for k in policy.state_dict()}
    assert prefixes == {"backbone", "layer_qformer", "edit_model", "action_model"}


def test_checkpoint_round_trip_and_the_spinal_part_loads_alone(config, tmp_path):
    policy = build_policy(config)
    save_policy(policy, tmp_path / "p.pt")
    again = load_policy(tmp_path / "p.pt", config)
    x = torch.randn(3, config.network.timesteps, config.network.d_in)
    assert torch.equal(policy.spinal(x), again.spinal(x))
    # The quantiser's loader takes the spinal SNN out of a whole-policy checkpoint.
    spinal = SpinalSNN.from_state_dict(load_state_dict_file(tmp_path / "p.pt"), config.network)
    assert torch.equal(spinal(x), policy.spinal(x))


def test_seed_changes_every_tier(config):
    a = build_policy(config).state_dict()
    other = dataclasses.replace(config, policy=dataclasses.replace(config.policy, seed=5))
    b = build_policy(other).state_dict()
    for prefix in ("backbone.patch_embed.weight", "layer_qformer.query_tokens",
                   "edit_model.gate_projector.0.weight", "action_model.model.fc1.weight"):
        assert not torch.equal(a[prefix], b[prefix]), prefix


def test_a_checkpoint_of_another_size_names_the_key(config, tmp_path):
    save_policy(build_policy(config), tmp_path / "p.pt")
    wider = dataclasses.replace(config, policy=dataclasses.replace(config.policy, gru_hidden=32))
    with pytest.raises(CheckpointError, match=r"p\.pt: key 'edit_model\.robot_state_encoder\."
                                              r"weight_ih_l0' has shape \[192, 14\], the "
                                              r"config needs \[96, 14\]"):
        load_policy(tmp_path / "p.pt", wider)
    state = torch.load(tmp_path / "p.pt")
    del state["layer_qformer.query_tokens"]
    torch.save(state, tmp_path / "q.pt")
    with pytest.raises(CheckpointError, match=r"q\.pt: missing key 'layer_qformer\.query_tokens'"):
        load_policy(tmp_path / "q.pt", config)


@pytest.mark.parametrize("spec, said", [
    ("5:2", "layer range '5:2' selects no layer of 3 hidden states"),
    ("a:b", "layer range 'a:b' is not a python slice like '36:37' or '-6:-1'")])
def test_a_qformer_range_the_cortex_lacks_names_the_key(config, spec, said):
    """`policy.qformer_layers: '5:2'` (the compact cortex has 3 hidden states) was refused
    as "layer range '5:2' selects no layer of 3 hidden states", naming no key of the
    config. The key is named; the range is the config's, checked against the backbone."""
    from spinal_hw.errors import ConfigError

    bad = dataclasses.replace(config, policy=dataclasses.replace(config.policy,
                                                                 qformer_layers=spec))
    with pytest.raises(ConfigError) as info:
        build_policy(bad)
    assert str(info.value) == f"policy.qformer_layers: {said}"
