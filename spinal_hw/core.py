"""The spinal accelerator: PE array, neuron units, spike detection and the layer sequencer.

Schedule of one inference (``docs/architecture.md``; :mod:`spinal_hw.cycle_model` counts it).
Two engines run concurrently: the front (the main FSM) accumulates a tile and feeds the
neuron units; the back engine drains the units and writes the tile back while the front
accumulates the next tile.

``LOAD``     the host streams ``T x d_in`` input words, token-major (not counted in ``cycles``)
per layer:
``LAYER``    1 cycle: select the layer, take the spike detector's lists and sums, clear it
``GAIN``     LayerNorm layers: ``G[t]`` from the table (``T + 1`` cycles) or, for residual
             counts, from the gain unit (``T x (GainUnit.cycles + 1)`` cycles)
per tile of ``columns`` neurons:
``TILE``     1 cycle: clear the accumulators
``ACC``      ``n + ACC_DRAIN`` cycles, one input per cycle and row: ``n`` is ``d_in`` (input
             layer), the inputs active in the window (broadcast: one weight row serves all
             ``T`` rows) or the longest per-step list (row parallel: each row reads its own)
``NEU_WAIT`` until the back engine is idle, then 1 cycle: take the tile's constants
``NEU``      ``T`` cycles: one time step per cycle into the neuron units
back engine, per tile:
``DRAIN``    ``NeuronUnit.LATENCY`` cycles: the units' last results land
``WB``       ``cols + 1`` cycles: each neuron's spike train (or action) written back, one
             per cycle, through the spike detector
per layer again:
``FLUSH``    until the back engine is idle, then 1 cycle
``OUTPUT``   the host takes ``T x d_out`` action words (not counted)
"""

from __future__ import annotations

from amaranth import Array, Cat, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.fifo import SyncFIFO
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from . import memimage
from .gain import GainUnit
from .neuron import NeuronUnit, saturate
from .params import HardwareParams
from .pe_array import PEArray
from .spike_detect import SpikeDetector

__all__ = ["SpinalAccelerator"]


class SpinalAccelerator(wiring.Component):
    """The whole spinal network of one artifact in hardware.

    Ports
    -----
    tokens : In(stream.Signature(signed(input_bits)))
        Input words, ``T`` tokens of ``d_in`` words each, token-major.
    actions : Out(stream.Signature(signed(membrane_bits)))
        ``actions_int``, ``T`` steps of ``d_out`` words each, step-major.
    busy, done : Out(1)
        ``busy`` from the first input word to the last action word; ``done`` pulses once
        after the last action word.
    cycles : Out(32)
        Compute cycles of the last inference (``LOAD`` and ``OUTPUT`` excluded).
    weight_reads, accumulates, skipped_inputs : Out(32)
        Weight-memory rows read, useful accumulates (non-zero operand x column), and input
        rows the spike detector kept out of the array, over the last inference.
    spike_counts : Out(ArrayLayout(unsigned(32), spiking layers * T))
        Spikes of spiking layer ``l`` at step ``t`` at index ``l * T + t``.
    sat_current, sat_membrane : Out(ArrayLayout(unsigned(32), layers))
        Saturation counts per layer.
    sat_output : Out(32)

    Throughput: one inference at a time; latency is ``cycles`` plus the I/O words. The
    ``array.dataflow`` of the config picks the broadcast or row-parallel array feed.
    """

    ACC_DRAIN = 2

    def __init__(self, hw: HardwareParams):
        self.hw = hw
        num = hw.num
        n_layers = len(hw.layers)
        super().__init__({
            "tokens": In(stream.Signature(signed(num.input_bits))),
            "actions": Out(stream.Signature(signed(num.membrane_bits))),
            "busy": Out(1), "done": Out(1),
            "cycles": Out(32), "weight_reads": Out(32), "accumulates": Out(32),
            "skipped_inputs": Out(32),
            "spike_counts": Out(data.ArrayLayout(unsigned(32), len(hw.spike_layers) * hw.rows)),
            "sat_current": Out(data.ArrayLayout(unsigned(32), n_layers)),
            "sat_membrane": Out(data.ArrayLayout(unsigned(32), n_layers)),
            "sat_output": Out(32),
            **({"wreq": Out(stream.Signature(unsigned(hw.weight_addr_bits))),
                "wrsp": In(stream.Signature(unsigned(hw.array.external_bus_bits)))}
               if hw.external_weights else {}),
        })

    # -- hardware -------------------------------------------------------------------------
    def _external_feed(self, m, count, n_act, acc_active, k_first, par, tile_wrow, list_r, in_r,
                       ybuf_r, in_lanes, nonzero, ext_state):
        """The ACC feed from the external weight port: requests one row every
        ``beats_per_row`` cycles, assembles each row from its beats, then fetches the
        operand of its input and feeds the array. Returns the weight-read pulse.

        Timing with a memory that accepts every request and returns its first beat
        ``external_latency`` cycles later: ``n`` rows take ``n * beats + latency + 3``
        cycles (:func:`spinal_hw.cycle_model.issue_cycles`)."""
        hw = self.hw
        T, B = hw.rows, hw.beats_per_row
        bus, yb, idx_bits = hw.array.external_bus_bits, hw.count_bits, hw.index_bits
        pe = m.submodules.pe
        # Stage 0 reads the list at ``count``; stage 1 holds the input index and requests.
        gap = Signal(range(B + 1))
        s1_valid = Signal()
        j_direct = Signal(unsigned(idx_bits))
        depth = hw.array.external_latency // B + 3
        m.submodules.tags = tags = SyncFIFO(width=idx_bits, depth=depth)
        s1_fire = Signal()
        s0_fire = Signal()
        m.d.comb += [
            s1_fire.eq(s1_valid & self.wreq.ready & tags.w_rdy),
            s0_fire.eq(acc_active & (count < n_act) & (gap == 0) & (~s1_valid | s1_fire)),
        ]
        for b in range(2):
            m.d.comb += [list_r[b][0].addr.eq(count), list_r[b][0].en.eq(s0_fire)]
        j1 = Signal(unsigned(idx_bits))
        m.d.comb += j1.eq(Mux(k_first, j_direct, Mux(par, list_r[0][0].data,
                                                     list_r[1][0].data)))
        m.d.comb += [self.wreq.valid.eq(s1_valid), self.wreq.payload.eq(tile_wrow + j1),
                     tags.w_en.eq(s1_fire), tags.w_data.eq(j1)]
        with m.If(s0_fire):
            m.d.sync += [count.eq(count + 1), s1_valid.eq(1), j_direct.eq(count),
                         gap.eq(B - 1)]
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
        m.d.comb += self.wrsp.ready.eq(1)
        last = self.wrsp.valid & (beat == B - 1)
        m.d.sync += row_v.eq(last)
        with m.If(self.wrsp.valid):
            m.d.sync += beat.eq(Mux(beat == B - 1, 0, beat + 1))
            if B > 1:
                for k in range(B - 1):
                    with m.If(beat == k):
                        m.d.sync += partial.word_select(k, bus).eq(self.wrsp.payload)
        full = Cat(partial[:bus * (B - 1)], self.wrsp.payload) if B > 1 else self.wrsp.payload
        with m.If(last):
            m.d.sync += row.eq(full[:hw.row_bits])
        m.d.comb += tags.r_en.eq(last)
        m.d.comb += in_r.addr.eq(tags.r_data)
        for b in range(2):
            m.d.comb += ybuf_r[b][0].addr.eq(tags.r_data)
        y_lanes = data.View(data.ArrayLayout(unsigned(yb), T),
                            Mux(par, ybuf_r[0][0].data, ybuf_r[1][0].data))
        for t in range(T):
            operand = Mux(k_first, in_lanes[t], y_lanes[t])
            m.d.comb += [pe.operand[t].eq(operand), pe.weight[t].as_value().eq(row),
                         pe.en[t].eq(row_v)]
            nonzero.append(row_v & (operand != 0))
        with m.If(row_v):
            m.d.sync += rows_done.eq(rows_done + 1)
        with m.If(ext_state["clear"]):
            m.d.sync += [rows_done.eq(0), gap.eq(0), s1_valid.eq(0), beat.eq(0)]
        m.d.comb += ext_state["done"].eq((count == n_act) & ~s1_valid & (rows_done == n_act)
                                         & ~row_v)
        return row_v

    def elaborate(self, platform):
        m = Module()
        hw, num = self.hw, self.hw.num
        T, C = hw.rows, hw.array.columns
        ib, wb, mb, bf, gb = (num.input_bits, num.weight_bits, num.membrane_bits,
                              num.beta_frac_bits, num.gain_bits)
        yb = hw.count_bits
        layers = hw.layers
        n_layers = len(layers)
        d_in = layers[0].n_in
        d_out = layers[-1].n_out
        out_slots = layers[-1].tiles * C
        y_depth = max(layer.n_out for layer in hw.spike_layers)
        idx_bits = hw.index_bits
        s1_max = hw.max_width * (2 ** yb - 1)
        s1_bits = max(1, s1_max.bit_length())
        s2_bits = max(1, (hw.max_width * (2 ** yb - 1) ** 2).bit_length())
        max_shift = max(layer.q.prod_shift for layer in layers)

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
        k_shift = Signal(range(max_shift + 1))
        k_gshift = Signal(range(max(lay.q.gain_shift for lay in layers) + 1))
        k_eps = Signal(range(max(lay.q.eps_int for lay in layers) + 1))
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

        # ---- memories ---------------------------------------------------------------------
        m.submodules.in_buf = in_buf = Memory(shape=unsigned(T * ib), depth=d_in, init=[])
        in_w = in_buf.write_port(granularity=ib)
        in_r = in_buf.read_port()
        # Broadcast: one list of inputs active in the window, one weight read port. Row
        # parallel: one list per time step and one weight (and buffer) read port per row.
        row_par = hw.array.dataflow == "row_parallel"
        lanes_n = T if row_par else 1
        ybuf_w, ybuf_r, ybuf_old, list_w, list_r = [], [], [], [], []
        for b in range(2):
            mem = Memory(shape=unsigned(T * yb), depth=y_depth, init=[])
            m.submodules[f"ybuf{b}"] = mem
            ybuf_w.append(mem.write_port())
            ybuf_r.append([mem.read_port() for _ in range(lanes_n)])
            ybuf_old.append(mem.read_port())
            list_w.append([])
            list_r.append([])
            for r in range(lanes_n):
                lst = Memory(shape=unsigned(idx_bits), depth=y_depth, init=[])
                m.submodules[f"list{b}_{r}" if row_par else f"list{b}"] = lst
                list_w[b].append(lst.write_port())
                list_r[b].append(lst.read_port())
        ext = hw.external_weights
        if ext:
            w_r = []
        else:
            m.submodules.weights = wmem = Memory(shape=unsigned(C * wb), depth=hw.weight_rows,
                                                 init=memimage.weight_rows(hw))
            w_r = [wmem.read_port() for _ in range(lanes_n)]
        const_fields = memimage.const_fields(hw)
        const_r = {}
        for name, bits in const_fields.items():
            mem = Memory(shape=unsigned(C * bits), depth=hw.const_rows,
                         init=memimage.const_rows(hw, name, bits))
            m.submodules[f"c_{name}"] = mem
            const_r[name] = mem.read_port()
        gain_rows = memimage.gain_rows(hw)
        m.submodules.gains = gmem = Memory(shape=unsigned(gb), depth=len(gain_rows),
                                           init=gain_rows)
        g_r = gmem.read_port()

        def lanes(value, shape, count):
            return data.View(data.ArrayLayout(shape, count), value)

        # ---- datapath blocks --------------------------------------------------------------
        m.submodules.pe = pe = PEArray(T, C, wb, ib, hw.acc_bits)
        units = []
        for c in range(C):
            unit = NeuronUnit(acc_bits=hw.acc_bits, d_bits=hw.d_bits, p_bits=hw.p_bits,
                              s1_bits=s1_bits, n_bits=k_n_in.shape().width, gain_bits=gb,
                              membrane_bits=mb, beta_frac_bits=bf, max_shift=max_shift)
            m.submodules[f"neuron{c}"] = unit
            units.append(unit)
        m.submodules.detector = det = SpikeDetector(
            rows=T, lane_bits=yb, index_bits=idx_bits, s1_bits=s1_bits, s2_bits=s2_bits,
            per_row=row_par)
        if hw.counts_norm_layers:
            m.submodules.gain_unit = gunit = GainUnit(
                root_bits=hw.gain_root_bits, num_bits=hw.gain_num_bits,
                n_bits=k_n_in.shape().width,
                s1_bits=s1_bits, s2_bits=s2_bits, eps_bits=k_eps.shape().width,
                shift_bits=k_gshift.shape().width, frac_bits=num.rsqrt_frac_bits,
                gain_bits=gb)
        else:
            gunit = None

        # ---- state ------------------------------------------------------------------------
        par = layer[0]  # layer k writes buffer k % 2 and reads buffer (k - 1) % 2
        tile = Signal.like(k_tiles)
        tile_wrow = Signal.like(k_wbase)  # weight row of input 0 of this tile
        tile_base = Signal(range(max(lay.tiles for lay in layers) * C + 1))
        ntile_base = Signal.like(tile_base)
        ncols = Signal(range(C + 1))
        bcount = Signal(range(max(C, NeuronUnit.LATENCY) + 2))
        back_idle, back_start, neu_load = Signal(), Signal(), Signal()
        cols = Signal(range(C + 1))
        # The tile in the neuron units and write-back (the back engine) while the front
        # accumulates the next one.
        ntile = Signal.like(k_tiles)
        cur_len = Signal(unsigned(idx_bits))
        row_len = [Signal(unsigned(idx_bits), name=f"row_len_{t}") for t in range(lanes_n)]
        cur_s1 = Array(Signal(unsigned(s1_bits), name=f"cur_s1_{t}") for t in range(T))
        cur_s2 = Array(Signal(unsigned(s2_bits), name=f"cur_s2_{t}") for t in range(T))
        g_cur = Array(Signal(unsigned(gb), name=f"g_{t}") for t in range(T))
        count = Signal(range(max(hw.max_width, T + NeuronUnit.LATENCY, C) + 4))
        n_act = Signal(range(hw.max_width + 1))
        spk_reg = [Signal(T, name=f"spk_{c}") for c in range(C)]
        mem_reg = [[Signal(signed(mb), name=f"memout_{c}_{t}") for t in range(T)]
                   for c in range(C)]
        out_reg = Array(Array(Signal(signed(mb), name=f"out_{t}_{k}") for k in range(out_slots))
                        for t in range(T))
        out_t = Signal(range(T + 1))
        load_j = Signal(range(d_in + 1))
        load_t = Signal(range(T + 1))
        o_t = Signal(range(T + 1))
        o_k = Signal(range(d_out + 1))
        gain_started = Signal()

        m.d.comb += cols.eq(Mux(tile == k_tiles - 1, k_last_cols, C))
        if row_par:
            # The tile's issue phase lasts as long as the longest row list.
            longest = row_len[0]
            for t in range(1, T):
                longest = Mux(row_len[t] > longest, row_len[t], longest)
            m.d.comb += n_act.eq(Mux(k_first, k_n_in, longest))
        else:
            m.d.comb += n_act.eq(Mux(k_first, k_n_in, cur_len))
        # The constants follow the back engine's tile; the cycle it takes a new tile (the
        # engine idle) they switch a cycle early, so that its first step sees them.
        for port in const_r.values():
            m.d.comb += port.addr.eq(k_cbase + Mux(neu_load, tile, ntile))
        cvals = {name: lanes(port.data, signed(bits) if name not in ("beta",) else
                             unsigned(bits), C)
                 for (name, bits), port in zip(const_fields.items(), const_r.values(),
                                               strict=True)}

        counting = Signal()
        m.d.comb += self.busy.eq(0)
        m.d.sync += self.done.eq(0)
        with m.If(counting):
            m.d.sync += self.cycles.eq(self.cycles + 1)

        acc_active = Signal()  # the front is in ACC
        ext_state = {"done": Signal(name="ext_done"), "clear": Signal(name="ext_clear")}

        # ---- ACC pipeline -----------------------------------------------------------------
        # Stage 0 addresses the lists with ``count``; stage 1 has the input index and
        # addresses the weights and operands; stage 2 feeds the array.
        issue = Signal()
        if not ext:
            # The external feed (below) has its own request/response pipeline.
            v1, v2 = Signal(), Signal()
            j_direct = Signal.like(n_act)
            m.d.sync += [v1.eq(issue), v2.eq(v1), j_direct.eq(count)]
        in_lanes = lanes(in_r.data, signed(ib), T)
        nonzero = []
        if row_par:
            # Row t issues while its own list has entries; the input layer issues every row.
            r_issue = Signal(T)
            r1, r2 = Signal(T), Signal(T)
            for t in range(T):
                m.d.comb += r_issue[t].eq(issue & (k_first | (count < row_len[t])))
            m.d.sync += [r1.eq(r_issue), r2.eq(r1)]
            m.d.comb += in_r.addr.eq(j_direct)
            for t in range(T):
                j1 = Signal(unsigned(idx_bits), name=f"j1_{t}")
                for b in range(2):
                    m.d.comb += [list_r[b][t].addr.eq(count), ybuf_r[b][t].addr.eq(j1)]
                m.d.comb += j1.eq(Mux(par, list_r[0][t].data, list_r[1][t].data))
                # The input layer reads one weight row for all rows, on port 0.
                m.d.comb += w_r[t].addr.eq(tile_wrow + Mux(k_first, j_direct, j1))
                y_lanes = lanes(Mux(par, ybuf_r[0][t].data, ybuf_r[1][t].data), unsigned(yb), T)
                operand = Mux(k_first, in_lanes[t], y_lanes[t])
                m.d.comb += [pe.operand[t].eq(operand),
                             pe.weight[t].as_value().eq(Mux(k_first, w_r[0].data,
                                                            w_r[t].data)),
                             pe.en[t].eq(r2[t])]
                nonzero.append(r2[t] & (operand != 0))
            reads = Mux(k_first, v2, sum(r2[t] for t in range(T)))
        elif ext:
            reads = self._external_feed(m, count, n_act, acc_active, k_first, par, tile_wrow,
                                        list_r, in_r, ybuf_r, in_lanes, nonzero, ext_state)
        else:
            j1 = Signal(unsigned(idx_bits))
            for b in range(2):
                m.d.comb += list_r[b][0].addr.eq(count)
            m.d.comb += j1.eq(Mux(k_first, j_direct, Mux(par, list_r[0][0].data,
                                                         list_r[1][0].data)))
            m.d.comb += [in_r.addr.eq(j1), w_r[0].addr.eq(tile_wrow + j1)]
            for b in range(2):
                m.d.comb += ybuf_r[b][0].addr.eq(j1)
            y_lanes = lanes(Mux(par, ybuf_r[0][0].data, ybuf_r[1][0].data), unsigned(yb), T)
            for t in range(T):
                operand = Mux(k_first, in_lanes[t], y_lanes[t])
                m.d.comb += [pe.operand[t].eq(operand), pe.weight[t].as_value().eq(w_r[0].data),
                             pe.en[t].eq(v2)]
                nonzero.append(v2 & (operand != 0))
            reads = v2
        m.d.sync += [
            self.weight_reads.eq(self.weight_reads + reads),
            self.accumulates.eq(self.accumulates + sum(nonzero) * cols),
        ]

        # ---- neuron units -----------------------------------------------------------------
        nu_issue = Signal()
        t_issue = Signal(range(T))
        acc_rows = [Array(pe.acc[t * C + c] for t in range(T)) for c in range(C)]
        for c, unit in enumerate(units):
            m.d.comb += [
                unit.valid.eq(nu_issue), unit.first.eq(t_issue == 0),
                unit.a.eq(acc_rows[c][t_issue]), unit.s1.eq(cur_s1[t_issue]),
                unit.g.eq(g_cur[t_issue]), unit.n.eq(k_n_in),
                unit.rowsum.eq(cvals["rowsum"][c]), unit.bias.eq(cvals["bias"][c]),
                unit.beta.eq(cvals["beta"][c]), unit.threshold.eq(cvals["threshold"][c]),
                unit.norm.eq(k_norm), unit.lif.eq(k_lif), unit.prod_shift.eq(k_shift),
            ]
        col_ok = [Signal(name=f"col_ok_{c}") for c in range(C)]
        for c in range(C):
            m.d.comb += col_ok[c].eq(c < ncols)
        with m.If(units[0].out_valid):
            m.d.sync += out_t.eq(out_t + 1)
            for c, unit in enumerate(units):
                m.d.sync += spk_reg[c].bit_select(out_t, 1).eq(unit.spk)
                for t in range(T):
                    with m.If(out_t == t):
                        m.d.sync += mem_reg[c][t].eq(unit.mem)
            sz = sum(unit.sat_z & col_ok[c] for c, unit in enumerate(units))
            sm = sum(unit.sat_mem & col_ok[c] for c, unit in enumerate(units))
            m.d.sync += [
                self.sat_current[layer].eq(self.sat_current[layer] + sz),
                self.sat_membrane[layer].eq(self.sat_membrane[layer] + sm),
            ]

        # ---- write-back through the spike detector ----------------------------------------
        wb_issue = Signal()
        wb_v = Signal()
        wb_c = Signal(range(C + 1))
        m.d.sync += [wb_v.eq(wb_issue), wb_c.eq(bcount)]
        for b in range(2):
            m.d.comb += ybuf_old[b].addr.eq(ntile_base + bcount)
        old = lanes(Mux(par, ybuf_old[0].data, ybuf_old[1].data), unsigned(yb), T)
        spk_sel = Signal(T)
        m.d.comb += spk_sel.eq(Array(spk_reg)[wb_c])
        new_word = Signal(data.ArrayLayout(unsigned(yb), T))
        for t in range(T):
            m.d.comb += new_word[t].eq(Mux(k_res_add, old[t], 0) + spk_sel[t])
        wb_index = Signal(unsigned(idx_bits))
        m.d.comb += wb_index.eq(ntile_base + wb_c)
        det_valid = wb_v & k_lif
        m.d.comb += [
            det.valid.eq(det_valid), det.index.eq(wb_index), det.word.eq(new_word),
            det.spikes.eq(spk_sel),
        ]
        for b in range(2):
            m.d.comb += [
                ybuf_w[b].addr.eq(wb_index), ybuf_w[b].data.eq(new_word.as_value()),
                ybuf_w[b].en.eq(det_valid & (par == b)),
            ]
            for r in range(lanes_n):
                addr, en = ((det.row_addr[r], det.row_en[r]) if row_par else
                            (det.list_addr, det.list_en))
                m.d.comb += [list_w[b][r].addr.eq(addr), list_w[b][r].data.eq(det.list_data),
                             list_w[b][r].en.eq(en & (par == b))]
        mem_sel = [Signal(signed(mb), name=f"mem_sel_{t}") for t in range(T)]
        obias = Signal(signed(mb))
        for t in range(T):
            m.d.comb += mem_sel[t].eq(Array(mem_reg[c][t] for c in range(C))[wb_c])
        m.d.comb += obias.eq(Array(cvals["out_bias"][c] for c in range(C))[wb_c])
        with m.If(wb_v & ~k_lif):
            hits = []
            for t in range(T):
                val, hit = saturate(m, mem_sel[t] + obias, mb, f"act{t}")
                m.d.sync += out_reg[t][wb_index].eq(val)
                hits.append(hit)
            m.d.sync += self.sat_output.eq(self.sat_output + sum(hits))

        # ---- sequencer --------------------------------------------------------------------
        m.d.comb += det.clear.eq(0)
        if gunit is not None:
            m.d.comb += [gunit.n.eq(k_n_in), gunit.s1.eq(cur_s1[count]),
                         gunit.s2.eq(cur_s2[count]), gunit.eps_int.eq(k_eps),
                         gunit.shift.eq(k_gshift), gunit.start.eq(0)]
        m.d.comb += g_r.addr.eq(k_gbase + cur_s1[count])
        with m.FSM():
            with m.State("LOAD"):
                m.d.comb += self.tokens.ready.eq(1)
                with m.If(self.tokens.valid):
                    m.d.comb += [
                        in_w.addr.eq(load_j),
                        in_w.data.eq(Cat(*([self.tokens.payload] * T))),
                        in_w.en.eq(1 << load_t),
                    ]
                    last_j = load_j == d_in - 1
                    m.d.sync += load_j.eq(Mux(last_j, 0, load_j + 1))
                    with m.If(last_j):
                        m.d.sync += load_t.eq(load_t + 1)
                        with m.If(load_t == T - 1):
                            m.d.sync += [
                                load_t.eq(0), layer.eq(0), self.cycles.eq(0),
                                self.weight_reads.eq(0), self.accumulates.eq(0),
                                self.skipped_inputs.eq(0), self.sat_output.eq(0),
                            ]
                            for k in range(n_layers):
                                m.d.sync += [self.sat_current[k].eq(0),
                                             self.sat_membrane[k].eq(0)]
                            for k in range(len(hw.spike_layers) * T):
                                m.d.sync += self.spike_counts[k].eq(0)
                            m.next = "LAYER"
                with m.If(self.tokens.valid | (load_j != 0) | (load_t != 0)):
                    m.d.comb += self.busy.eq(1)
            with m.State("LAYER"):
                m.d.comb += [counting.eq(1), self.busy.eq(1), det.clear.eq(1)]
                m.d.sync += [cur_len.eq(det.length), tile.eq(0), tile_wrow.eq(k_wbase),
                             tile_base.eq(0), count.eq(0), gain_started.eq(0)]
                if row_par:
                    m.d.sync += [row_len[t].eq(det.row_length[t]) for t in range(T)]
                for t in range(T):
                    m.d.sync += [cur_s1[t].eq(det.s1[t]), cur_s2[t].eq(det.s2[t])]
                with m.Switch(layer):
                    # Entering layer k, the detector holds the spikes of layer k - 1.
                    for k in range(1, len(hw.spike_layers) + 1):
                        with m.Case(k):
                            for t in range(T):
                                m.d.sync += self.spike_counts[(k - 1) * T + t].eq(
                                    det.spike_count[t])
                with m.If(k_norm):
                    m.next = "GAIN"
                with m.Else():
                    m.next = "TILE"
            with m.State("GAIN"):
                m.d.comb += [counting.eq(1), self.busy.eq(1)]
                with m.If(k_counts):
                    if gunit is not None:
                        with m.If(~gain_started):
                            m.d.comb += gunit.start.eq(1)
                            m.d.sync += gain_started.eq(1)
                        with m.If(gunit.done):
                            m.d.sync += [g_cur[count].eq(gunit.g), gain_started.eq(0),
                                         count.eq(count + 1)]
                            with m.If(count == T - 1):
                                m.d.sync += count.eq(0)
                                m.next = "TILE"
                with m.Else():
                    with m.If(count != 0):
                        m.d.sync += g_cur[count - 1].eq(g_r.data)
                    m.d.sync += count.eq(count + 1)
                    with m.If(count == T):
                        m.d.sync += count.eq(0)
                        m.next = "TILE"
            with m.State("TILE"):
                m.d.comb += [counting.eq(1), self.busy.eq(1), pe.clear.eq(1),
                             ext_state["clear"].eq(1)]
                if row_par:
                    # Skipped input slots: one per row and input that row did not list.
                    skipped = Mux(k_first, 0, T * k_n_in - sum(row_len))
                else:
                    skipped = k_n_in - n_act
                m.d.sync += [count.eq(0),
                             self.skipped_inputs.eq(self.skipped_inputs + skipped)]
                m.next = "ACC"
            with m.State("ACC"):
                m.d.comb += [counting.eq(1), self.busy.eq(1), acc_active.eq(1)]
                if ext:
                    with m.If(ext_state["done"]):
                        m.d.sync += count.eq(0)
                        m.next = "NEU_WAIT"
                else:
                    m.d.comb += issue.eq(count < n_act)
                    m.d.sync += count.eq(count + 1)
                    with m.If(count == n_act + self.ACC_DRAIN - 1):
                        m.d.sync += count.eq(0)
                        m.next = "NEU_WAIT"
            with m.State("NEU_WAIT"):
                # The units and the write-back registers still serve the previous tile.
                m.d.comb += [counting.eq(1), self.busy.eq(1)]
                with m.If(back_idle):
                    m.d.comb += neu_load.eq(1)
                    m.d.sync += [ntile.eq(tile), ntile_base.eq(tile_base), ncols.eq(cols),
                                 count.eq(0), out_t.eq(0)]
                    m.next = "NEU"
            with m.State("NEU"):
                m.d.comb += [counting.eq(1), self.busy.eq(1), nu_issue.eq(1),
                             t_issue.eq(count)]
                m.d.sync += count.eq(count + 1)
                with m.If(count == T - 1):
                    # The accumulators are read: the next tile may clear and refill them
                    # while the back engine drains the units and writes this tile back.
                    m.d.comb += back_start.eq(1)
                    m.d.sync += count.eq(0)
                    with m.If(tile == k_tiles - 1):
                        m.next = "FLUSH"
                    with m.Else():
                        m.d.sync += [tile.eq(tile + 1), tile_wrow.eq(tile_wrow + k_n_in),
                                     tile_base.eq(tile_base + C)]
                        m.next = "TILE"
            with m.State("FLUSH"):
                m.d.comb += [counting.eq(1), self.busy.eq(1)]
                with m.If(back_idle):
                    with m.If(layer == n_layers - 1):
                        m.d.sync += [o_t.eq(0), o_k.eq(0)]
                        m.next = "OUTPUT"
                    with m.Else():
                        m.d.sync += layer.eq(layer + 1)
                        m.next = "LAYER"
            with m.State("OUTPUT"):
                m.d.comb += [self.busy.eq(1), self.actions.valid.eq(1),
                             self.actions.payload.eq(out_reg[o_t][o_k])]
                with m.If(self.actions.ready):
                    last_k = o_k == d_out - 1
                    m.d.sync += o_k.eq(Mux(last_k, 0, o_k + 1))
                    with m.If(last_k):
                        m.d.sync += o_t.eq(o_t + 1)
                        with m.If(o_t == T - 1):
                            m.d.sync += self.done.eq(1)
                            m.next = "LOAD"

        # ---- back engine: drain the neuron units, then write the tile back ----------------
        with m.FSM(name="back"):
            with m.State("IDLE"):
                m.d.comb += back_idle.eq(1)
                with m.If(back_start):
                    m.d.sync += bcount.eq(0)
                    m.next = "DRAIN"
            with m.State("DRAIN"):
                m.d.sync += bcount.eq(bcount + 1)
                with m.If(bcount == NeuronUnit.LATENCY - 1):
                    m.d.sync += bcount.eq(0)
                    m.next = "WB"
            with m.State("WB"):
                m.d.comb += wb_issue.eq(bcount < ncols)
                m.d.sync += bcount.eq(bcount + 1)
                with m.If(bcount == ncols):
                    m.next = "IDLE"
        return m
