"""Spike-detection unit: builds the next layer's list of active inputs and its statistics."""

from __future__ import annotations

from amaranth import Module, Signal, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

__all__ = ["SpikeDetector"]


class SpikeDetector(wiring.Component):
    """Watches a layer's output words as they are written back, one neuron per cycle.

    A neuron whose word (its spike train, or residual spike counts, over the window) is
    non-zero is appended to the active list: silent neurons never reach the next layer's
    array. Per time step it sums the word lanes (``S1``, the LayerNorm's spike count) and
    their squares (``S2``, needed only for residual counts), and it counts spikes.

    Ports
    -----
    clear : In(1)
        Start a new layer: empty the list and zero the sums.
    valid : In(1), index : In(unsigned), word : In(ArrayLayout(unsigned(lane_bits), rows))
        One output word of neuron ``index``.
    spikes : In(unsigned(rows))
        The neuron's new spikes, one bit per time step (for the event counters).
    list_addr, list_data, list_en : Out
        Write port drive of the list memory.
    length : Out(unsigned)
        Entries in the list so far.
    s1, s2 : Out(ArrayLayout(unsigned, rows))
        Per-step sums of the lanes and of their squares.
    spike_count : Out(ArrayLayout(unsigned(32), rows))
        Spikes per time step seen since ``clear``.
    row_en, row_addr, row_length : Out, only with ``per_row``
        One list per time step for the row-parallel dataflow: row ``t`` lists the neurons
        whose lane ``t`` is non-zero. ``row_en[t]`` writes ``list_data`` (the index) at
        ``row_addr[t]`` of list ``t``; ``row_length[t]`` counts its entries.

    Latency: ``list_en`` is combinational from ``valid``; the sums and ``length`` update on
    the next cycle. Throughput one word per cycle.
    """

    def __init__(self, *, rows: int, lane_bits: int, index_bits: int, s1_bits: int,
                 s2_bits: int, per_row: bool = False):
        self.rows, self.per_row = rows, per_row
        extra = {}
        if per_row:
            extra = {"row_en": Out(rows),
                     "row_addr": Out(data.ArrayLayout(unsigned(index_bits), rows)),
                     "row_length": Out(data.ArrayLayout(unsigned(index_bits), rows))}
        super().__init__({
            **extra,
            "clear": In(1), "valid": In(1), "index": In(unsigned(index_bits)),
            "word": In(data.ArrayLayout(unsigned(lane_bits), rows)),
            "spikes": In(unsigned(rows)),
            "list_addr": Out(unsigned(index_bits)), "list_data": Out(unsigned(index_bits)),
            "list_en": Out(1), "length": Out(unsigned(index_bits)),
            "s1": Out(data.ArrayLayout(unsigned(s1_bits), rows)),
            "s2": Out(data.ArrayLayout(unsigned(s2_bits), rows)),
            "spike_count": Out(data.ArrayLayout(unsigned(32), rows)),
        })

    def elaborate(self, platform):
        m = Module()
        active = Signal()
        m.d.comb += [
            active.eq(self.word.as_value() != 0),
            self.list_addr.eq(self.length),
            self.list_data.eq(self.index),
            self.list_en.eq(self.valid & active),
        ]
        if self.per_row:
            for t in range(self.rows):
                lane_on = self.word[t] != 0
                m.d.comb += [self.row_addr[t].eq(self.row_length[t]),
                             self.row_en[t].eq(self.valid & lane_on)]
                with m.If(self.clear):
                    m.d.sync += self.row_length[t].eq(0)
                with m.Elif(self.valid & lane_on):
                    m.d.sync += self.row_length[t].eq(self.row_length[t] + 1)
        with m.If(self.clear):
            m.d.sync += self.length.eq(0)
            for t in range(self.rows):
                m.d.sync += [self.s1[t].eq(0), self.s2[t].eq(0), self.spike_count[t].eq(0)]
        with m.Elif(self.valid):
            with m.If(active):
                m.d.sync += self.length.eq(self.length + 1)
            for t in range(self.rows):
                lane = self.word[t]
                m.d.sync += [self.s1[t].eq(self.s1[t] + lane),
                             self.s2[t].eq(self.s2[t] + lane * lane),
                             self.spike_count[t].eq(self.spike_count[t] + self.spikes[t])]
        return m
