"""Fake quantisation for QAT: the forward is the integer datapath's (up to membrane rounding),
the gradient passes straight through, the export lands on the quantiser's grid, and a
QAT-trained policy quantises with better spike agreement than a float-trained one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from neurovla_host.cosim import calibrate
from neurovla_host.mapping import PolicyDataset
from neurovla_host.policy import build_policy, load_policy
from neurovla_host.replay import load_episodes, prepare_data
from neurovla_host.train import train
from quantize.fakequant import (
    FakeQuantSpinal,
    export_quantized,
    fake_quant_input,
    fake_quant_rows,
    folded_affine,
)
from quantize.golden import GoldenModel
from quantize.latents import synthetic_latents
from quantize.quantizer import float_layers, quantize_model
from quantize.report import quantization_report
from quantize.spinal import SpinalSNN, build_model
from spinal_hw.config import NetworkConfig, load_config
from spinal_hw.errors import ConfigError

from .conftest import CONFIGS, energise
from .test_train import SAMPLE, tiny_config


def _trained_like(seed=0, **net):
    fields = dict(d_in=24, hidden=40, blocks=2, integrator=16, d_out=5, timesteps=4,
                  layer_norm=True)
    fields.update(net)
    model = energise(build_model(NetworkConfig(**fields), seed), 2.0)
    with torch.no_grad():  # non-trivial LayerNorm affines, so the folds matter
        for m in model.modules():
            if isinstance(m, torch.nn.LayerNorm):
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
    return model


def test_rows_round_to_the_quantisers_grid_and_pass_the_gradient():
    w = torch.randn(6, 9, requires_grad=True)
    q = fake_quant_rows(w, 4)
    scale = w.detach().abs().amax(1, keepdim=True) / 7
    words = q.detach() / scale
    assert torch.allclose(words, words.round(), atol=1e-5)
    assert words.abs().max() <= 7 + 1e-5 and (words.abs().amax(1) > 7 - 1e-5).all()
    assert (q.detach() - w.detach()).abs().max() <= scale.max() / 2 + 1e-6
    q.sum().backward()
    assert torch.equal(w.grad, torch.ones_like(w))


def test_inputs_saturate_without_gradient_and_pass_it_inside():
    num = load_config(CONFIGS / "compact.yaml").numerics
    num = dataclasses.replace(num, input_clip_percentile=90.0)
    x = torch.randn(8, 4, 16, requires_grad=True)
    xq = fake_quant_input(x, num)
    clip = np.percentile(np.abs(x.detach().numpy()), 90.0)
    scale = clip / 127
    assert xq.detach().abs().max() <= 128 * scale + 1e-6
    xq.sum().backward()
    words = np.floor(x.detach().numpy().astype(np.float64) / scale + 0.5)
    inside = (words >= -128) & (words <= 127)
    assert 0 < (~inside).sum() < inside.sum()  # a 90th-percentile clip saturates some
    assert np.array_equal(x.grad.numpy(), inside.astype(np.float32))


def test_the_forward_tracks_the_golden_model_better_than_the_float_model():
    config = load_config(CONFIGS / "compact.yaml")
    model = _trained_like()
    config = config.with_network(model.net)
    x = synthetic_latents(128, 4, 24, 7)
    artifact = quantize_model(model, config, x)
    golden = GoldenModel(artifact)
    target = golden.dequantize_actions(golden(golden.quantize_input(x)[0]).actions_int)
    with torch.no_grad():
        fake = FakeQuantSpinal(model, config.numerics)(torch.from_numpy(x)).double().numpy()
        flt = model(torch.from_numpy(x)).double().numpy()
    err_fake, err_float = np.abs(fake - target).mean(), np.abs(flt - target).mean()
    assert err_fake < 0.5 * err_float, (err_fake, err_float)


def test_the_export_is_reproduced_exactly_by_the_quantiser():
    config = load_config(CONFIGS / "compact.yaml")
    model = _trained_like(seed=3, residual=True)
    config = config.with_network(model.net)
    exported = export_quantized(model, config.numerics)
    x = torch.from_numpy(synthetic_latents(16, 4, 24, 1))
    with torch.no_grad():
        # Same function as the original up to the weight rounding: no LayerNorm affine left.
        for ln in [exported.layer_norm1] + [b.ffn[0] for b in exported.mlp_resnet_blocks]:
            assert torch.equal(ln.weight, torch.ones_like(ln.weight))
            assert torch.equal(ln.bias, torch.zeros_like(ln.bias))
        w, _ = folded_affine(model.layer_norm1, model.fc1)
        assert torch.allclose(exported.fc1.weight, fake_quant_rows(w, 8), atol=1e-7)
    artifact = quantize_model(exported, config, x.numpy())
    for qlayer, flayer in zip(artifact.spiking_layers, float_layers(exported), strict=False):
        # Already on the grid: the words the quantiser computes are exact, not rounded.
        words = flayer.weight / (np.abs(flayer.weight).max(axis=1, keepdims=True) / 127)
        np.testing.assert_allclose(words, np.round(words), atol=1e-4)
        np.testing.assert_array_equal(qlayer.weight, np.round(words))
    model.reset_state()
    assert not torch.equal(exported.fc1.weight, model.fc1.weight)  # a copy, not in place


def test_persistent_state_is_refused():
    model = build_model(NetworkConfig(d_in=8, hidden=8, blocks=1, integrator=8, d_out=2,
                                      persistent_state=True), 0)
    with pytest.raises(ConfigError, match=r"network\.persistent_state must be false"):
        FakeQuantSpinal(model, load_config(None).numerics)


def _report(policy, config, dataset):
    """The quantisation report of the policy's spinal SNN on its own latents (as cosim)."""
    episodes = load_episodes(dataset, [0], policy, config, 300)
    latents = calibrate(policy, config, dataset, episodes)
    artifact = quantize_model(policy.spinal, config, latents)
    report, _ = quantization_report(policy.spinal, artifact, latents, "policy latents")
    return report


def test_qat_quantises_with_better_spike_agreement_than_float_training(tmp_path):
    config = tiny_config(steps=40)
    dataset = PolicyDataset(SAMPLE)
    policy = build_policy(config)
    data = (prepare_data(policy, dataset, [0, 1], config), None)
    reports = {}
    for qat in (False, True):
        cfg = dataclasses.replace(config, train=dataclasses.replace(config.train, qat=qat))
        train(cfg, dataset, tmp_path / str(qat), progress=False, data=data)
        reports[qat] = _report(load_policy(tmp_path / str(qat) / "policy.pt", cfg), cfg,
                               dataset)

    def mean(qat, key):
        return np.mean([layer[key] for layer in reports[qat]["layers"]])

    for qat in (False, True):  # every layer is active: agreement is not won by silence
        assert all(layer["firing_rate_float"] > 0.02 for layer in reports[qat]["layers"])
    assert mean(True, "spike_agreement") > mean(False, "spike_agreement"), reports
    assert mean(False, "spike_agreement") < 0.999, reports  # float training does flip spikes
    assert mean(True, "spike_agreement_end_to_end") > mean(False, "spike_agreement_end_to_end")
    assert reports[True]["actions"]["rmse"] < 0.5 * reports[False]["actions"]["rmse"]


def _tracking_errors(model):
    """Mean action error against the golden model of the fake-quantised forward and of the
    float model, on the compact numerics."""
    config = load_config(CONFIGS / "compact.yaml").with_network(model.net)
    x = synthetic_latents(128, 4, model.net.d_in, 7)
    golden = GoldenModel(quantize_model(model, config, x))
    target = golden.dequantize_actions(golden(golden.quantize_input(x)[0]).actions_int)
    with torch.no_grad():
        fake = FakeQuantSpinal(model, config.numerics)(torch.from_numpy(x)).double().numpy()
        flt = model(torch.from_numpy(x)).double().numpy()
    return np.abs(fake - target).mean(), np.abs(flt - target).mean()


@pytest.mark.parametrize("net", [dict(residual=True), dict(ln_eps=0.5),
                                 dict(residual=True, ln_eps=0.5)])
def test_the_forward_tracks_the_golden_model_on_residual_counts_and_a_large_eps(net):
    # the residual stream sums the spike planes (counts), and every LayerNorm of the folded
    # form normalises with the network's own eps, as the quantiser's E does
    err_fake, err_float = _tracking_errors(_trained_like(seed=5, **net))
    assert err_fake < 0.5 * err_float, (err_fake, err_float)


def test_a_per_neuron_integrator_decay_is_refused_for_qat():
    net = NetworkConfig(d_in=8, hidden=8, blocks=1, integrator=6, d_out=2)
    state = build_model(net, 0).state_dict()
    state["li_out.beta"] = torch.linspace(0.5, 0.9, 6)
    model = SpinalSNN.from_state_dict(state, net)
    with pytest.raises(ConfigError) as err:
        FakeQuantSpinal(model, load_config(None).numerics)
    assert str(err.value) == "li_out.beta must be a scalar to fold the integrator tail"


def test_persistent_state_is_refused_in_one_sentence():
    model = build_model(NetworkConfig(d_in=8, hidden=8, blocks=1, integrator=8, d_out=2,
                                      persistent_state=True), 0)
    with pytest.raises(ConfigError) as err:
        FakeQuantSpinal(model, load_config(None).numerics)
    assert str(err.value) == ("network.persistent_state must be false for quantisation-aware "
                              "training (each batch starts from zero membranes)")


def test_bfloat16_tensors_fake_quantise_onto_the_same_grid():
    # numpy holds no bfloat16: the values go through float64 (exact) and come back once
    # rounded to the tensor's own dtype
    torch.manual_seed(4)
    w = torch.randn(5, 7).to(torch.bfloat16)
    w64 = w.double().numpy()
    s = np.abs(w64).max(axis=1, keepdims=True) / 127
    expected = torch.from_numpy(np.floor(w64 / s + 0.5) * s).to(torch.bfloat16)
    got = fake_quant_rows(w, 8)
    assert got.dtype == torch.bfloat16 and torch.equal(got, expected)
    num = load_config(CONFIGS / "compact.yaml").numerics
    x = torch.randn(3, 4, 6).to(torch.bfloat16)
    x64 = x.double().numpy()
    scale = np.percentile(np.abs(x64), num.input_clip_percentile) / 127
    words = np.clip(np.floor(x64 / scale + 0.5), -128, 127)
    got = fake_quant_input(x, num)
    assert got.dtype == torch.bfloat16
    assert torch.equal(got, torch.from_numpy(words * scale).to(torch.bfloat16))
