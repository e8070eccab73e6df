"""The ACC feeds in Amaranth's simulator, wired to memories like the top wires them: each
issued input reaches the PE array exactly ``LATENCY`` cycles later with its weight row and
its operands, and the external feed takes :meth:`ExternalFeed.cycles` per tile."""

from __future__ import annotations

import numpy as np
import pytest
from amaranth import Module, Signal, unsigned
from amaranth.lib import wiring
from amaranth.lib.memory import Memory
from amaranth.sim import Simulator

from sim.amaranth_backend import external_memory
from spinal_hw import memimage
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.feed import BroadcastFeed, ExternalFeed, RowParallelFeed, feed_class
from spinal_hw.params import HardwareParams

from .conftest import quantised

INDEX_BITS = 8


@pytest.fixture(scope="module")
def artifact():
    net = NetworkConfig(d_in=5, hidden=6, blocks=1, integrator=4, d_out=2, timesteps=3,
                        residual=True)
    return quantised(net, 21)[1]


def design(artifact, **array):
    return HardwareParams.from_artifact(artifact, ArrayConfig(columns=4, **array))


class Wired:
    """A feed with random list, buffer and input memories and the real weight memory, read
    through ports as in :class:`spinal_hw.core.SpinalAccelerator`."""

    def __init__(self, hw: HardwareParams, seed: int = 0):
        self.hw, T, depth = hw, hw.rows, hw.max_width
        rng = np.random.default_rng(seed)
        self.lanes = T if feed_class(hw) is RowParallelFeed else 1
        self.lists = rng.integers(0, depth, (2, self.lanes, depth))
        self.y = rng.integers(0, 1 << hw.count_bits, (2, depth, T))
        self.x = rng.integers(-(1 << hw.num.input_bits - 1), 1 << hw.num.input_bits - 1,
                              (depth, T))
        self.rows = memimage.weight_rows(hw)
        self.m = m = Module()
        self.count = Signal(INDEX_BITS)
        m.submodules.feed = self.feed = feed = feed_class(hw)(hw, INDEX_BITS)
        ib, yb = hw.num.input_bits, hw.count_bits
        m.submodules.x = xm = Memory(shape=unsigned(T * ib), depth=depth,
                                     init=[memimage.pack(w, ib) for w in self.x])
        xr = xm.read_port()
        m.d.comb += [feed.index.eq(self.count), xr.addr.eq(feed.in_addr),
                     feed.in_data.eq(xr.data)]
        for b in range(2):
            ym = Memory(shape=unsigned(T * yb), depth=depth,
                        init=[memimage.pack(w, yb) for w in self.y[b]])
            m.submodules[f"y{b}"] = ym
            for r in range(self.lanes):
                lm = Memory(shape=unsigned(hw.index_bits), depth=depth,
                            init=[int(j) for j in self.lists[b, r]])
                m.submodules[f"list{b}_{r}"] = lm
                lr, yr = lm.read_port(), ym.read_port()
                m.d.comb += [lr.addr.eq(feed.list_addr), feed.list_data[b][r].eq(lr.data),
                             yr.addr.eq(feed.y_addr[r]), feed.y_data[b][r].eq(yr.data)]
                if hw.external_weights:
                    m.d.comb += lr.en.eq(feed.list_en)
        if not hw.external_weights:
            m.submodules.w = wm = Memory(shape=unsigned(hw.row_bits), depth=hw.weight_rows,
                                         init=self.rows)
            for r in range(self.lanes):
                wr = wm.read_port()
                m.d.comb += [wr.addr.eq(feed.w_addr[r]), feed.w_data[r].eq(wr.data)]

    def expect(self, first: bool, par: int, wrow: int, k: int, t: int):
        """``(weight row, operand)`` of row ``t`` for list entry (or input) ``k``."""
        buf, lane = (0 if par else 1), (t if self.lanes > 1 else 0)
        j = k if first else int(self.lists[buf, lane, k])
        operand = int(self.x[j, t]) if first else int(self.y[buf, j, t])
        return self.rows[wrow + j], operand

    def observed(self, ctx):
        hw, feed = self.hw, self.feed
        en = ctx.get(feed.en)
        return [(ctx.get(feed.weight[t].as_value()), ctx.get(feed.operand[t]))
                if en >> t & 1 else None for t in range(hw.rows)]


def run(wired: Wired, bench, *background):
    sim = Simulator(wired.m)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    for process in background:
        sim.add_testbench(process, background=True)
    sim.run()


@pytest.mark.parametrize("dataflow", ["broadcast", "row_parallel"])
@pytest.mark.parametrize(("first", "par"), [(True, 0), (False, 0), (False, 1)])
def test_an_issued_input_reaches_the_array_latency_cycles_later(artifact, dataflow, first,
                                                                 par):
    hw = design(artifact, dataflow=dataflow)
    wired = Wired(hw, seed=par)
    feed = wired.feed
    assert type(feed) is {"broadcast": BroadcastFeed, "row_parallel": RowParallelFeed}[dataflow]
    assert feed.LATENCY == 2
    n, wrow = 4, 3
    row_len = [2, 4, 1][:hw.rows]
    seen = []

    async def bench(ctx):
        ctx.set(feed.first, first)
        ctx.set(feed.par, par)
        ctx.set(feed.wrow, wrow)
        if dataflow == "row_parallel":
            for t in range(hw.rows):
                ctx.set(feed.row_len[t], row_len[t])
        for cycle in range(n + feed.LATENCY + 2):
            ctx.set(feed.issue, cycle < n)
            ctx.set(wired.count, cycle if cycle < n else 0)
            seen.append((wired.observed(ctx), ctx.get(feed.useful), ctx.get(feed.reads)))
            await ctx.tick()

    run(wired, bench)
    for cycle, (rows, useful, reads) in enumerate(seen):
        k = cycle - feed.LATENCY
        issued = [0 <= k < n and (first or dataflow == "broadcast" or k < row_len[t])
                  for t in range(hw.rows)]
        want = [wired.expect(first, par, wrow, k, t) if issued[t] else None
                for t in range(hw.rows)]
        assert rows == want, cycle
        assert useful == sum(1 for w in want if w is not None and w[1] != 0), cycle
        ports = 1 if first or dataflow == "broadcast" else sum(issued)
        assert reads == (ports if any(issued) else 0), cycle


@pytest.mark.parametrize(("bus", "latency"), [(32, 2), (8, 5), (64, 3)])
@pytest.mark.parametrize("n", [0, 1, 4])
def test_the_external_feed_takes_its_stated_cycles(artifact, bus, latency, n):
    hw = design(artifact, weight_budget_kbit=0, external_bus_bits=bus, external_latency=latency)
    assert feed_class(hw) is ExternalFeed
    wired = Wired(hw, seed=n)
    feed, first, par, wrow = wired.feed, n == 4, 1, 2
    m = wired.m
    # The sequencer's side: the counter the feed advances, cleared by TILE.
    with m.If(feed.clear):
        m.d.sync += wired.count.eq(0)
    with m.Elif(feed.advance):
        m.d.sync += wired.count.eq(wired.count + 1)
    got, cycles = [], []

    async def bench(ctx):
        ctx.set(feed.first, first)
        ctx.set(feed.par, par)
        ctx.set(feed.wrow, wrow)
        ctx.set(feed.n, n)
        ctx.set(feed.clear, 1)  # TILE
        await ctx.tick()
        ctx.set(feed.clear, 0)
        ctx.set(feed.run, 1)    # ACC, until done
        acc = 0
        while True:
            acc += 1
            rows = wired.observed(ctx)
            if rows[0] is not None:
                got.append(rows)
            if ctx.get(feed.done):
                break
            await ctx.tick()
            assert acc < 200
        cycles.append(acc)

    run(wired, bench, external_memory(feed))
    assert cycles == [ExternalFeed.cycles(n, hw.beats_per_row, latency)]
    assert ExternalFeed.cycles(n, hw.beats_per_row, latency) == (
        n * hw.beats_per_row + latency + ExternalFeed.OVERHEAD if n else 1)
    assert got == [[wired.expect(first, par, wrow, k, t) for t in range(hw.rows)]
                   for k in range(n)]


def test_each_design_gets_its_feed(artifact):
    assert feed_class(design(artifact)) is BroadcastFeed
    assert feed_class(design(artifact, dataflow="row_parallel")) is RowParallelFeed
    assert feed_class(design(artifact, weight_budget_kbit=0)) is ExternalFeed
    ext = ExternalFeed(design(artifact, weight_budget_kbit=0), INDEX_BITS)
    assert {"wreq", "wrsp"} <= set(ext.signature.members)
    assert isinstance(ext, wiring.Component)
