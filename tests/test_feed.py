"""The ACC feeds in Amaranth's simulator, wired to memories like the top wires them: each
issued input reaches the PE array exactly ``LATENCY`` cycles later with its weight row and
its operands, and the external feed takes :meth:`ExternalFeed.cycles` per tile; with
bit-serial PEs (``array.pe: bit_serial``) the external feed's rows, added plane by plane,
sum to the products however late and bunched the memory answers."""

from __future__ import annotations

from collections import deque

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
from spinal_hw.pe_array import AddPEArray, pe_array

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
        if hw.bit_serial:
            # The adding array, cleared by the testbench, as the top wires it.
            m.submodules.pe = self.pe = pe = pe_array(hw)
            self.pe_clear = Signal()
            m.d.comb += [pe.weight.eq(feed.weight), pe.en.eq(feed.en), pe.clear.eq(self.pe_clear)]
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


def bursting_memory(feed: ExternalFeed, seed: int, late: int):
    """A weight memory that answers ``late`` cycles after the first request, then pauses
    at random and bursts: whatever beats are due go out back to back, the rows of several
    requests one after the other. A presented beat stays (valid and payload) until the feed
    takes it. Returns the testbench and ``stats``: beats taken and cycles a beat waited on
    ``wrsp.ready``."""
    hw = feed.hw
    beats = memimage.weight_beats(hw)
    B, L = hw.beats_per_row, hw.array.external_latency
    rng = np.random.default_rng(seed)
    stats = {"taken": 0, "waited": 0}

    async def serve(ctx):
        ctx.set(feed.wreq.ready, 1)
        due: deque[tuple[int, int]] = deque()  # (payload, first cycle it may go out)
        cyc, pause, presented = 0, late, False
        async for _, _, req, addr, ready in ctx.tick().sample(
                feed.wreq.valid, feed.wreq.payload, feed.wrsp.ready):
            if req:
                due.extend((beats[addr * B + k], cyc + L) for k in range(B))
            if presented:
                if ready:
                    due.popleft()
                    stats["taken"] += 1
                    presented = False
                else:
                    stats["waited"] += 1
            if not presented:
                if pause:
                    pause -= 1
                elif rng.random() < 0.1:
                    pause = int(rng.integers(4, 16))
                presented = not pause and bool(due) and due[0][1] <= cyc + 1
                ctx.set(feed.wrsp.valid, presented)
                if presented:
                    ctx.set(feed.wrsp.payload, due[0][0])
            cyc += 1

    return serve, stats


def serial_tile(wired: Wired, n: int, first: bool, par: int, wrow: int, *background):
    """One bit-serial tile of ``n`` inputs through the external feed and the adding array,
    ``background`` serving its port: ``{cycles, reads, useful, acc}``, the ``ACC`` cycles,
    the weight rows read, the useful accumulates and the accumulators ``[T, C]``."""
    hw, feed, m = wired.hw, wired.feed, wired.m
    with m.If(feed.clear):
        m.d.sync += wired.count.eq(0)
    with m.Elif(feed.advance):
        m.d.sync += wired.count.eq(wired.count + 1)
    # The sequencer's planes of the layer: the input words' bits, or the counts'.
    planes = hw.num.input_bits if first else hw.count_bits
    out = {}

    async def bench(ctx):
        ctx.set(feed.first, first)
        ctx.set(feed.par, par)
        ctx.set(feed.wrow, wrow)
        ctx.set(feed.n, n)
        ctx.set(feed.planes, planes)
        ctx.set(feed.clear, 1)  # TILE
        ctx.set(wired.pe_clear, 1)
        await ctx.tick()
        ctx.set(feed.clear, 0)
        ctx.set(wired.pe_clear, 0)
        ctx.set(feed.run, 1)    # ACC, until done
        acc = reads = useful = 0
        while True:
            acc += 1
            reads += ctx.get(feed.reads)
            useful += ctx.get(feed.useful)
            if ctx.get(feed.done):
                break
            await ctx.tick()
            assert acc < 2000
        ctx.set(feed.run, 0)
        await ctx.tick()
        C = hw.array.columns
        out.update(cycles=acc, reads=reads, useful=useful,
                   acc=np.array([ctx.get(wired.pe.acc[k]) for k in range(hw.rows * C)])
                   .reshape(hw.rows, C))

    run(wired, bench, *background)
    return out


def products(wired: Wired, n: int, first: bool, par: int, wrow: int):
    """What a multiplying array accumulates over the tile: ``acc[T, C]`` and the non-zero
    operands (numpy on the memories' contents)."""
    hw = wired.hw
    acc = np.zeros((hw.rows, hw.array.columns), dtype=np.int64)
    nonzero = 0
    for k in range(n):
        for t in range(hw.rows):
            row, operand = wired.expect(first, par, wrow, k, t)
            acc[t] += np.array(memimage.unpack(row, hw.num.weight_bits, hw.array.columns)) * operand
            nonzero += operand != 0
    return acc, nonzero


def serial_design(artifact, bus, latency):
    hw = design(artifact, weight_budget_kbit=0, external_bus_bits=bus, external_latency=latency,
                pe="bit_serial")
    assert feed_class(hw) is ExternalFeed and hw.bit_serial
    return hw


# (bus bits, latency, first): 4 columns of 8-bit weights in 1, 4 and 11 beats, against the
# input words' 8 planes and the counts' count_bits.
PACES = [(64, 3, True), (8, 5, True), (3, 4, True), (64, 3, False), (16, 2, False)]


@pytest.mark.parametrize(("bus", "latency", "first"), PACES)
def test_a_bit_serial_external_feed_takes_its_stated_cycles_and_sums_the_products(
        artifact, bus, latency, first):
    # A memory that answers in time (the core tests' and the Verilog harness's) never sees
    # wrsp.ready low: it sends beats without looking at it.
    hw = serial_design(artifact, bus, latency)
    n, par, wrow = (5, 0, 2) if first else (6, 1, 3)
    wired = Wired(hw, seed=bus)
    assert isinstance(wired.pe, AddPEArray)
    ready_low = []

    async def watch(ctx):
        async for _, _, valid, ready in ctx.tick().sample(wired.feed.wrsp.valid,
                                                          wired.feed.wrsp.ready):
            if valid and not ready:
                ready_low.append(1)

    got = serial_tile(wired, n, first, par, wrow, external_memory(wired.feed), watch)
    planes = hw.num.input_bits if first else hw.count_bits
    assert planes > 1
    assert got["cycles"] == ExternalFeed.cycles(n, hw.beats_per_row, latency, planes)
    assert not ready_low
    want, nonzero = products(wired, n, first, par, wrow)
    np.testing.assert_array_equal(got["acc"], want)
    assert got["reads"] == n and got["useful"] == nonzero * planes



@pytest.mark.parametrize(("bus", "latency", "first", "seed"),
                         [(64, 3, True, 0), (8, 5, True, 1), (16, 2, True, 2),
                          (64, 2, False, 3), (64, 6, False, 4)])
def test_a_bit_serial_external_feed_holds_a_late_burst_and_loses_no_beat(
        artifact, bus, latency, first, seed):
    # A memory that answers late and then sends the rows of several requests back to back:
    # a row comes in faster than the one in the array runs through its planes, so its last
    # beat must wait on wrsp.ready; every beat is taken once and the sums are the products.
    hw = serial_design(artifact, bus, latency)
    B = hw.beats_per_row
    n, par, wrow = (5, 1, 2) if first else (6, 0, 1)
    wired = Wired(hw, seed=seed)
    memory, stats = bursting_memory(wired.feed, seed, late=4 * latency + 8)
    got = serial_tile(wired, n, first, par, wrow, memory)
    planes = hw.num.input_bits if first else hw.count_bits
    assert planes > B
    assert stats["waited"] > 0, "the burst never met wrsp.ready low"
    assert stats["taken"] == n * B
    want, nonzero = products(wired, n, first, par, wrow)
    np.testing.assert_array_equal(got["acc"], want)
    assert got["reads"] == n and got["useful"] == nonzero * planes
    # Late beats only add cycles.
    assert got["cycles"] > ExternalFeed.cycles(n, B, latency, planes)


@pytest.mark.parametrize("pe", ["multiply", "bit_serial"])
def test_a_memory_that_answers_late_sees_each_row_requested_once(artifact, pe):
    # wreq is a stream: a cycle with valid and ready high is a request taken. A memory that
    # takes every request offered (the AXI shell's read master does while it has bursts to
    # spare) but answers late must see each input's row once and in order, and the tile
    # must end: late beats only add cycles. The feed once offered a request with its tag
    # FIFO full, and such a memory took the same row again and again.
    hw = design(artifact, weight_budget_kbit=0, external_bus_bits=64, external_latency=2,
                pe=pe)
    B, late = hw.beats_per_row, 20
    wired = Wired(hw, seed=3)
    feed, m = wired.feed, wired.m
    with m.If(feed.clear):
        m.d.sync += wired.count.eq(0)
    with m.Elif(feed.advance):
        m.d.sync += wired.count.eq(wired.count + 1)
    n, par, wrow = 6, 0, 1
    beats = memimage.weight_beats(hw)
    taken, done = [], []

    async def memory(ctx):
        ctx.set(feed.wreq.ready, 1)
        due: deque[tuple[int, int]] = deque()
        cyc, presented = 0, False
        async for _, _, valid, addr, ready in ctx.tick().sample(
                feed.wreq.valid, feed.wreq.payload, feed.wrsp.ready):
            if valid:
                taken.append(addr)
                due.extend((beats[addr * B + k], cyc + late) for k in range(B))
            if presented and ready:
                due.popleft()
                presented = False
            if not presented:
                presented = bool(due) and due[0][1] <= cyc + 1
                ctx.set(feed.wrsp.valid, presented)
                if presented:
                    ctx.set(feed.wrsp.payload, due[0][0])
            cyc += 1

    async def bench(ctx):
        ctx.set(feed.first, 0)
        ctx.set(feed.par, par)
        ctx.set(feed.wrow, wrow)
        ctx.set(feed.n, n)
        if hw.bit_serial:
            ctx.set(feed.planes, hw.count_bits)
        ctx.set(feed.clear, 1)
        await ctx.tick()
        ctx.set(feed.clear, 0)
        ctx.set(feed.run, 1)
        for _ in range(400):
            if ctx.get(feed.done):
                done.append(1)
                break
            await ctx.tick()

    run(wired, bench, memory)
    # par 0: the feed reads list buffer 1
    assert taken == [wrow + int(wired.lists[1, 0, k]) for k in range(n)]
    assert done
