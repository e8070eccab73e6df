"""The sequencer alone in Amaranth's simulator, with an idle back engine and silent layers:
each state takes the cycles its class constants state (shared neuron units included), the
counters and strobes fire once per layer or tile, and the action words stream out
step-major."""

from __future__ import annotations

import itertools

import pytest
from amaranth.sim import Simulator

from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.feed import feed_class
from spinal_hw.params import HardwareParams
from spinal_hw.sequencer import Sequencer

from .conftest import quantised


@pytest.fixture(scope="module", params=[("broadcast", 1), ("row_parallel", 1),
                                        ("broadcast", 2), ("row_parallel", 4)])
def hw(request):
    net = NetworkConfig(d_in=4, hidden=6, blocks=1, integrator=5, d_out=2, timesteps=3,
                        layer_norm=True, residual=False)
    _, artifact = quantised(net, 5)
    dataflow, share = request.param
    return HardwareParams.from_artifact(artifact, ArrayConfig(columns=4, dataflow=dataflow,
                                                              neuron_share=share))


def expected_cycles(hw: HardwareParams) -> int:
    """The schedule from the class constants when the back engine is always idle and no
    spiking layer has an active input."""
    S, latency = Sequencer, feed_class(hw).LATENCY
    total = 0
    for layer in hw.layers:
        n = layer.n_in if layer.index == 0 else 0
        total += S.LAYER_CYCLES + S.gain_cycles(hw, layer) + S.FLUSH_CYCLES
        total += layer.tiles * (S.TILE_CYCLES + n + latency + S.LOAD_CYCLES
                                + S.neu_cycles(hw))
    return total


def test_one_inference_takes_the_stated_cycles(hw):
    seq = Sequencer(hw)
    T, d_in, d_out = hw.rows, hw.layers[0].n_in, hw.layers[-1].n_out
    share = hw.array.neuron_share
    assert any(layer.q.norm for layer in hw.layers)
    events = {k: 0 for k in ("start", "issue", "pe_clear", "step_valid", "back_start",
                             "det_clear", "done")}
    got, busy_before, result, steps, trace = [], [], {}, [], []

    async def bench(ctx):
        ctx.set(seq.back_idle, 1)
        busy_before.append(ctx.get(seq.busy))
        for word in range(T * d_in):
            ctx.set(seq.tokens.valid, 1)
            ctx.set(seq.tokens.payload, word - 5)
            assert ctx.get(seq.tokens.ready)
            assert ctx.get(seq.busy)
            if ctx.get(seq.start):
                events["start"] += 1
                assert word == T * d_in - 1
            # Token t of word j goes to lane t of input j.
            t, j = divmod(word, d_in)
            assert (ctx.get(seq.load_addr), ctx.get(seq.load_en)) == (j, 1 << t)
            # One word out; the top writes it to every lane.
            assert ctx.get(seq.load_data) == (word - 5) % (1 << hw.num.input_bits)
            await ctx.tick()
        ctx.set(seq.tokens.valid, 0)
        ctx.set(seq.actions.ready, 1)
        for _ in range(10_000):
            ctx.set(seq.action, 100 * ctx.get(seq.act_t) + ctx.get(seq.act_k))
            if ctx.get(seq.actions.valid):
                got.append(ctx.get(seq.actions.payload))
            for name in ("issue", "pe_clear", "step_valid", "back_start", "det_clear",
                         "done"):
                events[name] += ctx.get(getattr(seq, name))
            if ctx.get(seq.step_valid):
                col = ctx.get(seq.step_col) if share > 1 else 0
                steps.append((col, ctx.get(seq.step)))
            trace.append((ctx.get(seq.step_valid),
                          (ctx.get(seq.step_col) if share > 1 else 0, ctx.get(seq.step)),
                          (ctx.get(seq.next_col) if share > 1 else 0, ctx.get(seq.next_step))))
            if ctx.get(seq.done):
                break
            assert ctx.get(seq.busy)
            await ctx.tick()
        result["cycles"] = ctx.get(seq.cycles)
        await ctx.tick()
        result["busy_after"] = ctx.get(seq.busy)

    sim = Simulator(seq)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()

    tiles = sum(layer.tiles for layer in hw.layers)
    assert Sequencer.neu_cycles(hw) == T * share
    assert result["cycles"] == expected_cycles(hw)
    # A shared unit takes its columns one after the other, all T steps of each.
    assert steps == [(k, t) for k in range(share) for t in range(T)] * tiles
    assert events == {"start": 1, "issue": hw.layers[0].tiles * d_in, "pe_clear": tiles,
                      "step_valid": T * share * tiles, "back_start": tiles,
                      "det_clear": len(hw.layers), "done": 1}
    assert got == [100 * t + k for t in range(T) for k in range(d_out)]
    assert busy_before == [0] and result["busy_after"] == 0
    # The top reads the accumulators a cycle ahead: each cycle before a step names it.
    ahead = [(now[2], then[1]) for now, then in itertools.pairwise(trace) if then[0]]
    assert len(ahead) == T * share * tiles and all(a == b for a, b in ahead), ahead


def test_gain_cycles_follow_the_layer_kind(hw):
    from spinal_hw.gain import GainUnit

    for layer in hw.layers:
        want = 0 if not layer.q.norm else hw.rows + 1
        assert Sequencer.gain_cycles(hw, layer) == want
    net = NetworkConfig(d_in=4, hidden=6, blocks=1, integrator=5, d_out=2, timesteps=2,
                        layer_norm=True, residual=True)
    counts = HardwareParams.from_artifact(quantised(net, 6)[1], ArrayConfig(columns=4))
    layer = counts.counts_norm_layers[0]
    assert Sequencer.gain_cycles(counts, layer) == counts.rows * (
        GainUnit.cycles(counts.gain_root_bits, counts.gain_num_bits) + 1)
