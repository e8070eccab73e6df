"""Golden model == torch emulation, bit for bit, in spikes, membranes and outputs; golden
model == the naive reference of ``tests/naive_reference.py`` (``docs/numerics.md`` by hand)
on random small networks, saturating ones included; the gain table from its definition in
exact rationals."""

from __future__ import annotations

import dataclasses
import math
import re
from fractions import Fraction

import numpy as np
import pytest
import torch

from quantize.artifact import Artifact
from quantize.emulate import EmulatedSpinalSNN
from quantize.golden import Activity, GoldenModel, normalise_latents
from quantize.latents import synthetic_latents
from spinal_hw.config import NetworkConfig, load_config
from spinal_hw.errors import InputError

from .conftest import CONFIGS, quantised, random_network, saturating
from .naive_reference import naive_gain, naive_run, rshift_round, sat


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


def test_input_clipped_counts_each_sequences_clipped_elements():
    """``input_clipped`` gives per sequence what ``quantize_input`` counts over the batch:
    a sequence scaled far past the input format clips, its neighbours do not."""
    net = NetworkConfig(d_in=4, hidden=5, blocks=0, integrator=3, d_out=1, timesteps=2,
                        layer_norm=False)
    _, artifact = quantised(net, 0)
    golden = GoldenModel(artifact)
    latents = synthetic_latents(3, 2, 4, 0) * 0.01
    latents[1, 0, :3] = [1e6, -1e6, 1e6]
    per = golden.input_clipped(latents)
    assert per.tolist() == [0, 3, 0]
    assert per.sum() == golden.quantize_input(latents)[1]


def _gain_by_definition(v: int, shift: int, frac: int, e: int, bits: int) -> int:
    """docs/numerics.md section 4.3 in exact rationals: ``q = isqrt(V 4^F + E)`` and ``G``
    the quotient ``2^(shift + F) / q`` rounded half up, clamped to ``2^bits - 1``."""
    q = math.isqrt(v * 4 ** frac + e)
    if q == 0:
        return 2 ** bits - 1
    return min(2 ** bits - 1, math.floor(Fraction(2 ** (shift + frac), q) + Fraction(1, 2)))


def _gain_shift_by_definition(n: int, frac: int, e: int, bits: int) -> int:
    """The largest shift whose ``G(N - 1)``, unclamped, fits ``bits`` (0 for ``N == 1``)."""
    if n == 1:
        return 0
    q = math.isqrt((n - 1) * 4 ** frac + e)
    shift = 0
    while math.floor(Fraction(2 ** (shift + 1 + frac), q) + Fraction(1, 2)) <= 2 ** bits - 1:
        shift += 1
    return shift


@pytest.mark.parametrize("numerics", [{}, {"rsqrt_frac_bits": 3, "gain_bits": 11},
                                      {"rsqrt_frac_bits": 0, "gain_bits": 9}])
def test_gain_table_is_the_contracts_gain_at_binary_variances(numerics):
    net = NetworkConfig(d_in=6, hidden=20, blocks=1, integrator=8, d_out=2)
    _, artifact = quantised(net, 2, numerics)
    num = artifact.config.numerics
    frac, bits = num.rsqrt_frac_bits, num.gain_bits
    for layer in artifact.layers[1:]:
        n = layer.n_in
        # E = round_half_up(eps N^2 4^F), exactly, from the float eps of the config.
        eps = Fraction(artifact.config.network.ln_eps)
        assert layer.eps_int == math.floor(eps * n * n * 4 ** frac + Fraction(1, 2))
        assert layer.gain_shift == _gain_shift_by_definition(n, frac, layer.eps_int, bits)
        expected = [_gain_by_definition(c * (n - c), layer.gain_shift, frac, layer.eps_int, bits)
                    for c in range(n + 1)]
        assert layer.gain_table.tolist() == expected, layer.name


def test_gain_by_definition_gives_the_contracts_worked_numbers():
    # docs/numerics.md section 4.3 (defaults) and section 9 (N = 4).
    assert _gain_shift_by_definition(128, 8, 10737, 16) == 19
    assert _gain_by_definition(127, 19, 8, 10737, 16) == 46506
    assert _gain_shift_by_definition(1536, 8, 1546188, 16) == 21
    assert _gain_by_definition(1535, 21, 8, 1546188, 16) == 53124
    assert _gain_by_definition(768 * 768, 21, 8, 1546188, 16) == 2731
    assert _gain_shift_by_definition(4, 8, 10, 16) == 16
    assert [_gain_by_definition(c * (4 - c), 16, 8, 10, 16) for c in range(5)] == \
        [65535, 37872, 32768, 37872, 65535]


# -- the golden model against a second, naive reference written from docs/numerics.md ----------

NAIVE_CASES = [(residual, layer_norm, hot) for residual in (False, True)
               for layer_norm in (False, True) for hot in (False, True)]


def assert_golden_equals_naive(artifact, xq) -> dict:
    """Per-layer membranes, spikes and saturation counts, and the actions, element for
    element against :func:`tests.naive_reference.naive_run`."""
    res = GoldenModel(artifact).run_sequences(xq)
    ref = naive_run(artifact, xq)
    assert res.actions_int.tolist() == ref.actions_int
    for ours, theirs in zip(res.layers, ref.layers, strict=True):
        assert ours.mem.tolist() == theirs.mem, ours.name
        if theirs.spk is None:
            assert ours.spk is None, ours.name
        else:
            assert ours.spk.tolist() == theirs.spk, ours.name
        assert (ours.sat_z, ours.sat_mem) == (theirs.sat_z, theirs.sat_mem), ours.name
    assert res.sat_out == ref.sat_out
    return {"sat": sum(r.sat_z + r.sat_mem for r in ref.layers) + ref.sat_out,
            "spikes": sum(int(r.spk.sum()) for r in res.layers if r.spk is not None),
            "counts": any(q.source == "counts" and q.norm for q in artifact.layers)}


def half_saturating(artifact):
    """``saturating(artifact)`` on the even neurons of the input layer only, with their
    threshold at a quarter of the range so that they fire: the membranes pin against the
    top rail while the odd neurons keep their calibrated words and spike as before."""
    hot = saturating(artifact).layers[0]
    first = artifact.layers[0]
    even = np.arange(first.n_out) % 2 == 0
    quarter = 1 << (artifact.config.numerics.membrane_bits - 3)
    mixed = dataclasses.replace(
        first, bias=np.where(even, hot.bias, first.bias),
        beta=np.where(even, hot.beta, first.beta),
        threshold=np.where(even, quarter, first.threshold))
    return dataclasses.replace(artifact, layers=(mixed, *artifact.layers[1:]))


def small_network(rng, **overrides):
    sizes = dict(d_in=int(rng.integers(3, 12)), hidden=int(rng.integers(2, 16)),
                 integrator=int(rng.integers(2, 8)), d_out=int(rng.integers(1, 4)))
    return random_network(rng, **{**sizes, **overrides})


@pytest.mark.parametrize("residual, layer_norm, hot", NAIVE_CASES)
def test_golden_equals_the_naive_reference_on_random_small_networks(residual, layer_norm, hot):
    seed = 4000 + NAIVE_CASES.index((residual, layer_norm, hot))
    rng = np.random.default_rng(seed)
    net = small_network(rng, residual=residual, layer_norm=layer_norm,
                        blocks=int(rng.integers(2, 4)), timesteps=int(rng.choice([2, 4, 8])))
    _, artifact = quantised(net, seed)
    if hot:
        artifact = half_saturating(artifact)
    latents = synthetic_latents(24, net.timesteps, net.d_in, seed + 1)
    xq, _ = GoldenModel(artifact).quantize_input(latents)
    stats = assert_golden_equals_naive(artifact, xq)
    # The same random cases, saturating ones included, golden against the emulation too.
    assert assert_bit_exact(artifact, latents)["sat"] == stats["sat"]
    assert stats["spikes"] > 0, "the network must spike for the comparison to mean much"
    if hot:
        assert stats["sat"] > 0, "a saturating case must saturate"
    if residual and layer_norm:
        assert stats["counts"], "residual LayerNorm networks have counts layers"


def test_golden_equals_the_naive_reference_on_random_numerics_and_persistent_state():
    rng = np.random.default_rng(77)
    saturated = 0
    for case in range(8):
        numerics = dict(input_bits=int(rng.integers(3, 12)), weight_bits=int(rng.integers(2, 10)),
                        membrane_bits=int(rng.integers(16, 33)),
                        beta_frac_bits=int(rng.integers(4, 16)),
                        gain_bits=int(rng.integers(8, 18)),
                        rsqrt_frac_bits=int(rng.integers(0, 10)))
        net = small_network(rng, blocks=int(rng.integers(0, 4)),
                            persistent_state=bool(case % 2))
        _, artifact = quantised(net, 600 + case, numerics)
        if case % 4 == 3:
            artifact = half_saturating(artifact)
        xq, _ = GoldenModel(artifact).quantize_input(
            synthetic_latents(8, net.timesteps, net.d_in, case))
        saturated += assert_golden_equals_naive(artifact, xq)["sat"] > 0
    assert saturated >= 2


def test_the_naive_reference_rounds_and_saturates_as_the_contract_says():
    # docs/numerics.md section 4.1's examples, and section 5's clamp.
    assert [rshift_round(x, k) for x, k in [(5, 1), (-5, 1), (-6, 2), (-7, 1), (9, 0)]] == \
        [3, -2, -1, -3, 9]
    assert [sat(x, 8) for x in (-129, -128, 127, 128)] == \
        [(-128, True), (-128, False), (127, False), (127, True)]
    # section 4.3's defaults: N = 128 gives G(127) = 46506, N = 1536 gives G(1535) = 53124
    # and G(768 * 768) = 2731.
    assert naive_gain(127, gain_shift=19, frac_bits=8, eps_int=10737, gain_bits=16) == 46506
    assert naive_gain(1535, gain_shift=21, frac_bits=8, eps_int=1546188, gain_bits=16) == 53124
    assert naive_gain(768 * 768, gain_shift=21, frac_bits=8, eps_int=1546188,
                      gain_bits=16) == 2731


# -- the lower rail, small product shifts, joined persistent runs ----------------------------

def cold(artifact):
    """``artifact`` pushed against the bottom rail ``-2^(mb-1)``: every bias of the input
    layer at the rail, no leak, and the even neurons with zero weights, so that their current
    is exactly the rail (reached, not clamped) and their membrane is clamped from the second
    step on; the action words are pushed down by an output bias at the rail as well."""
    bottom = -(1 << (artifact.config.numerics.membrane_bits - 1))
    first, out = artifact.layers[0], artifact.layers[-1]
    weight = first.weight.copy()
    weight[::2] = 0
    frozen = dataclasses.replace(
        first, weight=weight, bias=np.full_like(first.bias, bottom),
        beta=np.full_like(first.beta, 1 << artifact.config.numerics.beta_frac_bits))
    low_out = dataclasses.replace(out, out_bias=np.full_like(out.out_bias, bottom))
    layers = (frozen, *artifact.layers[1:-1], low_out) if len(artifact.layers) > 1 else \
        (dataclasses.replace(frozen, out_bias=low_out.out_bias),)
    return dataclasses.replace(artifact, layers=layers)


def test_the_bottom_rail_clamps_and_counts_as_the_contract_says():
    net = NetworkConfig(d_in=6, hidden=8, blocks=1, integrator=5, d_out=3, timesteps=4)
    _, artifact = quantised(net, 21)
    artifact = cold(artifact)
    bottom = -(1 << (artifact.config.numerics.membrane_bits - 1))
    latents = synthetic_latents(12, 4, 6, 3)
    xq, _ = GoldenModel(artifact).quantize_input(latents)
    stats = assert_golden_equals_naive(artifact, xq)
    assert assert_bit_exact(artifact, latents)["sat"] == stats["sat"]
    res = GoldenModel(artifact)(xq)
    first = res.layers[0]
    # section 5: sat clamps to [-2^(mb-1), 2^(mb-1) - 1]; a value at the rail is no clamp
    assert first.mem.min() == bottom
    assert (first.mem[:, :, ::2] == bottom).all()
    assert first.sat_mem >= 12 * 3 * len(range(0, first.mem.shape[-1], 2))  # t = 1, 2, 3
    assert res.actions_int.min() == bottom and res.sat_out > 0


@pytest.mark.parametrize("prod_shift", [0, 1, 2, 3])
def test_small_product_shifts_round_half_up_in_every_model(prod_shift):
    # section 4.1: rshift_round by 1 is (x + 1) >> 1, by 0 the identity; the quantiser picks
    # larger shifts, so the small ones are set by hand on every layer
    rng = np.random.default_rng(31)
    net = small_network(rng, blocks=2, residual=True, layer_norm=True, timesteps=4)
    _, artifact = quantised(net, 31)
    artifact = dataclasses.replace(artifact, layers=tuple(
        dataclasses.replace(q, prod_shift=prod_shift) for q in artifact.layers))
    latents = synthetic_latents(10, 4, net.d_in, 5)
    xq, _ = GoldenModel(artifact).quantize_input(latents)
    stats = assert_golden_equals_naive(artifact, xq)
    assert assert_bit_exact(artifact, latents)["sat"] == stats["sat"]


@pytest.mark.parametrize("n", [1, 3])
def test_a_persistent_run_joins_every_field_of_its_consecutive_calls(n):
    net = NetworkConfig(d_in=5, hidden=9, blocks=1, integrator=6, d_out=2, timesteps=2,
                        persistent_state=True)
    _, artifact = quantised(net, 12)
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(n, 2, 5, 4))
    joined = golden.run_sequences(xq)
    state, calls = None, []
    for k in range(n):
        calls.append(golden(xq[k:k + 1], state))
        state = calls[-1].state
    assert np.array_equal(joined.actions_int, np.concatenate([c.actions_int for c in calls]))
    assert joined.sat_out == sum(c.sat_out for c in calls)
    assert [s.tolist() for s in joined.state] == [s.tolist() for s in calls[-1].state]
    assert [r.name for r in joined.layers] == [q.name for q in artifact.layers]
    for i, layer in enumerate(joined.layers):
        for field in ("mem", "spk", "spike_counts", "nonzero_inputs", "active_inputs"):
            parts = [getattr(c.layers[i], field) for c in calls]
            if parts[0] is None:
                assert getattr(layer, field) is None, (layer.name, field)
            else:
                assert getattr(layer, field).tolist() == np.concatenate(parts).tolist(), \
                    (layer.name, field)
        assert layer.sat_z == sum(c.layers[i].sat_z for c in calls)
        assert layer.sat_mem == sum(c.layers[i].sat_mem for c in calls)
    # the per-step counts are what the accelerator's counters follow
    assert joined.spike_counts.tolist() == np.stack(
        [r.spk.sum(-1) for r in joined.layers if r.spk is not None], 1).tolist()


# -- the host side and the activity, by hand -------------------------------------------------

def _tiny(layer_norm=True, **network):
    """A d_in = 4 network (fc1 6 wide, one block, an integrator of 3 actions, T = 3)."""
    net = NetworkConfig(d_in=4, hidden=6, blocks=1, integrator=5, d_out=3, timesteps=3,
                        layer_norm=layer_norm)
    _, artifact = quantised(net, 3)
    config = artifact.config
    config = dataclasses.replace(config, network=dataclasses.replace(config.network,
                                                                     **network))
    return dataclasses.replace(artifact, config=config)


def test_input_words_are_the_layer_normed_latents_over_the_input_scale():
    # section 1 and 4.2: x_hat = (x - mean) / sqrt(var + eps), words = round_half_up(x_hat /
    # input_scale). [1, 2, 3, 6]: mean 3, var (4 + 1 + 0 + 9) / 4 = 3.5; with eps = 0.5 the
    # root is 2, x_hat = [-1, -0.5, 0, 1.5], and over an LSB of 0.25: [-4, -2, 0, 6].
    # [5, 5, 5, 5] has var 0: x_hat is 0, whatever eps.
    artifact = dataclasses.replace(_tiny(ln_eps=0.5), input_scale=0.25)
    latents = np.array([[[1, 2, 3, 6], [5, 5, 5, 5], [6, 3, 2, 1]]], dtype=np.float64)
    xq, clipped = GoldenModel(artifact).quantize_input(latents)
    assert xq.dtype == np.int64
    assert xq.tolist() == [[[-4, -2, 0, 6], [0, 0, 0, 0], [6, 0, -2, -4]]]
    assert clipped == 0
    # over an LSB of 1/128 the first step is [-128, -64, 0, 192]: 192 clips to 127 (one
    # clipped), -128 is the rail itself and is not clipped
    words, clipped = GoldenModel(dataclasses.replace(artifact, input_scale=1 / 128)) \
        .quantize_input(latents[:, :1])
    assert words.tolist() == [[[-128, -64, 0, 127]]] and clipped == 1


def test_input_words_without_layer_norm_round_the_raw_latents_half_up_and_clip():
    # section 4.2: no LayerNorm, so x_hat = x; over an LSB of 0.5 the ties -2.5, -1.5, 0.5,
    # 1.5 round up to -2, -1, 1, 2; +-100 / 0.5 = +-200 clip to 127 and -128 (two clipped).
    artifact = dataclasses.replace(_tiny(layer_norm=False), input_scale=0.5)
    golden = GoldenModel(artifact)
    latents = np.array([[[-1.25, -0.75, 0.25, 0.75], [100.0, -100.0, 63.5, -64.0],
                         [0.0, 0.24, -0.25, -0.26]]])
    xq, clipped = golden.quantize_input(latents)
    assert xq.tolist() == [[[-2, -1, 1, 2], [127, -128, 127, -128], [0, 0, 0, -1]]]
    assert clipped == 2
    assert golden.input_clipped(latents).tolist() == [2]


def test_the_host_layer_norm_runs_in_float64_whatever_the_latents_dtype():
    # float32 latents (what synthetic_latents and the Q-Former give) are normalised in
    # float64, as their float64 copy would be; float32's own mean and var differ from that
    # in the last bits, which moves a word whenever x_hat / input_scale lies near a half
    x32 = synthetic_latents(3, 2, 7, 5)
    assert x32.dtype == np.float32
    x64 = x32.astype(np.float64)
    mean = x64.sum(axis=-1, keepdims=True) / 7
    var = ((x64 - mean) ** 2).sum(axis=-1, keepdims=True) / 7
    by_hand = (x64 - mean) / np.sqrt(var + 1e-5)
    got = normalise_latents(x32, True, 1e-5)
    assert got.dtype == np.float64
    np.testing.assert_allclose(got, by_hand, rtol=1e-13, atol=1e-15)
    mean32 = x32.mean(axis=-1, keepdims=True)
    in_float32 = (x32 - mean32) / np.sqrt(x32.var(axis=-1, keepdims=True) + np.float32(1e-5))
    assert np.abs(in_float32 - by_hand).max() > 1e-9, "the check must tell the two apart"
    assert normalise_latents(x32, False, 1e-5).tolist() == x32.tolist()


@pytest.mark.parametrize("shape", [(2, 3, 5), (3, 4), (1, 2, 3, 4)])
def test_latents_of_the_wrong_shape_are_refused(shape):
    golden = GoldenModel(_tiny())
    with pytest.raises(InputError, match=r"latents must be \[N, T, 4\], not "
                       + re.escape(str(list(shape)))):
        golden.quantize_input(np.zeros(shape))
    with pytest.raises(InputError, match=r"latents must be \[N, T, 4\]"):
        golden.input_clipped(np.zeros(shape))


def test_actions_dequantize_by_each_actions_integrator_scale():
    artifact = _tiny()
    out = dataclasses.replace(artifact.integrator, scale=np.array([0.5, 0.25, 2.0]))
    artifact = dataclasses.replace(artifact, layers=(*artifact.layers[:-1], out))
    got = GoldenModel(artifact).dequantize_actions(np.array([[[1, -2, 3], [0, 4, -1]]]))
    assert got.dtype == np.float64
    assert got.tolist() == [[[0.5, -0.5, 6.0], [0.0, 1.0, -2.0]]]


def test_activity_at_a_spike_rate_is_its_documented_expectation():
    # layers: lif_in 4 -> 6, the block 6 -> 6, li_out 6 -> 3; T = 3. At rate 1/2 a spiking
    # layer's input has ceil(6 x 1/2) = 3 non-zero words a step and ceil(6 x (1 - 1/8)) =
    # ceil(5.25) = 6 active in the window; at 1/10: ceil(0.6) = 1 and ceil(6 x 0.271) =
    # ceil(1.626) = 2. The input layer is dense (4 and 4); spikes: ceil(6 x rate) per step.
    artifact = _tiny()
    assert [(q.n_in, q.n_out, q.kind) for q in artifact.layers] == \
        [(4, 6, "lif"), (6, 6, "lif"), (6, 3, "integrator")]
    half = Activity.at_rate(artifact, 0.5)
    assert half.active_inputs.tolist() == [[4, 6, 6]]
    assert half.nonzero_inputs.tolist() == [[[4, 4, 4], [3, 3, 3], [3, 3, 3]]]
    assert half.spike_counts.tolist() == [[[3, 3, 3], [3, 3, 3]]]
    tenth = Activity.at_rate(artifact, 0.1)
    assert tenth.active_inputs.tolist() == [[4, 2, 2]]
    assert tenth.nonzero_inputs.tolist() == [[[4, 4, 4], [1, 1, 1], [1, 1, 1]]]
    assert tenth.spike_counts.tolist() == [[[1, 1, 1], [1, 1, 1]]]
    worst = Activity.worst(artifact)
    assert worst.active_inputs.tolist() == [[4, 6, 6]]
    assert worst.nonzero_inputs.tolist() == [[[4, 4, 4], [6, 6, 6], [6, 6, 6]]]
    assert worst.spike_counts.tolist() == [[[6, 6, 6], [6, 6, 6]]]
    assert len(worst) == 1


@pytest.mark.parametrize("rate", [0, 0.0, -0.5, 1.0000001, 2, None])
def test_a_spike_rate_outside_zero_to_one_is_refused(rate):
    with pytest.raises(InputError, match=r"--spike-rate must be in \(0, 1\], not "
                       + re.escape(repr(rate))):
        Activity.at_rate(_tiny(), rate)


def test_an_activity_is_immutable():
    activity = Activity.worst(_tiny())
    with pytest.raises(dataclasses.FrozenInstanceError):
        activity.active_inputs = np.zeros((1, 3))


def test_spike_layers_read_their_stored_gain_table():
    # section 4.3: a LayerNorm on spikes reads G = gain_table[S1] from the artifact (as the
    # RTL's table ROM does); it does not recompute G from V. A table edited away from its
    # definition (each entry + 7 x c, c = the spike count) must move every model alike.
    net = NetworkConfig(d_in=6, hidden=12, blocks=1, integrator=8, d_out=2, timesteps=4)
    _, artifact = quantised(net, 8)
    spiking = [q for q in artifact.layers if q.norm and q.source == "spikes"]
    assert spiking, "the network must have LayerNorm layers on spikes"
    edited = dataclasses.replace(artifact, layers=tuple(
        dataclasses.replace(q, gain_table=q.gain_table + 7 * np.arange(len(q.gain_table)))
        if q.norm and q.source == "spikes" else q for q in artifact.layers))
    latents = synthetic_latents(16, 4, 6, 2)
    xq, _ = GoldenModel(edited).quantize_input(latents)
    assert_golden_equals_naive(edited, xq)
    assert_bit_exact(edited, latents)
    assert not np.array_equal(GoldenModel(edited)(xq).actions_int,
                              GoldenModel(artifact)(xq).actions_int)


def test_every_trace_of_the_golden_model_is_int64():
    # The traces are compared word for word with the RTL's and written to disk: integers
    # (np.int64, docs/numerics.md), not floats that happen to hold whole numbers.
    net = NetworkConfig(d_in=5, hidden=7, blocks=1, integrator=4, d_out=2, timesteps=2,
                        persistent_state=True)
    _, artifact = quantised(net, 4)
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(3, 2, 5, 0))
    for res in (golden(xq), golden.run_sequences(xq)):
        assert res.actions_int.dtype == np.int64
        assert all(s.dtype == np.int64 for s in res.state)
        for r in res.layers:
            assert r.mem.dtype == np.int64, r.name
            assert r.nonzero_inputs.dtype == r.active_inputs.dtype == np.int64, r.name
            if r.spk is not None:
                assert r.spk.dtype == r.spike_counts.dtype == np.int64, r.name


def test_a_state_of_another_shape_is_refused_naming_every_layers_membrane():
    """A short state list failed inside a layer with an IndexError, a long one ran with its
    extra membranes ignored; the emulation refuses both."""
    net = NetworkConfig(d_in=5, hidden=9, blocks=1, integrator=6, d_out=2, timesteps=2,
                        persistent_state=True)
    _, artifact = quantised(net, 12)
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(1, 2, 5, 4))
    state = golden(xq).state
    # The integrator tail is folded into the last layer: its membranes are the 2 actions.
    want = "[[1, 9], [1, 9], [1, 2]]"
    bad = {"short": state[:-1], "long": [*state, state[-1]],
           "batch": [np.zeros((2, s.shape[1]), np.int64) for s in state],
           "float": [s.astype(np.float64) for s in state]}
    for given in bad.values():
        with pytest.raises(InputError, match=re.escape(f"state must be one integer membrane "
                                                       f"per layer, {want}, not ")):
            golden(xq, given)
    # The state a call returns, or one as lists of ints, runs.
    assert golden(xq, [s.tolist() for s in state]).actions_int.tolist() == \
        golden(xq, state).actions_int.tolist()
