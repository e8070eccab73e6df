"""The ACC feeds: how the PE array gets one input per cycle and row during ``ACC``.

A feed walks the layer's list of active inputs (or, for the input layer, every input),
reads each input's weight row and its operand (the input words or the previous layer's
output buffer) and drives the array. Three feeds, one per way the weights arrive:

- :class:`BroadcastFeed`: one list, one on-chip weight read serving all ``T`` rows;
- :class:`RowParallelFeed`: one list and one weight read port per row (``array.dataflow:
  row_parallel``);
- :class:`ExternalFeed`: weight rows requested from the external port (``wreq``/``wrsp``)
  when they exceed the on-chip budget.

The memories stay in the top (:class:`spinal_hw.core.SpinalAccelerator`): a feed drives
their read addresses and takes their data, so the memory map is the top's alone.
:func:`feed_class` picks the feed of a design; the cycle model takes each feed's timing from
its ``LATENCY`` or :meth:`ExternalFeed.cycles`.
"""

from __future__ import annotations

from amaranth import Cat, Module, Mux, Signal, Value, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.fifo import SyncFIFO
from amaranth.lib.wiring import In, Out

from .params import HardwareParams

__all__ = ["BroadcastFeed", "ExternalFeed", "RowParallelFeed", "feed_class", "sign_plane"]


def _lanes(value, shape, count):
    return data.View(data.ArrayLayout(shape, count), value)


def _sum_shape(count: int):
    # The shape of a sum of ``count`` one-bit values, as the top's counters add it.
    return Value.cast(sum(Signal() for _ in range(count))).shape()


def _members(hw: HardwareParams, index_width: int, lanes: int, weights: bool) -> dict:
    """The ports every feed has: ``lanes`` list and buffer read ports per buffer, and
    (``weights``) ``lanes`` on-chip weight read ports."""
    T, C, num = hw.rows, hw.array.columns, hw.num
    idx = unsigned(hw.index_bits)
    members = {
        "index": In(unsigned(index_width)), "first": In(1), "par": In(1),
        "wrow": In(range(hw.weight_rows + 1)),
        "list_addr": Out(idx),
        "list_data": In(data.ArrayLayout(data.ArrayLayout(idx, lanes), 2)),
        "in_addr": Out(idx), "in_data": In(unsigned(T * num.input_bits)),
        "y_addr": Out(data.ArrayLayout(idx, lanes)),
        "y_data": In(data.ArrayLayout(data.ArrayLayout(unsigned(T * hw.count_bits), lanes), 2)),
        # A bit-serial array takes no input words: the feed shifts its weights instead.
        **({} if hw.bit_serial
           else {"operand": Out(data.ArrayLayout(signed(num.input_bits), T))}),
        "weight": Out(data.ArrayLayout(data.ArrayLayout(signed(hw.array_weight_bits), C), T)),
        "en": Out(T),
        "useful": Out(_sum_shape(T)),
    }
    if weights:
        members.update({
            "w_addr": Out(data.ArrayLayout(unsigned(hw.weight_addr_bits + 1), lanes)),
            "w_data": In(data.ArrayLayout(unsigned(hw.row_bits), lanes)),
        })
    return members


def _operand(feed, m, t, y_lanes):
    """Row ``t``'s operand: the input word (input layer) or the previous layer's output
    lane; returns it for the useful-accumulate count (and, bit-serial, the plane's bit)."""
    in_lanes = _lanes(feed.in_data, signed(feed.hw.num.input_bits), feed.hw.rows)
    operand = Mux(feed.first, in_lanes[t], y_lanes[t])
    if "operand" in feed.signature.members:
        m.d.comb += feed.operand[t].eq(operand)
    return operand


def _serial_members(hw: HardwareParams) -> dict:
    """The bit-serial controls of an on-chip feed: the sequencer's plane and whether it
    subtracts (the input words' sign plane), ``LATENCY`` cycles ahead of the array."""
    if not hw.bit_serial:
        return {}
    return {"plane": In(range(hw.max_planes)), "negate": In(1)}


def sign_plane(first, plane, planes) -> Value:
    """Whether bit-plane ``plane`` of ``planes`` subtracts: the input words' (layer
    ``first``) top plane, their two's-complement sign; counts and spikes never do."""
    return first & (plane == planes - 1)


def _plane_weight(hw: HardwareParams, m, row, plane, negate, name):
    """The ``columns`` weights of ``row`` (a weight row's bits) as the bit-serial array
    adds them at ``plane``: shifted left by the plane (``None``: a layer of one plane),
    negated on the sign plane (``None``: never). One shift per column serves every PE row
    that takes the same weight row."""
    out = Signal(data.ArrayLayout(signed(hw.array_weight_bits), hw.array.columns), name=name)
    for c, w in enumerate(_lanes(row, signed(hw.num.weight_bits), hw.array.columns)):
        shifted = w if plane is None else w << plane
        m.d.comb += out[c].eq(shifted if negate is None else Mux(negate, -shifted, shifted))
    return out


def _delayed_plane(feed, m):
    """The sequencer's plane and sign, delayed to the cycle the array takes their input."""
    plane, negate = feed.plane, feed.negate
    for i in range(feed.LATENCY):
        p, n = Signal.like(plane, name=f"plane_{i + 1}"), Signal(name=f"negate_{i + 1}")
        m.d.sync += [p.eq(plane), n.eq(negate)]
        plane, negate = p, n
    return plane, negate


class BroadcastFeed(wiring.Component):
    """The broadcast feed: one list of the inputs active in the window, one weight read per
    input serving all ``T`` rows (each row multiplies it with its own time step's operand).

    Pipeline: stage 0 reads the list at ``index`` (the input layer uses ``index`` itself);
    stage 1 has the input ``j`` and reads its weight row ``wrow + j`` and its operands;
    stage 2 drives the array.

    Ports
    -----
    issue : In(1)
        Issue list entry ``index`` this cycle.
    index : In(unsigned(index_width))
        The sequencer's input counter.
    first, par : In(1)
        The input layer (operands from the input words, dense); the layer's parity (it
        reads the output buffer the previous layer wrote: buffer 0 when ``par``).
    wrow : In(range(weight_rows + 1))
        Weight row of input 0 of the tile.
    list_addr, list_data : Out, In
        The two active lists' read ports (address shared, data per buffer).
    in_addr, in_data; y_addr, y_data; w_addr, w_data : Out, In
        Read ports of the input words, the two output buffers and the weights.
    operand, weight, en : Out
        The PE array's inputs (:class:`spinal_hw.pe_array.PEArray`).
    reads : Out(1)
        A weight row is read this cycle (it reaches the array now).
    useful : Out
        Rows that accumulate a non-zero operand this cycle (useful accumulates per column).

    Latency ``LATENCY`` = 2 cycles from ``issue`` to ``en``; throughput one input per cycle,
    so a tile of ``n`` inputs accumulates in ``n + LATENCY`` cycles.
    """

    LATENCY = 2

    def __init__(self, hw: HardwareParams, index_width: int):
        self.hw = hw
        super().__init__({"issue": In(1), "reads": Out(1), **_serial_members(hw),
                          **_members(hw, index_width, 1, weights=True)})

    def elaborate(self, platform):
        m = Module()
        hw = self.hw
        v1, v2 = Signal(), Signal()
        j_direct = Signal(range(hw.max_width + 1))
        m.d.sync += [v1.eq(self.issue), v2.eq(v1), j_direct.eq(self.index)]
        j1 = Signal(unsigned(hw.index_bits))
        m.d.comb += [
            self.list_addr.eq(self.index),
            j1.eq(Mux(self.first, j_direct,
                      Mux(self.par, self.list_data[0][0], self.list_data[1][0]))),
            self.in_addr.eq(j1), self.w_addr[0].eq(self.wrow + j1), self.y_addr[0].eq(j1),
        ]
        y_lanes = _lanes(Mux(self.par, self.y_data[0][0], self.y_data[1][0]),
                         unsigned(hw.count_bits), hw.rows)
        nonzero = []
        if hw.bit_serial:
            plane, negate = _delayed_plane(self, m)
            weight = _plane_weight(hw, m, self.w_data[0], plane, negate, "plane_weight")
        for t in range(hw.rows):
            operand = _operand(self, m, t, y_lanes)
            if hw.bit_serial:
                # The input stays issued for its planes: a row adds where its bit is set.
                m.d.comb += [self.weight[t].eq(weight),
                             self.en[t].eq(v2 & operand.bit_select(plane, 1))]
            else:
                m.d.comb += [self.weight[t].as_value().eq(self.w_data[0]), self.en[t].eq(v2)]
            nonzero.append(v2 & (operand != 0))
        m.d.comb += [self.reads.eq(v2), self.useful.eq(sum(nonzero))]
        return m


class RowParallelFeed(wiring.Component):
    """The row-parallel feed: row ``t`` walks its own list (the inputs that spiked at step
    ``t``) with its own weight and buffer read port; the input layer is broadcast, its one
    weight row read on port 0.

    Ports
    -----
    issue : In(1)
        Issue entry ``index`` of every row's list this cycle.
    row_len : In(ArrayLayout(unsigned(index_bits), rows))
        Entries in each row's list; a row issues while ``index < row_len[t]``.
    reads : Out
        Weight rows read this cycle, over all ports.

    The other ports are :class:`BroadcastFeed`'s, with ``T`` list, buffer and weight read
    ports. Latency ``LATENCY`` = 2 cycles from ``issue`` to ``en``; throughput one input per
    cycle and row, so a tile accumulates in its longest list plus ``LATENCY`` cycles.
    """

    LATENCY = 2

    def __init__(self, hw: HardwareParams, index_width: int):
        self.hw = hw
        T = hw.rows
        super().__init__({
            "issue": In(1), "row_len": In(data.ArrayLayout(unsigned(hw.index_bits), T)),
            "reads": Out(Value.cast(Mux(Signal(), Signal(), sum(Signal() for _ in range(T))))
                         .shape()),
            **_serial_members(hw), **_members(hw, index_width, T, weights=True)})

    def elaborate(self, platform):
        m = Module()
        hw = self.hw
        T = hw.rows
        v1, v2 = Signal(), Signal()
        j_direct = Signal(range(hw.max_width + 1))
        m.d.sync += [v1.eq(self.issue), v2.eq(v1), j_direct.eq(self.index)]
        # Row t issues while its own list has entries; the input layer issues every row.
        r_issue = Signal(T)
        r1, r2 = Signal(T), Signal(T)
        for t in range(T):
            m.d.comb += r_issue[t].eq(self.issue & (self.first | (self.index < self.row_len[t])))
        m.d.sync += [r1.eq(r_issue), r2.eq(r1)]
        m.d.comb += [self.in_addr.eq(j_direct), self.list_addr.eq(self.index)]
        if hw.bit_serial:
            plane, negate = _delayed_plane(self, m)
            # The input layer's one weight row (port 0) is shifted once for every row; a
            # row's own weight row needs a shift only for residual counts (spikes: 1 plane).
            shared = _plane_weight(hw, m, self.w_data[0], plane, negate, "plane_weight")
        nonzero = []
        for t in range(T):
            j1 = Signal(unsigned(hw.index_bits), name=f"j1_{t}")
            m.d.comb += [
                self.y_addr[t].eq(j1),
                j1.eq(Mux(self.par, self.list_data[0][t], self.list_data[1][t])),
                # The input layer reads one weight row for all rows, on port 0.
                self.w_addr[t].eq(self.wrow + Mux(self.first, j_direct, j1)),
            ]
            y_lanes = _lanes(Mux(self.par, self.y_data[0][t], self.y_data[1][t]),
                             unsigned(hw.count_bits), T)
            operand = _operand(self, m, t, y_lanes)
            if hw.bit_serial:
                own = _plane_weight(hw, m, self.w_data[t],
                                    plane if hw.has_counts_layers else None, None,
                                    f"row_weight_{t}")
                m.d.comb += [self.weight[t][c].eq(Mux(self.first, shared[c], own[c]))
                             for c in range(hw.array.columns)]
                m.d.comb += self.en[t].eq(r2[t] & operand.bit_select(plane, 1))
            else:
                row = Mux(self.first, self.w_data[0], self.w_data[t])
                m.d.comb += [self.weight[t].as_value().eq(row), self.en[t].eq(r2[t])]
            nonzero.append(r2[t] & (operand != 0))
        m.d.comb += [self.reads.eq(Mux(self.first, v2, sum(r2[t] for t in range(T)))),
                     self.useful.eq(sum(nonzero))]
        return m


class ExternalFeed(wiring.Component):
    """The external feed: weight rows from the external port, one request every
    ``beats_per_row`` cycles (the port's bandwidth).

    Stage 0 reads the list at ``index``; stage 1 holds the input and requests its row
    ``wrow + j`` on ``wreq``, keeping ``j`` in a tag FIFO; the beats on ``wrsp`` (low bits
    first, in request order) assemble the row, and the last beat pops the tag and reads the
    operand, so the row and its operand reach the array on the next cycle.

    Ports
    -----
    run : In(1)
        The sequencer is in ``ACC``: issue while ``index < n``.
    n : In(range(max_width + 1))
        Inputs of the tile (list entries, or ``n_in`` for the input layer).
    clear : In(1)
        A new tile: forget the rows received and the request pacing.
    advance : Out(1)
        Entry ``index`` is taken: the sequencer increments ``index``.
    done : Out(1)
        All ``n`` rows requested, received and accumulated.
    wreq, wrsp : Out(stream), In(stream)
        The top's external weight port (``SpinalAccelerator``).
    reads : Out(1)
        A weight row reaches the array this cycle.

    ``index``, ``first``, ``par``, ``wrow``, the list, input and buffer read ports and the
    array's inputs are :class:`BroadcastFeed`'s (no weight read port; ``list_en`` enables
    the lists' read).

    Timing with a memory that accepts every request and returns its first beat
    ``external_latency`` cycles later: :meth:`cycles`. One tile at a time.
    """

    #: Cycles of a tile beyond its requests and the memory's latency: the list read, the
    #: request stage and the row's operand fetch.
    OVERHEAD = 3

    def __init__(self, hw: HardwareParams, index_width: int):
        self.hw = hw
        super().__init__({
            "run": In(1), "n": In(range(hw.max_width + 1)), "clear": In(1),
            "advance": Out(1), "done": Out(1), "reads": Out(1), "list_en": Out(1),
            "wreq": Out(stream.Signature(unsigned(hw.weight_addr_bits))),
            "wrsp": In(stream.Signature(unsigned(hw.array.external_bus_bits))),
            **({"planes": In(range(hw.max_planes + 1))} if hw.bit_serial else {}),
            **_members(hw, index_width, 1, weights=False)})

    @staticmethod
    def tag_depth(latency: int, beats_per_row: int) -> int:
        """Rows the feed keeps requested and not yet received, at most (its tag FIFO): enough
        for a memory that answers ``latency`` cycles after each request."""
        return latency // beats_per_row + 3

    @classmethod
    def cycles(cls, n: int, beats_per_row: int, latency: int, planes: int = 1) -> int:
        """``ACC`` cycles of a tile of ``n`` inputs of ``planes`` cycles each in the array
        (bit-serial PEs): a request every ``max(beats_per_row, planes)`` cycles; nothing to
        fetch takes one cycle."""
        gap = max(beats_per_row, planes)
        return (n - 1) * gap + beats_per_row + latency + cls.OVERHEAD + planes - 1 if n else 1

    def elaborate(self, platform):
        m = Module()
        hw = self.hw
        T, B = hw.rows, hw.beats_per_row
        bus, idx_bits = hw.array.external_bus_bits, hw.index_bits
        count, n_act = self.index, self.n
        # Stage 0 reads the list at ``count``; stage 1 holds the input index and requests.
        gap = Signal(range(max(B, hw.max_planes) + 1))
        s1_valid = Signal()
        j_direct = Signal(unsigned(idx_bits))
        depth = self.tag_depth(hw.array.external_latency, B)
        m.submodules.tags = tags = SyncFIFO(width=idx_bits, depth=depth)
        s1_fire = Signal()
        s0_fire = Signal()
        m.d.comb += [
            s1_fire.eq(s1_valid & self.wreq.ready & tags.w_rdy),
            s0_fire.eq(self.run & (count < n_act) & (gap == 0) & (~s1_valid | s1_fire)),
            self.list_addr.eq(count), self.list_en.eq(s0_fire), self.advance.eq(s0_fire),
        ]
        j1 = Signal(unsigned(idx_bits))
        m.d.comb += j1.eq(Mux(self.first, j_direct,
                              Mux(self.par, self.list_data[0][0], self.list_data[1][0])))
        # A request is offered only once its tag has room: a memory that takes it (valid and
        # ready) must not see it again, however late the rows before it come back.
        m.d.comb += [self.wreq.valid.eq(s1_valid & tags.w_rdy),
                     self.wreq.payload.eq(self.wrow + j1),
                     tags.w_en.eq(s1_fire), tags.w_data.eq(j1)]
        if hw.bit_serial:
            # A row stays in the array for its planes: request no faster than that.
            pace = Mux(self.planes > B, self.planes, B)
        else:
            pace = B
        with m.If(s0_fire):
            m.d.sync += [s1_valid.eq(1), j_direct.eq(count), gap.eq(pace - 1)]
        with m.Else():
            with m.If(s1_fire):
                m.d.sync += s1_valid.eq(0)
            with m.If(gap != 0):
                m.d.sync += gap.eq(gap - 1)
        # Receive: beats low first; the last one completes the row and pops its input.
        beat = Signal(range(B))
        partial = Signal(max(1, bus * (B - 1)))
        row = Signal(hw.row_bits)
        row_v = Signal()
        rows_done = Signal(range(hw.max_width + 1))
        if hw.bit_serial:
            # The row in the array has planes left after this cycle: its register must
            # hold, so the next row's last beat waits (the pacing above keeps a memory
            # that answers in time from ever seeing this).
            xp = Signal(range(hw.max_planes), name="xplane")
            held = row_v & (xp != self.planes - 1)
            m.d.comb += self.wrsp.ready.eq(~(held & (beat == B - 1)))
            last = self.wrsp.valid & self.wrsp.ready & (beat == B - 1)
            with m.If(held):
                m.d.sync += xp.eq(xp + 1)
            with m.Else():
                m.d.sync += [row_v.eq(last), xp.eq(0)]
        else:
            m.d.comb += self.wrsp.ready.eq(1)
            last = self.wrsp.valid & (beat == B - 1)
            m.d.sync += row_v.eq(last)
        with m.If(self.wrsp.valid & self.wrsp.ready if hw.bit_serial else self.wrsp.valid):
            m.d.sync += beat.eq(Mux(beat == B - 1, 0, beat + 1))
            if B > 1:
                for k in range(B - 1):
                    with m.If(beat == k):
                        m.d.sync += partial.word_select(k, bus).eq(self.wrsp.payload)
        full = Cat(partial[:bus * (B - 1)], self.wrsp.payload) if B > 1 else self.wrsp.payload
        with m.If(last):
            m.d.sync += row.eq(full[:hw.row_bits])
        if hw.bit_serial:
            # The operand's address outlives the popped tag for the row's planes.
            op_j = Signal(unsigned(idx_bits))
            with m.If(last):
                m.d.sync += op_j.eq(tags.r_data)
            op_addr = Mux(last, tags.r_data, op_j)
            first_plane = row_v & (xp == 0)
            weight = _plane_weight(hw, m, row, xp, sign_plane(self.first, xp, self.planes),
                                   "plane_weight")
        else:
            op_addr, first_plane = tags.r_data, row_v
        m.d.comb += [tags.r_en.eq(last), self.in_addr.eq(op_addr), self.y_addr[0].eq(op_addr)]
        y_lanes = _lanes(Mux(self.par, self.y_data[0][0], self.y_data[1][0]),
                         unsigned(hw.count_bits), T)
        nonzero = []
        for t in range(T):
            operand = _operand(self, m, t, y_lanes)
            if hw.bit_serial:
                m.d.comb += [self.weight[t].eq(weight),
                             self.en[t].eq(row_v & operand.bit_select(xp, 1))]
            else:
                m.d.comb += [self.weight[t].as_value().eq(row), self.en[t].eq(row_v)]
            nonzero.append(row_v & (operand != 0))
        with m.If(first_plane):
            m.d.sync += rows_done.eq(rows_done + 1)
        with m.If(self.clear):
            m.d.sync += [rows_done.eq(0), gap.eq(0), s1_valid.eq(0), beat.eq(0)]
        m.d.comb += [
            self.done.eq((count == n_act) & ~s1_valid & (rows_done == n_act) & ~row_v),
            self.reads.eq(first_plane), self.useful.eq(sum(nonzero)),
        ]
        return m


def feed_class(hw: HardwareParams) -> type[BroadcastFeed | RowParallelFeed | ExternalFeed]:
    """The feed of ``hw``: external weights, else the config's ``array.dataflow``."""
    if hw.external_weights:
        return ExternalFeed
    return RowParallelFeed if hw.array.dataflow == "row_parallel" else BroadcastFeed
