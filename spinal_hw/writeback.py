"""The back engine: drains the neuron units of a tile and writes the tile back."""

from __future__ import annotations

from amaranth import Array, Module, Mux, Signal, Value, signed, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from .neuron import NeuronUnit, saturate
from .params import HardwareParams

__all__ = ["WriteBack", "adds_residual", "membrane_columns", "old_buffers"]


def old_buffers(hw: HardwareParams) -> tuple[int, ...]:
    """The output buffers whose old words some layer adds its spikes to (a residual block):
    layer ``k`` writes buffer ``k % 2`` and reads the old word from buffer ``1 - k % 2``.

    Only these buffers get an old-word read port: a single residual block reads one buffer
    only, and a port kept for the other (its data crosses into the write-back, where Yosys
    cannot see that the layer's parity never selects it) costs its read register and
    LUT RAM, which the one-module design folded away.
    """
    return tuple(sorted({1 - layer.index % 2 for layer in hw.layers
                         if hw.net.residual and layer.q.kind == "lif" and layer.index > 0}))


def membrane_columns(hw: HardwareParams) -> int:
    """Columns whose membranes the write-back keeps, ``T`` per column: only the output layer
    reads them, and its tiles use the first ``min(columns, d_out)`` columns only.

    A register kept for every column (the upstream output layer takes 7 of 160) costs its
    ``T x membrane_bits`` flip-flops and a wider select on the way to the action registers.
    """
    return min(hw.array.columns, hw.layers[-1].n_out)


def adds_residual(hw: HardwareParams) -> bool:
    """Whether some layer adds its spikes to the previous layer's counts (a residual
    block): only then does the write-back read the buffer's old words."""
    return bool(old_buffers(hw))


class WriteBack(wiring.Component):
    """The write-back of one tile, concurrent with the front's next tile.

    While the front feeds a tile's ``T`` steps into the neuron units, the unit results
    (``unit_valid``: one step of every column) land in the write-back registers, one spike
    bit per column and step, and one membrane per step of the columns the output layer uses
    (:func:`membrane_columns`). After ``start`` the engine waits ``DRAIN``
    cycles for the last step, then writes one neuron per cycle, ``cols`` of them: a spiking
    layer's word (its spike train, plus the old word of the buffer for a residual layer)
    into the output buffer of parity ``par`` through the spike detector; the output layer's
    membranes plus the output bias, saturated, into the action registers.

    Ports
    -----
    start : In(1)
        The front has fed the tile's last step: drain, then write back.
    idle : Out(1)
        No tile in the engine; the front may load the units' next tile.
    load : In(1)
        The front takes a new tile into the units (the results start at step 0).
    cols, base : In
        Neurons in the tile and the index of its first neuron.
    par, lif, res_add : In(1)
        The layer's buffer parity, whether it spikes (else it is the output layer) and
        whether its spikes add to the buffer's old counts (``res_add`` only where some
        layer does, :func:`adds_residual`).
    unit_valid : In(1), unit_spk : In(units), unit_mem : In(ArrayLayout(signed, units))
        The neuron units' outputs (:attr:`~spinal_hw.params.HardwareParams.neuron_units`):
        with shared units (``array.neuron_share`` > 1), each unit's columns in turn, ``T``
        steps each.
    unit_col : Out
        Which of its columns the units' results belong to (only with shared units).
    out_bias : In(ArrayLayout(signed(membrane_bits), columns))
        The tile's output biases (the constant memory's row).
    old_addr, old_data : Out, In
        Read port of the output buffers a residual layer reads the old word from, one word
        per buffer of :attr:`old_buffers` (:func:`old_buffers`; only with ``res_add``).
    y_addr, y_data, y_en : Out
        Write port of the two output buffers (``y_en[b]`` for buffer ``b``).
    det_valid, det_index, det_word, det_spikes : Out
        The spike detector's input (:class:`spinal_hw.spike_detect.SpikeDetector`).
    act_valid, sat_hits : Out
        An action word is written this cycle, and how many of its steps saturated.
    act_t, act_k : In; action : Out(signed(membrane_bits))
        Read port of the action registers: step ``act_t``, output ``act_k``.

    Timing: busy from ``start`` for :meth:`cycles` cycles (``DRAIN`` = the units'
    ``NeuronUnit.LATENCY``, then ``cols + 1``), one neuron written per cycle; one tile at a
    time (``idle`` again on the cycle after).
    """

    DRAIN = NeuronUnit.LATENCY

    def __init__(self, hw: HardwareParams):
        self.hw = hw
        T, C, mb, yb = hw.rows, hw.array.columns, hw.num.membrane_bits, hw.count_bits
        idx = unsigned(hw.index_bits)
        tiles = max(layer.tiles for layer in hw.layers)
        # Design constants stay out of the ports, so that synthesis folds them as it did
        # in one module: without residual layers the old word is never read.
        self.old_buffers = old_buffers(hw)
        self.residual = bool(self.old_buffers)
        residual = {"res_add": In(1), "old_addr": Out(idx),
                    "old_data": In(data.ArrayLayout(unsigned(T * yb),
                                                    len(self.old_buffers) or 1))}
        super().__init__({
            **(residual if self.residual else {}),
            "start": In(1), "idle": Out(1), "load": In(1),
            "cols": In(range(C + 1)), "base": In(range(tiles * C + 1)),
            "par": In(1), "lif": In(1),
            "unit_valid": In(1), "unit_spk": In(hw.neuron_units),
            "unit_mem": In(data.ArrayLayout(signed(mb), hw.neuron_units)),
            **({"unit_col": Out(range(hw.array.neuron_share))}
               if hw.array.neuron_share > 1 else {}),
            "out_bias": In(data.ArrayLayout(signed(mb), C)),
            "y_addr": Out(idx), "y_data": Out(unsigned(T * yb)), "y_en": Out(2),
            "det_valid": Out(1), "det_index": Out(idx),
            "det_word": Out(data.ArrayLayout(unsigned(yb), T)), "det_spikes": Out(T),
            "act_valid": Out(1),
            "sat_hits": Out(Value.cast(sum(Signal() for _ in range(T))).shape()),
            "act_t": In(range(T + 1)), "act_k": In(range(hw.layers[-1].n_out + 1)),
            "action": Out(signed(mb)),
        })

    @classmethod
    def cycles(cls, cols: int) -> int:
        """Cycles from ``start`` until the engine is idle again, for a tile of ``cols``."""
        return cls.DRAIN + cols + 1

    def elaborate(self, platform):
        m = Module()
        hw = self.hw
        T, C, mb, yb = hw.rows, hw.array.columns, hw.num.membrane_bits, hw.count_bits
        out_slots = hw.layers[-1].tiles * C
        spk_reg = [Signal(T, name=f"spk_{c}") for c in range(C)]
        keep = membrane_columns(hw)
        mem_reg = [[Signal(signed(mb), name=f"memout_{c}_{t}") for t in range(T)]
                   for c in range(keep)]
        out_reg = Array(Array(Signal(signed(mb), name=f"out_{t}_{k}") for k in range(out_slots))
                        for t in range(T))
        out_t = Signal(range(T + 1))
        bcount = Signal(range(max(C, self.DRAIN) + 2))

        # The units' results of the tile, one step per cycle.
        share = hw.array.neuron_share
        if share == 1:
            with m.If(self.unit_valid):
                m.d.sync += out_t.eq(out_t + 1)
                for c in range(C):
                    m.d.sync += spk_reg[c].bit_select(out_t, 1).eq(self.unit_spk[c])
                    if c < keep:
                        for t in range(T):
                            with m.If(out_t == t):
                                m.d.sync += mem_reg[c][t].eq(self.unit_mem[c])
            with m.If(self.load):
                m.d.sync += out_t.eq(0)
        else:
            # Unit u serves columns u * share + k, k = out_k, one after the other.
            out_k = Signal(range(share), name="out_k")
            m.d.comb += self.unit_col.eq(out_k)
            with m.If(self.unit_valid):
                m.d.sync += out_t.eq(Mux(out_t == T - 1, 0, out_t + 1))
                with m.If(out_t == T - 1):
                    m.d.sync += out_k.eq(out_k + 1)
                for u in range(hw.neuron_units):
                    for k in range(share):
                        c = u * share + k
                        with m.If(out_k == k):
                            m.d.sync += spk_reg[c].bit_select(out_t, 1).eq(self.unit_spk[u])
                            if c < keep:
                                for t in range(T):
                                    with m.If(out_t == t):
                                        m.d.sync += mem_reg[c][t].eq(self.unit_mem[u])
            with m.If(self.load):
                m.d.sync += [out_t.eq(0), out_k.eq(0)]

        wb_issue = Signal()
        wb_v = Signal()
        wb_c = Signal(range(C + 1))
        m.d.sync += [wb_v.eq(wb_issue), wb_c.eq(bcount)]
        spk_sel = Signal(T)
        m.d.comb += spk_sel.eq(Array(spk_reg)[wb_c])
        new_word = Signal(data.ArrayLayout(unsigned(yb), T))
        if self.residual:
            m.d.comb += self.old_addr.eq(self.base + bcount)
            # With one buffer read, the parity of every residual layer selects it.
            word = (Mux(self.par, self.old_data[0], self.old_data[1])
                    if len(self.old_buffers) == 2 else self.old_data[0])
            old = data.View(data.ArrayLayout(unsigned(yb), T), word)
            for t in range(T):
                m.d.comb += new_word[t].eq(Mux(self.res_add, old[t], 0) + spk_sel[t])
        else:
            for t in range(T):
                m.d.comb += new_word[t].eq(spk_sel[t])
        wb_index = Signal(unsigned(hw.index_bits))
        m.d.comb += wb_index.eq(self.base + wb_c)
        det_valid = wb_v & self.lif
        m.d.comb += [
            self.det_valid.eq(det_valid), self.det_index.eq(wb_index),
            self.det_word.eq(new_word), self.det_spikes.eq(spk_sel),
            self.y_addr.eq(wb_index), self.y_data.eq(new_word.as_value()),
        ]
        for b in range(2):
            m.d.comb += self.y_en[b].eq(det_valid & (self.par == b))
        mem_sel = [Signal(signed(mb), name=f"mem_sel_{t}") for t in range(T)]
        obias = Signal(signed(mb))
        # Only the output layer reads these selects, and its wb_c stays below keep.
        for t in range(T):
            m.d.comb += mem_sel[t].eq(Array(mem_reg[c][t] for c in range(keep))[wb_c])
        m.d.comb += obias.eq(Array(self.out_bias[c] for c in range(keep))[wb_c])
        act_valid = wb_v & ~self.lif
        hits = []
        with m.If(act_valid):
            for t in range(T):
                val, hit = saturate(m, mem_sel[t] + obias, mb, f"act{t}")
                m.d.sync += out_reg[t][wb_index].eq(val)
                hits.append(hit)
        m.d.comb += [self.act_valid.eq(act_valid), self.sat_hits.eq(sum(hits)),
                     self.action.eq(out_reg[self.act_t][self.act_k])]

        # Drain the units, then write the tile back.
        with m.FSM(name="back"):
            with m.State("IDLE"):
                m.d.comb += self.idle.eq(1)
                with m.If(self.start):
                    m.d.sync += bcount.eq(0)
                    m.next = "DRAIN"
            with m.State("DRAIN"):
                m.d.sync += bcount.eq(bcount + 1)
                with m.If(bcount == self.DRAIN - 1):
                    m.d.sync += bcount.eq(0)
                    m.next = "WB"
            with m.State("WB"):
                m.d.comb += wb_issue.eq(bcount < self.cols)
                m.d.sync += bcount.eq(bcount + 1)
                with m.If(bcount == self.cols):
                    m.next = "IDLE"
        return m
