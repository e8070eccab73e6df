"""Unit tests of the accelerator's blocks in Amaranth's simulator, each against the
numerics contract's own functions (``quantize/fixed.py``)."""

from __future__ import annotations

import numpy as np
import pytest
from amaranth.sim import Simulator

from quantize.fixed import gain, rshift_round, saturate
from spinal_hw.gain import GainUnit
from spinal_hw.neuron import NeuronUnit
from spinal_hw.pe_array import PEArray
from spinal_hw.spike_detect import SpikeDetector


def simulate(dut, bench):
    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()


def test_gain_unit_equals_the_contract_and_takes_its_stated_cycles():
    n, frac, gain_bits, blocks = 24, 6, 12, 2
    y_max = blocks + 1
    eps = 37
    root_bits = (n * n * y_max * y_max << 2 * frac).bit_length() + 1
    shift = 9
    num_bits = shift + frac + 2
    dut = GainUnit(root_bits=root_bits, num_bits=num_bits, n_bits=6, s1_bits=8, s2_bits=10,
                   eps_bits=8, shift_bits=4, frac_bits=frac, gain_bits=gain_bits)
    rng = np.random.default_rng(0)
    counts = [rng.integers(0, y_max + 1, n) for _ in range(12)]
    cases = [(0, 0), (n, n), (1, 1)] + [(int(c.sum()), int((c * c).sum())) for c in counts]
    seen = []

    async def bench(ctx):
        ctx.set(dut.n, n)
        ctx.set(dut.eps_int, eps)
        ctx.set(dut.shift, shift)
        for s1, s2 in cases:
            ctx.set(dut.s1, s1)
            ctx.set(dut.s2, s2)
            ctx.set(dut.start, 1)
            await ctx.tick()
            ctx.set(dut.start, 0)
            cycles = 1
            while not ctx.get(dut.done):
                await ctx.tick()
                cycles += 1
            seen.append((ctx.get(dut.g), cycles))

    simulate(dut, bench)
    for (s1, s2), (g, cycles) in zip(cases, seen, strict=True):
        v = n * s2 - s1 * s1
        assert g == gain(np.array([v]), shift=shift, frac_bits=frac, eps_int=eps,
                         bits=gain_bits)[0], (s1, s2)
        assert cycles == GainUnit.cycles(root_bits, num_bits)


#: The layers' product shifts a unit is built for: repeated, unordered, with a zero.
SHIFTS = (5, 0, 7, 1, 5)


@pytest.mark.parametrize("shift", sorted(set(SHIFTS)))
def test_neuron_unit_follows_the_contract_step_by_step(shift):
    mb, bf = 16, 8
    dut = NeuronUnit(acc_bits=14, d_bits=20, p_bits=32, s1_bits=6, n_bits=6, gain_bits=10,
                     membrane_bits=mb, beta_frac_bits=bf, shifts=SHIFTS)
    rng = np.random.default_rng(1)
    steps = 6
    n, rowsum, bias, beta, thr = 20, -300, 150, 200, 900
    a = rng.integers(-3000, 3000, steps)
    s1 = rng.integers(0, n + 1, steps)
    g = rng.integers(0, 1024, steps)
    got = []

    async def bench(ctx):
        for name, value in dict(n=n, rowsum=rowsum, bias=bias, beta=beta, threshold=thr,
                                norm=1, lif=1, prod_shift=shift).items():
            ctx.set(getattr(dut, name), value)
        for t in range(steps + NeuronUnit.LATENCY):
            if t < steps:
                ctx.set(dut.valid, 1)
                ctx.set(dut.first, t == 0)
                ctx.set(dut.a, int(a[t]))
                ctx.set(dut.s1, int(s1[t]))
                ctx.set(dut.g, int(g[t]))
            else:
                ctx.set(dut.valid, 0)
            await ctx.tick()
            if ctx.get(dut.out_valid):
                got.append((ctx.get(dut.mem), ctx.get(dut.spk), ctx.get(dut.sat_z),
                            ctx.get(dut.sat_mem)))

    simulate(dut, bench)
    mem, expected = 0, []
    for t in range(steps):
        p = (n * int(a[t]) - int(s1[t]) * rowsum) * int(g[t])
        z, zs = saturate(rshift_round(np.array(p), shift) + bias, mb)
        leak = rshift_round(np.array(beta * mem), bf)
        reset = thr if mem > thr else 0
        new, ms = saturate(leak + z - reset, mb)
        mem = int(new)
        expected.append((mem, int(mem > thr), int(zs > 0), int(ms > 0)))
    assert got == expected
    assert any(s for _, s, _, _ in got), "the case must spike to test the reset"


def test_pe_array_accumulates_each_rows_weight_times_operand_when_enabled():
    rows, cols = 3, 4
    dut = PEArray(rows, cols, weight_bits=6, operand_bits=5, acc_bits=16)
    rng = np.random.default_rng(2)
    w = rng.integers(-32, 32, (7, rows, cols))
    x = rng.integers(-16, 16, (7, rows))
    en = rng.random((7, rows)) < 0.7
    out = []

    async def bench(ctx):
        ctx.set(dut.clear, 1)
        await ctx.tick()
        ctx.set(dut.clear, 0)
        for k in range(7):
            ctx.set(dut.en, int(sum(int(e) << t for t, e in enumerate(en[k]))))
            for t in range(rows):
                for c in range(cols):
                    ctx.set(dut.weight[t][c], int(w[k, t, c]))
                ctx.set(dut.operand[t], int(x[k, t]))
            await ctx.tick()
        ctx.set(dut.en, 0)
        await ctx.tick()
        out.extend(ctx.get(dut.acc[i]) for i in range(rows * cols))

    simulate(dut, bench)
    expect = np.einsum("kt,ktc->tc", x * en, w)
    assert np.array_equal(np.array(out).reshape(rows, cols), expect)


@pytest.mark.parametrize("per_row", [False, True])
def test_spike_detector_lists_active_words_and_sums_their_lanes(per_row):
    rows = 3
    dut = SpikeDetector(rows=rows, lane_bits=2, index_bits=5, s1_bits=8, s2_bits=10,
                        per_row=per_row)
    rng = np.random.default_rng(3)
    words = rng.integers(0, 4, (12, rows)) * (rng.random((12, 1)) < 0.6)
    listed = []
    per_row_lists = [[] for _ in range(rows)]

    async def bench(ctx):
        ctx.set(dut.clear, 1)
        await ctx.tick()
        ctx.set(dut.clear, 0)
        for i, word in enumerate(words):
            ctx.set(dut.valid, 1)
            ctx.set(dut.index, i + 3)
            for t in range(rows):
                ctx.set(dut.word[t], int(word[t]))
            ctx.set(dut.spikes, sum(int(word[t] & 1) << t for t in range(rows)))
            if ctx.get(dut.list_en):
                listed.append((ctx.get(dut.list_addr), ctx.get(dut.list_data)))
            if per_row:
                for t in range(rows):
                    if ctx.get(dut.row_en) >> t & 1:
                        per_row_lists[t].append((ctx.get(dut.row_addr[t]),
                                                 ctx.get(dut.list_data)))
            await ctx.tick()
        ctx.set(dut.valid, 0)
        await ctx.tick()
        listed.append(("sums", [ctx.get(dut.s1[t]) for t in range(rows)],
                       [ctx.get(dut.s2[t]) for t in range(rows)],
                       [ctx.get(dut.spike_count[t]) for t in range(rows)],
                       ctx.get(dut.length)))

    simulate(dut, bench)
    active = [i + 3 for i, word in enumerate(words) if word.any()]
    assert listed[:-1] == list(enumerate(active))
    _, s1, s2, spikes, length = listed[-1]
    assert s1 == words.sum(0).tolist() and s2 == (words ** 2).sum(0).tolist()
    assert spikes == (words & 1).sum(0).tolist() and length == len(active)
    if per_row:
        for t in range(rows):
            on = [i + 3 for i, word in enumerate(words) if word[t]]
            assert per_row_lists[t] == list(enumerate(on)), t
