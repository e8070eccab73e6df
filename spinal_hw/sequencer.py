"""The layer sequencer: the front engine's state machine, from the input words to the
action words, and the per-layer constants it selects."""

from __future__ import annotations

from amaranth import Array, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from . import memimage
from .feed import ExternalFeed, feed_class, sign_plane
from .gain import GainUnit
from .neuron import NeuronUnit
from .params import HardwareParams
from .writeback import adds_residual

__all__ = ["Sequencer", "has_gain_tables", "has_partial_tiles"]


def has_partial_tiles(hw: HardwareParams) -> bool:
    """Whether some layer's last tile has fewer than ``columns`` neurons (else every tile
    is full and its neuron count a design constant)."""
    return any(layer.n_out % hw.array.columns for layer in hw.layers)


def has_gain_tables(hw: HardwareParams) -> bool:
    """Whether some LayerNorm layer reads its gains from the table memory."""
    return any(layer.q.gain_table.size for layer in hw.layers)


def _detector_sums(hw: HardwareParams) -> tuple[int, int]:
    """Widths of the spike detector's per-step sums ``S1`` and ``S2``."""
    y_max = 2 ** hw.count_bits - 1
    return (max(1, (hw.max_width * y_max).bit_length()),
            max(1, (hw.max_width * y_max ** 2).bit_length()))


class Sequencer(wiring.Component):
    """The front engine: loads an inference's input words, runs the layers tile by tile
    (``docs/architecture.md``, the module docstring of :mod:`spinal_hw.core`) and streams
    the action words out.

    Per layer: ``LAYER`` (:data:`LAYER_CYCLES`) takes the spike detector's lists, sums and
    spike counts and clears it; ``GAIN`` (LayerNorm layers, :meth:`gain_cycles`) fills the
    per-step gains from the gain table or the gain unit; per tile ``TILE``
    (:data:`TILE_CYCLES`) clears the accumulators, ``ACC`` runs the feed, ``NEU_WAIT`` waits
    for the back engine then (:data:`LOAD_CYCLES`) hands the tile over and ``NEU`` feeds the
    ``T`` steps of each of a unit's columns into the neuron units (:meth:`neu_cycles`);
    ``FLUSH`` waits for the back engine, then (:data:`FLUSH_CYCLES`) moves to the next layer
    or to ``OUTPUT``.

    Ports
    -----
    tokens : In(stream.Signature(signed(input_bits)))
    actions : Out(stream.Signature(signed(membrane_bits)))
        The top's streams; ``action`` (In) is the word at ``act_t``, ``act_k`` (Out).
    busy, done, cycles, skipped_inputs, spike_counts : Out
        The top's status and the counters kept here (``SpinalAccelerator``).
    start : Out(1)
        The inference starts (its last input word is taken): clear the other counters.
    load_addr, load_data, load_en : Out
        Write port of the input-word memory: the word taken (the top writes it to every
        lane, so that synthesis sees the lanes' copies), ``load_en`` per time-step lane.
    layer, par, n_in, first, lif, norm, res_add, prod_shift : Out
        The current layer, its buffer parity and constants (``res_add`` only where some
        layer adds residual counts).
    index, wrow, issue, row_len : Out
        The feed's controls (:mod:`spinal_hw.feed`): the input counter, the tile's first
        weight row, issue (not with the external feed), the rows' list lengths (row
        parallel only).
    n, run, feed_clear : Out; advance, feed_done : In
        The external feed's controls: the tile's inputs, ``ACC``, ``TILE``; the feed
        advances ``index`` and says when the tile is accumulated.
    pe_clear : Out(1)
        Zero the accumulators (``TILE``).
    det_clear : Out(1); det_length, det_row_length, det_s1, det_s2, det_spike_count : In
        The spike detector.
    gain_addr : Out; gain_data : In
        Read port of the gain tables (only where a layer has one, :func:`has_gain_tables`).
    gu_start, gu_n, gu_s1, gu_s2, gu_eps, gu_shift : Out; gu_done, gu_g : In
        The gain unit, only for residual LayerNorm layers.
    const_addr : Out
        Row of the constant memories: the tile in the neuron units (switching a cycle
        early, with ``neu_load``, so that the tile's first step sees its constants).
    step_valid, step, step_s1, step_g : Out
        A time step enters the neuron units, with its spike count and gain; ``step_s1`` is
        a register, read a cycle ahead at ``next_step``.
    next_step : Out
        The step that enters the neuron units in the next cycle, where that is a ``NEU``
        cycle: the top reads the accumulators there a cycle ahead into a register, so that
        no path runs from this FSM's state through the step select into a unit's multiplier.
    step_col, next_col : Out
        Which of its ``array.neuron_share`` columns each unit takes (only where units are
        shared), now and in the next cycle: a unit runs one column's ``T`` steps, then the
        next column's.
    neu_load, back_start, cols, ncols, nbase : Out; back_idle : In
        The back engine (:class:`spinal_hw.writeback.WriteBack`): the tile being loaded into
        the units, the start of its drain; the front tile's neurons (``cols``, only where a
        tile can be partial, :func:`has_partial_tiles`; else ``columns``) and the units'
        tile's, and the units' tile's first neuron.

    Timing: the states' cycles are the class constants and :meth:`gain_cycles`;
    :func:`spinal_hw.cycle_model.layer_cycles` adds them up with the feed's and the back
    engine's. One inference at a time.
    """

    #: ``LAYER``: select the layer, take the detector's lists and sums.
    LAYER_CYCLES = 1
    #: ``TILE``: clear the accumulators.
    TILE_CYCLES = 1
    #: ``NEU_WAIT`` once the back engine is idle: take the tile's constants.
    LOAD_CYCLES = 1
    #: ``FLUSH`` once the back engine is idle.
    FLUSH_CYCLES = 1

    def __init__(self, hw: HardwareParams):
        self.hw = hw
        num, layers = hw.num, hw.layers
        T, C = hw.rows, hw.array.columns
        idx = unsigned(hw.index_bits)
        self.row_par = hw.array.dataflow == "row_parallel"
        self.ext = hw.external_weights
        self.gain_unit = bool(hw.counts_norm_layers)
        s1_bits, s2_bits = _detector_sums(hw)
        tiles = max(lay.tiles for lay in layers)
        gbase = range(max(1, len(memimage.gain_rows(hw))) + 1)
        members = {
            "tokens": In(stream.Signature(signed(num.input_bits))),
            "actions": Out(stream.Signature(signed(num.membrane_bits))),
            "action": In(signed(num.membrane_bits)),
            "act_t": Out(range(T + 1)), "act_k": Out(range(layers[-1].n_out + 1)),
            "busy": Out(1), "done": Out(1), "start": Out(1),
            "cycles": Out(32), "skipped_inputs": Out(32),
            "spike_counts": Out(data.ArrayLayout(unsigned(32), len(hw.spike_layers) * T)),
            "load_addr": Out(range(layers[0].n_in + 1)),
            "load_data": Out(unsigned(num.input_bits)), "load_en": Out(T),
            "layer": Out(range(len(layers))), "par": Out(1),
            "n_in": Out(range(hw.max_width + 1)),
            "first": Out(1), "lif": Out(1), "norm": Out(1),
            "prod_shift": Out(range(max(lay.q.prod_shift for lay in layers) + 1)),
            "index": Out(range(max(hw.max_width, self.neu_cycles(hw) + NeuronUnit.LATENCY, C)
                               + 4)),
            "wrow": Out(range(hw.weight_rows + 1)), "pe_clear": Out(1),
            "det_clear": Out(1), "det_length": In(idx),
            "det_s1": In(data.ArrayLayout(unsigned(s1_bits), T)),
            "det_s2": In(data.ArrayLayout(unsigned(s2_bits), T)),
            "det_spike_count": In(data.ArrayLayout(unsigned(32), T)),
            "const_addr": Out(range(hw.const_rows + tiles + 1)),
            "step_valid": Out(1), "step": Out(range(T)), "next_step": Out(range(T)),
            "step_s1": Out(unsigned(s1_bits)), "step_g": Out(unsigned(num.gain_bits)),
            "neu_load": Out(1), "back_start": Out(1), "back_idle": In(1),
            "ncols": Out(range(C + 1)),
            "nbase": Out(range(tiles * C + 1)),
        }
        # Design constants stay out of the ports, so that synthesis folds them where they
        # are used as it did in one module.
        if adds_residual(hw):
            members["res_add"] = Out(1)
        if hw.array.neuron_share > 1:
            members["step_col"] = Out(range(hw.array.neuron_share))
            members["next_col"] = Out(range(hw.array.neuron_share))
        if has_partial_tiles(hw):
            members["cols"] = Out(range(C + 1))
        if has_gain_tables(hw):
            members.update({"gain_addr": Out(max(len(Signal(gbase)), s1_bits) + 1),
                            "gain_data": In(unsigned(num.gain_bits))})
        if self.row_par:
            members.update({"row_len": Out(data.ArrayLayout(idx, T)),
                            "det_row_length": In(data.ArrayLayout(idx, T))})
        if self.ext:
            members.update({"n": Out(range(hw.max_width + 1)), "run": Out(1),
                            "feed_clear": Out(1), "advance": In(1), "feed_done": In(1)})
            if hw.bit_serial:
                members["planes"] = Out(range(hw.max_planes + 1))
        else:
            members["issue"] = Out(1)
            if hw.bit_serial:
                members.update({"plane": Out(range(hw.max_planes)), "negate": Out(1)})
        if self.gain_unit:
            members.update({
                "gu_start": Out(1), "gu_n": Out(range(hw.max_width + 1)),
                "gu_s1": Out(unsigned(s1_bits)), "gu_s2": Out(unsigned(s2_bits)),
                "gu_eps": Out(range(max(lay.q.eps_int for lay in layers) + 1)),
                "gu_shift": Out(range(max(lay.q.gain_shift for lay in layers) + 1)),
                "gu_done": In(1), "gu_g": In(unsigned(num.gain_bits)),
            })
        super().__init__(members)

    @staticmethod
    def neu_cycles(hw: HardwareParams) -> int:
        """``NEU`` cycles of a tile: ``T`` steps for each column a unit serves."""
        return hw.rows * hw.array.neuron_share

    @staticmethod
    def gain_cycles(hw: HardwareParams, layer) -> int:
        """``GAIN`` cycles of ``layer`` (a :class:`~spinal_hw.params.LayerHW`): ``T + 1``
        table reads on binary spikes; ``T`` gain-unit runs (:meth:`GainUnit.cycles` and one
        to take the result) on residual counts; none without LayerNorm."""
        if not layer.q.norm:
            return 0
        if layer.q.source == "counts":
            return hw.rows * (GainUnit.cycles(hw.gain_root_bits, hw.gain_num_bits) + 1)
        return hw.rows + 1

    def elaborate(self, platform):
        m = Module()
        hw = self.hw
        T, C = hw.rows, hw.array.columns
        gb = hw.num.gain_bits
        layers = hw.layers
        n_layers = len(layers)
        d_in = layers[0].n_in
        d_out = layers[-1].n_out
        idx_bits = hw.index_bits
        s1_bits, s2_bits = _detector_sums(hw)
        row_par, ext = self.row_par, self.ext
        lanes_n = T if row_par else 1
        feed_latency = None if ext else feed_class(hw).LATENCY
        assert ext == (feed_class(hw) is ExternalFeed)

        # ---- per-layer constants, selected by the layer register -------------------------
        layer = Signal(range(n_layers))
        k_n_in = Signal(range(hw.max_width + 1))
        k_tiles = Signal(range(max(lay.tiles for lay in layers) + 1))
        k_wbase = Signal(range(hw.weight_rows + 1))
        k_cbase = Signal(range(hw.const_rows + 1))
        k_gbase = Signal(range(max(1, len(memimage.gain_rows(hw))) + 1))
        k_last_cols = Signal(range(C + 1))
        k_norm, k_lif, k_counts, k_res_add, k_first = (Signal(name=n) for n in (
            "k_norm", "k_lif", "k_counts", "k_res_add", "k_first"))
        k_shift = Signal(range(max(lay.q.prod_shift for lay in layers) + 1))
        k_gshift = Signal(range(max(lay.q.gain_shift for lay in layers) + 1))
        k_eps = Signal(range(max(lay.q.eps_int for lay in layers) + 1))
        if hw.bit_serial:
            k_planes = Signal(range(hw.max_planes + 1), name="k_planes")
        with m.Switch(layer):
            for lay in layers:
                q = lay.q
                with m.Case(lay.index):
                    m.d.comb += [
                        k_n_in.eq(q.n_in), k_tiles.eq(lay.tiles), k_wbase.eq(lay.weight_base),
                        k_cbase.eq(lay.const_base), k_gbase.eq(lay.gain_base),
                        k_last_cols.eq(lay.columns_in_tile(lay.tiles - 1, C)),
                        k_norm.eq(q.norm), k_lif.eq(q.kind == "lif"),
                        k_counts.eq(q.source == "counts"),
                        k_res_add.eq(hw.net.residual and q.kind == "lif" and lay.index > 0),
                        k_first.eq(lay.index == 0),
                        k_shift.eq(q.prod_shift), k_gshift.eq(q.gain_shift),
                        k_eps.eq(q.eps_int),
                    ]
                    if hw.bit_serial:
                        m.d.comb += k_planes.eq(hw.planes(lay))

        # ---- state ------------------------------------------------------------------------
        par = layer[0]  # layer k writes buffer k % 2 and reads buffer (k - 1) % 2
        tile = Signal.like(k_tiles)
        tile_wrow = Signal.like(k_wbase)  # weight row of input 0 of this tile
        tile_base = Signal.like(self.nbase)
        ntile_base = Signal.like(tile_base)
        ncols = Signal(range(C + 1))
        neu_load = Signal()
        cols = Signal(range(C + 1))
        # The tile in the neuron units and write-back (the back engine) while the front
        # accumulates the next one.
        ntile = Signal.like(k_tiles)
        cur_len = Signal(unsigned(idx_bits))
        row_len = [Signal(unsigned(idx_bits), name=f"row_len_{t}") for t in range(lanes_n)]
        cur_s1 = Array(Signal(unsigned(s1_bits), name=f"cur_s1_{t}") for t in range(T))
        cur_s2 = Array(Signal(unsigned(s2_bits), name=f"cur_s2_{t}") for t in range(T))
        g_cur = Array(Signal(unsigned(gb), name=f"g_{t}") for t in range(T))
        count = Signal.like(self.index)
        n_act = Signal(range(hw.max_width + 1))
        load_j = Signal(range(d_in + 1))
        load_t = Signal(range(T + 1))
        o_t = Signal(range(T + 1))
        o_k = Signal(range(d_out + 1))
        gain_started = Signal()
        share = hw.array.neuron_share
        if share > 1:
            neu_t = Signal(range(T), name="neu_t")
            neu_k = Signal(range(share), name="neu_k")

        m.d.comb += cols.eq(Mux(tile == k_tiles - 1, k_last_cols, C))
        if row_par:
            # The tile's issue phase lasts as long as the longest row list.
            longest = row_len[0]
            for t in range(1, T):
                longest = Mux(row_len[t] > longest, row_len[t], longest)
            m.d.comb += n_act.eq(Mux(k_first, k_n_in, longest))
            m.d.comb += [self.row_len[t].eq(row_len[t]) for t in range(T)]
        else:
            m.d.comb += n_act.eq(Mux(k_first, k_n_in, cur_len))
        m.d.comb += [
            self.layer.eq(layer), self.par.eq(par), self.n_in.eq(k_n_in),
            self.first.eq(k_first), self.lif.eq(k_lif), self.norm.eq(k_norm),
            self.prod_shift.eq(k_shift), self.index.eq(count), self.wrow.eq(tile_wrow),
            self.ncols.eq(ncols), self.nbase.eq(ntile_base),
            self.neu_load.eq(neu_load), self.act_t.eq(o_t), self.act_k.eq(o_k),
            # The constants follow the back engine's tile; the cycle it takes a new tile
            # (the engine idle) they switch a cycle early, so that its first step sees them.
            self.const_addr.eq(k_cbase + Mux(neu_load, tile, ntile)),
            self.step_g.eq(g_cur[self.step]),
        ]
        # The layer's sums are taken in LAYER, long before its first NEU cycle.
        m.d.sync += self.step_s1.eq(cur_s1[self.next_step])
        if "res_add" in self.signature.members:
            m.d.comb += self.res_add.eq(k_res_add)
        if "cols" in self.signature.members:
            m.d.comb += self.cols.eq(cols)
        if ext:
            m.d.comb += self.n.eq(n_act)
            with m.If(self.advance):
                m.d.sync += count.eq(count + 1)
            if hw.bit_serial:
                m.d.comb += self.planes.eq(k_planes)
        elif hw.bit_serial:
            # The bit-plane of the input at ``index``.
            plane = Signal.like(self.plane)
            m.d.comb += [self.plane.eq(plane),
                         self.negate.eq(sign_plane(k_first, plane, k_planes))]

        counting = Signal()
        m.d.comb += self.busy.eq(0)
        m.d.sync += self.done.eq(0)
        with m.If(counting):
            m.d.sync += self.cycles.eq(self.cycles + 1)

        m.d.comb += self.det_clear.eq(0)
        if self.gain_unit:
            m.d.comb += [self.gu_n.eq(k_n_in), self.gu_s1.eq(cur_s1[count]),
                         self.gu_s2.eq(cur_s2[count]), self.gu_eps.eq(k_eps),
                         self.gu_shift.eq(k_gshift), self.gu_start.eq(0)]
        gain_data = 0
        if "gain_addr" in self.signature.members:
            m.d.comb += self.gain_addr.eq(k_gbase + cur_s1[count])
            gain_data = self.gain_data
        with m.FSM():
            with m.State("LOAD"):
                m.d.comb += self.tokens.ready.eq(1)
                with m.If(self.tokens.valid):
                    m.d.comb += [
                        self.load_addr.eq(load_j),
                        self.load_data.eq(self.tokens.payload),
                        self.load_en.eq(1 << load_t),
                    ]
                    last_j = load_j == d_in - 1
                    m.d.sync += load_j.eq(Mux(last_j, 0, load_j + 1))
                    with m.If(last_j):
                        m.d.sync += load_t.eq(load_t + 1)
                        with m.If(load_t == T - 1):
                            m.d.comb += self.start.eq(1)
                            m.d.sync += [load_t.eq(0), layer.eq(0), self.cycles.eq(0),
                                         self.skipped_inputs.eq(0)]
                            for k in range(len(hw.spike_layers) * T):
                                m.d.sync += self.spike_counts[k].eq(0)
                            m.next = "LAYER"
                with m.If(self.tokens.valid | (load_j != 0) | (load_t != 0)):
                    m.d.comb += self.busy.eq(1)
            with m.State("LAYER"):
                m.d.comb += [counting.eq(1), self.busy.eq(1), self.det_clear.eq(1)]
                m.d.sync += [cur_len.eq(self.det_length), tile.eq(0), tile_wrow.eq(k_wbase),
                             tile_base.eq(0), count.eq(0), gain_started.eq(0)]
                if row_par:
                    m.d.sync += [row_len[t].eq(self.det_row_length[t]) for t in range(T)]
                for t in range(T):
                    m.d.sync += [cur_s1[t].eq(self.det_s1[t]), cur_s2[t].eq(self.det_s2[t])]
                with m.Switch(layer):
                    # Entering layer k, the detector holds the spikes of layer k - 1.
                    for k in range(1, len(hw.spike_layers) + 1):
                        with m.Case(k):
                            for t in range(T):
                                m.d.sync += self.spike_counts[(k - 1) * T + t].eq(
                                    self.det_spike_count[t])
                with m.If(k_norm):
                    m.next = "GAIN"
                with m.Else():
                    m.next = "TILE"
            with m.State("GAIN"):
                m.d.comb += [counting.eq(1), self.busy.eq(1)]
                with m.If(k_counts):
                    if self.gain_unit:
                        with m.If(~gain_started):
                            m.d.comb += self.gu_start.eq(1)
                            m.d.sync += gain_started.eq(1)
                        with m.If(self.gu_done):
                            m.d.sync += [g_cur[count].eq(self.gu_g), gain_started.eq(0),
                                         count.eq(count + 1)]
                            with m.If(count == T - 1):
                                m.d.sync += count.eq(0)
                                m.next = "TILE"
                with m.Else():
                    with m.If(count != 0):
                        m.d.sync += g_cur[count - 1].eq(gain_data)
                    m.d.sync += count.eq(count + 1)
                    with m.If(count == T):
                        m.d.sync += count.eq(0)
                        m.next = "TILE"
            with m.State("TILE"):
                m.d.comb += [counting.eq(1), self.busy.eq(1), self.pe_clear.eq(1)]
                if ext:
                    m.d.comb += self.feed_clear.eq(1)
                if row_par:
                    # Skipped input slots: one per row and input that row did not list.
                    skipped = Mux(k_first, 0, T * k_n_in - sum(row_len))
                else:
                    skipped = k_n_in - n_act
                m.d.sync += [count.eq(0),
                             self.skipped_inputs.eq(self.skipped_inputs + skipped)]
                m.next = "ACC"
            with m.State("ACC"):
                m.d.comb += [counting.eq(1), self.busy.eq(1)]
                if ext:
                    m.d.comb += self.run.eq(1)
                    with m.If(self.feed_done):
                        m.d.sync += count.eq(0)
                        m.next = "NEU_WAIT"
                else:
                    m.d.comb += self.issue.eq(count < n_act)
                    if hw.bit_serial:
                        # An input is issued for its planes, then the next one.
                        with m.If((count < n_act) & (plane != k_planes - 1)):
                            m.d.sync += plane.eq(plane + 1)
                        with m.Else():
                            m.d.sync += [plane.eq(0), count.eq(count + 1)]
                    else:
                        m.d.sync += count.eq(count + 1)
                    with m.If(count == n_act + feed_latency - 1):
                        m.d.sync += count.eq(0)
                        m.next = "NEU_WAIT"
            with m.State("NEU_WAIT"):
                # The units and the write-back registers still serve the previous tile.
                m.d.comb += [counting.eq(1), self.busy.eq(1)]
                with m.If(self.back_idle):
                    m.d.comb += neu_load.eq(1)
                    m.d.sync += [ntile.eq(tile), ntile_base.eq(tile_base), ncols.eq(cols),
                                 count.eq(0)]
                    if share > 1:
                        m.d.sync += [neu_t.eq(0), neu_k.eq(0)]
                    # The first step comes next: step 0 of column 0 (the defaults).
                    m.next = "NEU"
            with m.State("NEU"):
                m.d.comb += [counting.eq(1), self.busy.eq(1), self.step_valid.eq(1)]
                m.d.sync += count.eq(count + 1)
                if share > 1:
                    # Column-major: a unit's column takes its T steps back to back, so
                    # that the membrane recurrence stays inside the unit.
                    m.d.comb += [self.step.eq(neu_t), self.step_col.eq(neu_k),
                                 self.next_step.eq(Mux(neu_t == T - 1, 0, neu_t + 1)),
                                 self.next_col.eq(Mux(neu_t == T - 1, neu_k + 1, neu_k))]
                    m.d.sync += neu_t.eq(Mux(neu_t == T - 1, 0, neu_t + 1))
                    with m.If(neu_t == T - 1):
                        m.d.sync += neu_k.eq(neu_k + 1)
                else:
                    m.d.comb += [self.step.eq(count),
                                 self.next_step.eq(Mux(count == T - 1, 0, count + 1))]
                with m.If(count == self.neu_cycles(hw) - 1):
                    # The accumulators are read: the next tile may clear and refill them
                    # while the back engine drains the units and writes this tile back.
                    m.d.comb += self.back_start.eq(1)
                    m.d.sync += count.eq(0)
                    with m.If(tile == k_tiles - 1):
                        m.next = "FLUSH"
                    with m.Else():
                        m.d.sync += [tile.eq(tile + 1), tile_wrow.eq(tile_wrow + k_n_in),
                                     tile_base.eq(tile_base + C)]
                        m.next = "TILE"
            with m.State("FLUSH"):
                m.d.comb += [counting.eq(1), self.busy.eq(1)]
                with m.If(self.back_idle):
                    with m.If(layer == n_layers - 1):
                        m.d.sync += [o_t.eq(0), o_k.eq(0)]
                        m.next = "OUTPUT"
                    with m.Else():
                        m.d.sync += layer.eq(layer + 1)
                        m.next = "LAYER"
            with m.State("OUTPUT"):
                m.d.comb += [self.busy.eq(1), self.actions.valid.eq(1),
                             self.actions.payload.eq(self.action)]
                with m.If(self.actions.ready):
                    last_k = o_k == d_out - 1
                    m.d.sync += o_k.eq(Mux(last_k, 0, o_k + 1))
                    with m.If(last_k):
                        m.d.sync += o_t.eq(o_t + 1)
                        with m.If(o_t == T - 1):
                            m.d.sync += self.done.eq(1)
                            m.next = "LOAD"
        return m
