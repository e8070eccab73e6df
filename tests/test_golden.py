"""Golden model == torch emulation, bit for bit, in spikes, membranes and outputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from neurovla_host.latents import synthetic_latents
from quantize.artifact import Artifact
from quantize.emulate import EmulatedSpinalSNN
from quantize.golden import GoldenModel
from spinal_hw.config import NetworkConfig, load_config
from spinal_hw.errors import InputError

from .conftest import CONFIGS, quantised, random_network, saturating


def assert_bit_exact(artifact: Artifact, latents: np.ndarray) -> dict:
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(latents)
    res = golden(xq)
    emu = EmulatedSpinalSNN(artifact)(torch.from_numpy(xq))
    as_int = lambda t: t.numpy().astype(np.int64)  # noqa: E731
    assert np.array_equal(as_int(emu["actions_int"]), res.actions_int)
    spiking = [r for r in res.layers if r.spk is not None]
    assert len(spiking) == len(emu["spk"])
    for ours, theirs in zip(spiking, emu["spk"], strict=True):
        assert np.array_equal(as_int(theirs), ours.spk), ours.name
    for ours, theirs in zip(res.layers, emu["mem"], strict=True):
        assert np.array_equal(as_int(theirs), ours.mem), ours.name
    assert [r.sat_z for r in res.layers] == emu["sat_z"]
    assert [r.sat_mem for r in res.layers] == emu["sat_mem"]
    assert res.sat_out == emu["sat_out"]
    return {"rates": [float(r.spk.mean()) for r in spiking],
            "sat": sum(r.sat_z + r.sat_mem for r in res.layers) + res.sat_out}


CASES = [(t, residual, ln) for t in (1, 2, 4, 8) for residual in (False, True)
         for ln in (False, True)]


@pytest.mark.parametrize("steps, residual, layer_norm", CASES)
def test_golden_equals_emulation_on_random_reduced_networks(steps, residual, layer_norm):
    seed = 1000 + CASES.index((steps, residual, layer_norm))
    rng = np.random.default_rng(seed)
    net = random_network(rng, timesteps=steps, residual=residual, layer_norm=layer_norm,
                         blocks=int(rng.integers(1, 4)))
    _, artifact = quantised(net, seed)
    latents = synthetic_latents(1000, steps, net.d_in, seed + 1)
    stats = assert_bit_exact(artifact, latents)
    assert 0 < max(stats["rates"]), "the network must spike for the comparison to mean much"


def test_golden_equals_emulation_on_random_numerics():
    rng = np.random.default_rng(7)
    for case in range(6):
        numerics = dict(input_bits=int(rng.integers(3, 12)), weight_bits=int(rng.integers(2, 10)),
                        membrane_bits=int(rng.integers(16, 33)),
                        beta_frac_bits=int(rng.integers(4, 16)),
                        gain_bits=int(rng.integers(8, 18)),
                        rsqrt_frac_bits=int(rng.integers(0, 10)))
        net = random_network(rng, blocks=2)
        _, artifact = quantised(net, 50 + case, numerics)
        assert_bit_exact(artifact, synthetic_latents(200, net.timesteps, net.d_in, case))


def test_golden_equals_emulation_on_the_full_upstream_topology():
    config = load_config(CONFIGS / "neurovla_libero.yaml")
    _, artifact = quantised(config.network, 3, gain=1.0, calib=32)
    assert [layer.n_out for layer in artifact.layers] == [1536, 1536, 1536, 7]
    stats = assert_bit_exact(artifact, synthetic_latents(1000, 4, 768, 11))
    assert min(stats["rates"]) > 0.01


def test_saturation_is_counted_identically():
    net = NetworkConfig(d_in=6, hidden=10, blocks=1, integrator=8, d_out=3, timesteps=4)
    _, artifact = quantised(net, 5)
    artifact = saturating(artifact)
    stats = assert_bit_exact(artifact, synthetic_latents(50, 4, 6, 0))
    assert stats["sat"] > 0


def test_persistent_state_is_consecutive_calls():
    net = NetworkConfig(d_in=5, hidden=12, blocks=1, integrator=6, d_out=2, timesteps=2,
                        persistent_state=True)
    _, artifact = quantised(net, 9)
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(6, 2, 5, 1))
    chained = golden.run_sequences(xq)
    emu = EmulatedSpinalSNN(artifact)
    state, acts = None, []
    for n in range(len(xq)):
        out = emu(torch.from_numpy(xq[n:n + 1]), state)
        state = out["state"]
        acts.append(out["actions_int"].numpy().astype(np.int64))
    assert np.array_equal(np.concatenate(acts), chained.actions_int)
    assert not np.array_equal(golden(xq).actions_int, chained.actions_int)


def test_input_words_are_checked():
    net = NetworkConfig(d_in=4, hidden=5, blocks=0, integrator=3, d_out=1, timesteps=2)
    _, artifact = quantised(net, 0)
    golden = GoldenModel(artifact)
    with pytest.raises(InputError, match=r"integer \[N, T, 4\]"):
        golden(np.zeros((2, 2, 5), dtype=np.int64))
    with pytest.raises(InputError, match=r"must lie in \[-128, 127\]"):
        golden(np.full((1, 2, 4), 300, dtype=np.int64))
    with pytest.raises(InputError, match="NaN or Inf"):
        golden.quantize_input(np.full((1, 2, 4), np.nan))


def test_gain_table_is_the_gain_function_at_binary_variances():
    from quantize.fixed import gain

    net = NetworkConfig(d_in=6, hidden=20, blocks=1, integrator=8, d_out=2)
    _, artifact = quantised(net, 2)
    num = artifact.config.numerics
    for layer in artifact.layers[1:]:
        c = np.arange(layer.n_in + 1)
        assert np.array_equal(layer.gain_table, gain(
            c * (layer.n_in - c), shift=layer.gain_shift, frac_bits=num.rsqrt_frac_bits,
            eps_int=layer.eps_int, bits=num.gain_bits))
