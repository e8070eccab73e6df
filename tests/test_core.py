"""The accelerator in Amaranth's simulator: bit-exact with the golden model, cycle model
exact, event counters equal, idle and back-pressure on both streams, reset mid-inference."""

from __future__ import annotations

import numpy as np
import pytest
from amaranth import Module, ResetInserter, Signal
from amaranth.sim import Simulator

from quantize.golden import GoldenModel
from quantize.latents import synthetic_latents
from sim.amaranth_backend import run_amaranth
from spinal_hw.config import DATAFLOWS, ArrayConfig, NetworkConfig
from spinal_hw.core import SpinalAccelerator
from spinal_hw.cycle_model import expected_counters
from spinal_hw.errors import ConfigError
from spinal_hw.params import HardwareParams

from .conftest import quantised, random_network, saturating


def rtl_equals_golden(artifact, columns, latents, dataflow="broadcast", neuron_share=1,
                      **knobs):
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=columns, dataflow=dataflow,
                                                            neuron_share=neuron_share))
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(latents)
    ref = golden(xq)
    run = run_amaranth(hw, xq, **knobs)
    assert np.array_equal(run.actions_int, ref.actions_int)
    expected = expected_counters(hw, ref)
    for name, values in expected.items():
        assert np.array_equal(run.counters[name], values), name
    assert np.array_equal(run.counters["sat_current"].sum(0),
                          [r.sat_z for r in ref.layers])
    assert np.array_equal(run.counters["sat_membrane"].sum(0),
                          [r.sat_mem for r in ref.layers])
    assert int(run.counters["sat_output"].sum()) == ref.sat_out
    return run, ref


CASES = [
    # (timesteps, residual, layer_norm, columns, neuron_share)
    (1, False, True, 3, 3), (2, True, True, 4, 1), (4, False, False, 5, 1),
    (8, True, False, 2, 2), (3, True, True, 8, 4), (4, False, True, 1, 1),
]


@pytest.mark.parametrize("dataflow", DATAFLOWS)
@pytest.mark.parametrize("case", range(len(CASES)))
def test_rtl_equals_golden_on_random_configs(case, dataflow):
    steps, residual, layer_norm, columns, share = CASES[case]
    rng = np.random.default_rng(200 + case)
    net = random_network(rng, timesteps=steps, residual=residual, layer_norm=layer_norm,
                         d_in=int(rng.integers(3, 9)), hidden=int(rng.integers(3, 12)),
                         integrator=int(rng.integers(2, 8)), d_out=int(rng.integers(1, 4)),
                         blocks=int(rng.integers(1, 3)))
    _, artifact = quantised(net, 300 + case)
    _, ref = rtl_equals_golden(artifact, columns, synthetic_latents(6, steps, net.d_in, case),
                               dataflow, share)
    assert ref.spike_counts.sum() > 0


@pytest.mark.parametrize("dataflow", DATAFLOWS)
def test_idle_cycles_and_back_pressure_change_nothing(dataflow):
    net = NetworkConfig(d_in=5, hidden=7, blocks=1, integrator=6, d_out=3, timesteps=3)
    _, artifact = quantised(net, 8)
    x = synthetic_latents(4, 3, 5, 1)
    calm, _ = rtl_equals_golden(artifact, 4, x, dataflow)
    busy, _ = rtl_equals_golden(artifact, 4, x, dataflow, idle=0.5, backpressure=0.6, seed=3)
    assert np.array_equal(calm.counters["cycles"], busy.counters["cycles"])


def test_saturation_counters_match_the_golden_model():
    net = NetworkConfig(d_in=4, hidden=6, blocks=1, integrator=5, d_out=2, timesteps=3)
    _, artifact = quantised(net, 2)
    artifact = saturating(artifact)
    run, _ = rtl_equals_golden(artifact, 3, synthetic_latents(3, 3, 4, 0))
    assert run.counters["sat_membrane"].sum() > 0


def test_reset_mid_inference_recovers():
    net = NetworkConfig(d_in=4, hidden=6, blocks=1, integrator=5, d_out=2, timesteps=2)
    _, artifact = quantised(net, 4)
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=2))
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(2, 2, 4, 5))
    want = golden(xq).actions_int
    dut = SpinalAccelerator(hw)
    rst = Signal()
    top = Module()
    top.submodules.dut = ResetInserter(rst)(dut)
    got = []

    async def bench(ctx):
        async def send(words):
            for word in words:
                ctx.set(dut.tokens.valid, 1)
                ctx.set(dut.tokens.payload, int(word))
                await ctx.tick().until(dut.tokens.ready)
            ctx.set(dut.tokens.valid, 0)

        await send(xq[0].reshape(-1))
        for _ in range(15):  # somewhere inside the first layer's tiles
            await ctx.tick()
        assert ctx.get(dut.busy)
        ctx.set(rst, 1)
        await ctx.tick()
        ctx.set(rst, 0)
        assert not ctx.get(dut.busy)
        await send(xq[1].reshape(-1))
        ctx.set(dut.actions.ready, 1)
        for _ in range(2 * 2):
            payload, = await ctx.tick().sample(dut.actions.payload).until(dut.actions.valid)
            got.append(payload)

    sim = Simulator(top)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    assert np.array_equal(np.array(got).reshape(2, 2), want[1])


@pytest.mark.parametrize(("bus", "latency"), [(16, 2), (8, 5), (64, 3), (3, 9)])
def test_external_weight_port_is_bit_exact_and_cycle_exact(bus, latency):
    rng = np.random.default_rng(40 + latency)
    net = random_network(rng, timesteps=3, residual=bus == 8, layer_norm=True, d_in=6,
                         hidden=9, integrator=5, d_out=2, blocks=2)
    _, artifact = quantised(net, 41)
    array = ArrayConfig(columns=4, weight_budget_kbit=0, external_bus_bits=bus,
                        external_latency=latency, neuron_share=2 if bus == 8 else 1)
    hw = HardwareParams.from_artifact(artifact, array)
    assert hw.external_weights and hw.beats_per_row == -(-4 * 8 // bus)
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(4, 3, 6, latency))
    ref = golden(xq)
    run = run_amaranth(hw, xq, idle=0.3, backpressure=0.3, seed=2)
    assert np.array_equal(run.actions_int, ref.actions_int)
    for name, values in expected_counters(hw, ref).items():
        assert np.array_equal(run.counters[name], values), name


def test_weights_go_external_only_beyond_the_budget():
    net = NetworkConfig(d_in=4, hidden=6, blocks=1, integrator=5, d_out=2, timesteps=2)
    _, artifact = quantised(net, 3)
    bits = HardwareParams.from_artifact(artifact, ArrayConfig(columns=4)).weight_bits_total
    fits = HardwareParams.from_artifact(artifact, ArrayConfig(columns=4,
                                                              weight_budget_kbit=bits / 1024))
    over = HardwareParams.from_artifact(artifact, ArrayConfig(
        columns=4, weight_budget_kbit=(bits - 1) / 1024))
    assert not fits.external_weights and over.external_weights
    assert (fits.weight_store, over.weight_store) == ("on-chip", "external")
    assert "wreq" in SpinalAccelerator(over).signature.members
    assert "wreq" not in SpinalAccelerator(fits).signature.members
    with pytest.raises(ConfigError, match="row_parallel needs them on chip"):
        HardwareParams.from_artifact(artifact, ArrayConfig(columns=4, weight_budget_kbit=0,
                                                           dataflow="row_parallel"))
