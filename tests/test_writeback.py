"""The back engine in Amaranth's simulator, with the two output buffers around it: busy for
exactly :meth:`WriteBack.cycles` after ``start``, one neuron per cycle into the spike
detector and the buffer of the layer's parity (residual counts added to the old word), and
the output layer's saturated actions."""

from __future__ import annotations

import re

import numpy as np
import pytest
from amaranth import Module, unsigned
from amaranth.back import verilog
from amaranth.lib.memory import Memory
from amaranth.sim import Simulator

from spinal_hw import memimage
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.neuron import NeuronUnit
from spinal_hw.params import HardwareParams
from spinal_hw.writeback import WriteBack, membrane_columns

from .conftest import quantised


@pytest.fixture(scope="module", params=[1, 2])
def hw(request):
    # Two residual blocks: layers 1 and 2 read the old words of both buffers. Neuron units
    # of their own, and two columns per unit.
    net = NetworkConfig(d_in=5, hidden=6, blocks=2, integrator=4, d_out=2, timesteps=3,
                        residual=True)
    _, artifact = quantised(net, 21)
    return HardwareParams.from_artifact(artifact, ArrayConfig(columns=4,
                                                              neuron_share=request.param))


CASES = [
    # (lif, res_add, par, base, cols)
    (True, False, 0, 4, 2), (True, True, 1, 0, 4), (True, True, 0, 4, 1), (False, False, 1, 0, 2),
]


@pytest.mark.parametrize("case", CASES)
def test_a_tile_is_written_back_in_the_stated_cycles(hw, case):
    lif, res_add, par, base, cols = case
    T, C, mb, yb = hw.rows, hw.array.columns, hw.num.membrane_bits, hw.count_bits
    depth = max(layer.n_out for layer in hw.spike_layers)
    rng = np.random.default_rng(len(CASES) * base + cols)
    spk = rng.integers(0, 2, (C, T))
    top = (1 << (mb - 1)) - 1
    mem = rng.integers(-1000, 1000, (C, T))
    mem[0, 1], mem[1, 0] = top - 2, -top  # saturate with the output bias
    bias = [5, -3, 0, 7][:C]
    # A residual layer adds its spikes to counts below the largest (no overflow here).
    old = rng.integers(0, (1 << yb) - 1, (2, depth, T))

    m = Module()
    m.submodules.wb = wb = WriteBack(hw)
    bufs = []
    for b in range(2):
        buf = Memory(shape=unsigned(T * yb), depth=depth,
                     init=[memimage.pack(w, yb) for w in old[b]])
        m.submodules[f"y{b}"] = buf
        bufs.append(buf)
        r, w = buf.read_port(), buf.write_port()
        m.d.comb += [r.addr.eq(wb.old_addr), wb.old_data[wb.old_buffers.index(b)].eq(r.data),
                     w.addr.eq(wb.y_addr), w.data.eq(wb.y_data), w.en.eq(wb.y_en[b])]
    written, busy, actions, contents = [], [], {}, {}

    async def bench(ctx):
        for name, value in dict(cols=cols, base=base, par=par, lif=lif, res_add=res_add).items():
            ctx.set(getattr(wb, name), value)
        for c in range(C):
            ctx.set(wb.out_bias[c], bias[c])
        ctx.set(wb.load, 1)
        await ctx.tick()
        ctx.set(wb.load, 0)
        # Unit u serves columns u * share + k: each k's T steps in turn.
        share, units = hw.array.neuron_share, hw.neuron_units
        for k in range(share):
            for t in range(T):
                ctx.set(wb.unit_valid, 1)
                ctx.set(wb.unit_spk, sum(int(spk[u * share + k, t]) << u for u in range(units)))
                for u in range(units):
                    ctx.set(wb.unit_mem[u], int(mem[u * share + k, t]))
                if share > 1:
                    assert ctx.get(wb.unit_col) == k
                await ctx.tick()
        ctx.set(wb.unit_valid, 0)
        assert ctx.get(wb.idle)
        ctx.set(wb.start, 1)
        await ctx.tick()
        ctx.set(wb.start, 0)
        hits = 0
        while not ctx.get(wb.idle):
            busy.append(1)
            if ctx.get(wb.det_valid):
                written.append((ctx.get(wb.det_index), ctx.get(wb.det_word.as_value()),
                                ctx.get(wb.det_spikes), ctx.get(wb.y_en)))
            if ctx.get(wb.act_valid):
                hits += ctx.get(wb.sat_hits)
            await ctx.tick()
            assert len(busy) < 100
        actions["hits"] = hits
        for t in range(T):
            for k in range(hw.layers[-1].n_out):
                ctx.set(wb.act_t, t)
                ctx.set(wb.act_k, k)
                actions[t, k] = ctx.get(wb.action)
        for b in range(2):
            contents[b] = [ctx.get(bufs[b].data[i]) for i in range(depth)]

    sim = Simulator(m)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()

    assert WriteBack.DRAIN == NeuronUnit.LATENCY
    assert len(busy) == WriteBack.cycles(cols) == NeuronUnit.LATENCY + cols + 1
    src = 0 if par else 1
    if lif:
        want = []
        for c in range(cols):
            word = [int(spk[c, t]) + (int(old[src, base + c, t]) if res_add else 0)
                    for t in range(T)]
            bits = sum(int(spk[c, t]) << t for t in range(T))
            want.append((base + c, memimage.pack(word, yb), bits, 1 << par))
        assert written == want
        for i in range(depth):
            mine = next((w[1] for w in want if w[0] == i), memimage.pack(old[par, i], yb))
            assert contents[par][i] == mine, i
        assert contents[1 - par] == [memimage.pack(w, yb) for w in old[1 - par]]
        assert actions["hits"] == 0
    else:
        assert written == []
        hits = 0
        for c in range(cols):
            for t in range(T):
                v = int(mem[c, t]) + bias[c]
                sat = min(max(v, -top - 1), top)
                hits += sat != v
                assert actions[t, base + c] == sat, (t, c)
        assert hits > 0 and actions["hits"] == hits


def test_only_residual_designs_read_the_old_words(hw):
    assert "res_add" in WriteBack(hw).signature.members
    net = NetworkConfig(d_in=5, hidden=6, blocks=1, integrator=4, d_out=2, timesteps=3,
                        residual=False)
    plain = HardwareParams.from_artifact(quantised(net, 21)[1], ArrayConfig(columns=4))
    members = WriteBack(plain).signature.members
    assert not {"res_add", "old_addr", "old_data"} & set(members)


def test_old_words_come_from_the_buffers_residual_layers_read(hw):
    both = WriteBack(hw)
    assert both.old_buffers == (0, 1)
    assert both.signature.members["old_data"].shape.length == 2
    # One residual block: only layer 1 adds, to the old words of buffer 0.
    net = NetworkConfig(d_in=5, hidden=6, blocks=1, integrator=4, d_out=2, timesteps=3,
                        residual=True)
    one = HardwareParams.from_artifact(quantised(net, 21)[1], ArrayConfig(columns=4))
    assert [layer.index for layer in one.spike_layers if layer.index > 0] == [1]
    wb = WriteBack(one)
    assert wb.old_buffers == (0,)
    assert wb.signature.members["old_data"].shape.length == 1


def test_membranes_are_kept_only_for_the_columns_the_output_layer_uses(hw):
    # d_out 2 on 4 columns: the output layer's one tile takes columns 0 and 1, so the other
    # columns' membranes (read by no other layer) get no registers.
    assert membrane_columns(hw) == 2
    text = verilog.convert(WriteBack(hw), name="wb", emit_src=False)
    kept = set(re.findall(r"\bmemout_(\d+)_(\d+)\b", text))
    assert kept == {(str(c), str(t)) for c in range(2) for t in range(hw.rows)}
    # An output layer wider than the array uses every column.
    net = NetworkConfig(d_in=5, hidden=6, blocks=1, integrator=4, d_out=6, timesteps=3,
                        residual=False)
    wide = HardwareParams.from_artifact(quantised(net, 21)[1], ArrayConfig(columns=4))
    assert wide.layers[-1].tiles == 2 and membrane_columns(wide) == 4
