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
from spinal_hw.config import DATAFLOWS, PE_KINDS, ArrayConfig, NetworkConfig
from spinal_hw.core import SpinalAccelerator
from spinal_hw.cycle_model import expected_counters
from spinal_hw.errors import ConfigError
from spinal_hw.params import HardwareParams

from .conftest import quantised, random_network, saturating


def rtl_equals_golden(artifact, columns, latents, dataflow="broadcast", neuron_share=1,
                      pe="multiply", **knobs):
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=columns, dataflow=dataflow,
                                                            neuron_share=neuron_share, pe=pe))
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
    artifact, latents, columns, share = random_case(case)
    _, ref = rtl_equals_golden(artifact, columns, latents, dataflow, share)
    assert ref.spike_counts.sum() > 0


def random_case(case: int):
    """``(artifact, latents, columns, neuron_share)`` of ``CASES[case]``."""
    steps, residual, layer_norm, columns, share = CASES[case]
    rng = np.random.default_rng(200 + case)
    net = random_network(rng, timesteps=steps, residual=residual, layer_norm=layer_norm,
                         d_in=int(rng.integers(3, 9)), hidden=int(rng.integers(3, 12)),
                         integrator=int(rng.integers(2, 8)), d_out=int(rng.integers(1, 4)),
                         blocks=int(rng.integers(1, 3)))
    _, artifact = quantised(net, 300 + case)
    return artifact, synthetic_latents(6, steps, net.d_in, case), columns, share


def max_count_operand(artifact, latents) -> int:
    """The largest residual spike count the golden model feeds a ``counts`` layer."""
    golden = GoldenModel(artifact)
    run_layer, seen = golden.run_layer, [0]

    def recording(layer, y, mem):
        if layer.source == "counts":
            seen.append(int(y.max()))
        return run_layer(layer, y, mem)

    golden.run_layer = recording
    golden(golden.quantize_input(latents)[0])
    return max(seen)


# CASES with neuron units shared by three columns, residual counts with one unit a column,
# and both at once (T = 1, 2, 3).
BIT_SERIAL_CASES = [0, 1, 4]


@pytest.mark.parametrize("dataflow", DATAFLOWS)
@pytest.mark.parametrize("case", BIT_SERIAL_CASES)
def test_bit_serial_rtl_equals_golden_on_random_configs(case, dataflow):
    # Adding PEs, each operand one bit-plane per cycle: the input words for input_bits
    # planes (the top one subtracting), residual counts for count_bits, spikes for one.
    artifact, latents, columns, share = random_case(case)
    run, ref = rtl_equals_golden(artifact, columns, latents, dataflow, share, pe="bit_serial")
    assert ref.spike_counts.sum() > 0
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=columns, dataflow=dataflow,
                                                            neuron_share=share,
                                                            pe="bit_serial"))
    planes = {layer.q.source: hw.planes(layer) for layer in hw.layers}
    assert planes["input"] == hw.num.input_bits > 1 and planes["spikes"] == 1
    if CASES[case][1]:
        assert planes["counts"] == hw.count_bits > 1
        # The count layers took counts of more than one bit: their upper planes mattered.
        assert max_count_operand(artifact, latents) > 1
    # Each input takes its planes in the array: more cycles than the multiplying design's.
    mult = HardwareParams.from_artifact(artifact, ArrayConfig(columns=columns,
                                                              dataflow=dataflow,
                                                              neuron_share=share))
    assert (run.counters["cycles"] > expected_counters(mult, ref)["cycles"]).all()


@pytest.mark.parametrize("pe", PE_KINDS)
@pytest.mark.parametrize("dataflow", DATAFLOWS)
def test_idle_cycles_and_back_pressure_change_nothing(dataflow, pe):
    net = NetworkConfig(d_in=5, hidden=7, blocks=1, integrator=6, d_out=3, timesteps=3)
    _, artifact = quantised(net, 8)
    x = synthetic_latents(4, 3, 5, 1)
    calm, _ = rtl_equals_golden(artifact, 4, x, dataflow, pe=pe)
    busy, _ = rtl_equals_golden(artifact, 4, x, dataflow, pe=pe, idle=0.5, backpressure=0.6,
                                seed=3)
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


def external_port_run(bus, latency, pe="multiply"):
    """A run through the external weight port with idle and back-pressure on the streams,
    bit-exact and with the expected counters; returns the design."""
    rng = np.random.default_rng(40 + latency)
    net = random_network(rng, timesteps=3, residual=bus == 8, layer_norm=True, d_in=6,
                         hidden=9, integrator=5, d_out=2, blocks=2)
    _, artifact = quantised(net, 41)
    array = ArrayConfig(columns=4, weight_budget_kbit=0, external_bus_bits=bus,
                        external_latency=latency, neuron_share=2 if bus == 8 else 1, pe=pe)
    hw = HardwareParams.from_artifact(artifact, array)
    assert hw.external_weights and hw.beats_per_row == -(-4 * 8 // bus)
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(4, 3, 6, latency))
    ref = golden(xq)
    run = run_amaranth(hw, xq, idle=0.3, backpressure=0.3, seed=2)
    assert np.array_equal(run.actions_int, ref.actions_int)
    for name, values in expected_counters(hw, ref).items():
        assert np.array_equal(run.counters[name], values), name
    return hw


@pytest.mark.parametrize(("bus", "latency"), [(16, 2), (8, 5), (64, 3), (3, 9)])
def test_external_weight_port_is_bit_exact_and_cycle_exact(bus, latency):
    external_port_run(bus, latency)


@pytest.mark.parametrize(("bus", "latency"), [(64, 3), (8, 5), (3, 9)])
def test_bit_serial_external_weight_port_is_bit_exact_and_cycle_exact(bus, latency):
    # One beat a row (the planes pace the requests), four (more than the counts' planes,
    # fewer than the input words': the residual design) and eleven (the beats pace them).
    hw = external_port_run(bus, latency, pe="bit_serial")
    B = hw.beats_per_row
    relation = {(p > B) - (p < B) for layer in hw.layers if (p := hw.planes(layer)) > 1}
    assert relation == {64: {1}, 8: {1, -1}, 3: {-1}}[bus], (B, relation)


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
