"""The spinal accelerator: the top, which holds the memories and wires the components.

Components: :class:`~spinal_hw.sequencer.Sequencer` (the front engine's states below), the
``ACC`` feed of :mod:`spinal_hw.feed`, :class:`~spinal_hw.pe_array.PEArray`, one
:class:`~spinal_hw.neuron.NeuronUnit` per ``array.neuron_share`` columns,
:class:`~spinal_hw.writeback.WriteBack` (the back engine),
:class:`~spinal_hw.spike_detect.SpikeDetector` and, for residual LayerNorm layers,
:class:`~spinal_hw.gain.GainUnit`; the memory images come from :mod:`spinal_hw.memimage`.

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
``ACC``      ``n + LATENCY`` cycles of the feed (:mod:`spinal_hw.feed`), one input per cycle
             and row: ``n`` is ``d_in`` (input layer), the inputs active in the window
             (broadcast: one weight row serves all ``T`` rows) or the longest per-step list
             (row parallel: each row reads its own); ``ExternalFeed.cycles`` through the
             external weight port
``NEU_WAIT`` until the back engine is idle, then 1 cycle: take the tile's constants
``NEU``      ``neuron_share x T`` cycles: one time step per cycle into the neuron units, a
             shared unit's columns one after the other
back engine, per tile:
``DRAIN``    ``NeuronUnit.LATENCY`` cycles: the units' last results land
``WB``       ``cols + 1`` cycles: each neuron's spike train (or action) written back, one
             per cycle, through the spike detector (``WriteBack.cycles`` for both)
per layer again:
``FLUSH``    until the back engine is idle, then 1 cycle
``OUTPUT``   the host takes ``T x d_out`` action words (not counted)
"""

from __future__ import annotations

from amaranth import Array, Cat, Module, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from . import memimage
from .feed import feed_class
from .gain import GainUnit
from .neuron import NeuronUnit
from .params import HardwareParams
from .pe_array import pe_array
from .sequencer import Sequencer, has_gain_tables, has_partial_tiles
from .spike_detect import SpikeDetector
from .writeback import WriteBack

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
    wreq, wrsp : Out(stream.Signature), In(stream.Signature); only with external weights
        The external weight port: row addresses out, bus beats back
        (:class:`~spinal_hw.feed.ExternalFeed`).
    mem_wr_sel, mem_wr_addr, mem_wr_data, mem_wr_en : In; only with ``writable``
        One write port on every memory of :func:`spinal_hw.memimage.memories` (weights,
        constants, gains): with ``mem_wr_en`` high, row ``mem_wr_addr`` of memory number
        ``mem_wr_sel`` (that list's order) takes the low bits of ``mem_wr_data`` (as wide as
        the widest row) at the clock edge. Nothing here guards it: whoever drives it must not
        write while an inference reads the memories (the AXI shell refuses such writes).

    Throughput: one inference at a time; latency is ``cycles`` plus the I/O words. The
    ``array.dataflow`` of the config, or weights beyond the on-chip budget, pick the feed
    (:func:`spinal_hw.feed.feed_class`).

    Parameters
    ----------
    hw : HardwareParams
    writable : bool
        Add the ``mem_wr_*`` write port (the AXI shell's run-time weight window). Off by
        default: without it the memories are ROMs and the Verilog is what it always was.
    """

    def __init__(self, hw: HardwareParams, *, writable: bool = False):
        self.hw, self.writable = hw, writable
        num = hw.num
        n_layers = len(hw.layers)
        mems = memimage.memories(hw, rows=False) if writable else []
        write_port = ({
            "mem_wr_sel": In(range(len(mems))),
            "mem_wr_addr": In(range(max(mem.depth for mem in mems))),
            "mem_wr_data": In(max(mem.width for mem in mems)),
            "mem_wr_en": In(1),
        } if writable else {})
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
            **write_port,
        })

    # -- hardware -------------------------------------------------------------------------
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
        y_depth = max(layer.n_out for layer in hw.spike_layers)
        idx_bits = hw.index_bits
        row_par = hw.array.dataflow == "row_parallel"
        ext = hw.external_weights

        # ---- sequencer (spinal_hw/sequencer.py): the front engine and its streams --------
        m.submodules.sequencer = seq = Sequencer(hw)
        wiring.connect(m, wiring.flipped(self.tokens), seq.tokens)
        wiring.connect(m, seq.actions, wiring.flipped(self.actions))
        m.d.comb += [self.busy.eq(seq.busy), self.done.eq(seq.done),
                     self.cycles.eq(seq.cycles), self.skipped_inputs.eq(seq.skipped_inputs),
                     self.spike_counts.eq(seq.spike_counts)]
        layer, par = seq.layer, seq.par

        # ---- memories ---------------------------------------------------------------------
        m.submodules.in_buf = in_buf = Memory(shape=unsigned(T * ib), depth=d_in, init=[])
        in_w = in_buf.write_port(granularity=ib)
        in_r = in_buf.read_port()
        m.d.comb += [in_w.addr.eq(seq.load_addr), in_w.data.eq(Cat(*([seq.load_data] * T))),
                     in_w.en.eq(seq.load_en)]
        # Broadcast: one list of inputs active in the window, one weight read port. Row
        # parallel: one list per time step and one weight (and buffer) read port per row.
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
        if ext:
            w_r = []
        else:
            m.submodules.weights = wmem = Memory(shape=unsigned(C * wb), depth=hw.weight_rows,
                                                 init=memimage.weight_rows(hw))
            w_r = [wmem.read_port() for _ in range(lanes_n)]
        share, U = hw.array.neuron_share, hw.neuron_units
        cvals, cports, named = {}, {}, {}
        for name, bits in memimage.const_fields(hw).items():
            lanes = memimage.const_lanes(hw, name)
            mem = Memory(shape=unsigned(lanes * bits), depth=memimage.const_depth(hw, name),
                         init=memimage.const_rows(hw, name, bits))
            m.submodules[f"c_{name}"] = named[f"c_{name}"] = mem
            port = mem.read_port()
            cports[name] = port
            if share == 1 or name not in memimage.UNIT_FIELDS:
                m.d.comb += port.addr.eq(seq.const_addr)
            cvals[name] = data.View(data.ArrayLayout(
                unsigned(bits) if name == "beta" else signed(bits), lanes), port.data)
        gain_rows = memimage.gain_rows(hw)
        m.submodules.gains = gmem = Memory(shape=unsigned(gb), depth=len(gain_rows),
                                           init=gain_rows)
        g_r = gmem.read_port()
        if has_gain_tables(hw):
            m.d.comb += [g_r.addr.eq(seq.gain_addr), seq.gain_data.eq(g_r.data)]
        if self.writable:
            # Write ports exist only here, so a core without them keeps its ROMs (and its
            # Verilog); their order is memimage.memories', the select codes of the shell.
            named.update({"gains": gmem, **({} if ext else {"weights": wmem})})
            for k, image in enumerate(memimage.memories(hw, rows=False)):
                port = named[image.name].write_port()
                m.d.comb += [port.addr.eq(self.mem_wr_addr), port.data.eq(self.mem_wr_data),
                             port.en.eq(self.mem_wr_en & (self.mem_wr_sel == k))]

        # ---- datapath blocks --------------------------------------------------------------
        s1_bits, s2_bits = len(seq.det_s1[0]), len(seq.det_s2[0])
        m.submodules.pe = pe = pe_array(hw)
        m.d.comb += pe.clear.eq(seq.pe_clear)
        units = []
        for c in range(U):
            unit = NeuronUnit(acc_bits=hw.acc_bits, d_bits=hw.d_bits, p_bits=hw.p_bits,
                              s1_bits=s1_bits, n_bits=len(seq.n_in), gain_bits=gb,
                              membrane_bits=mb, beta_frac_bits=bf,
                              shifts=[lay.q.prod_shift for lay in layers])
            m.submodules[f"neuron{c}"] = unit
            units.append(unit)
        m.submodules.detector = det = SpikeDetector(
            rows=T, lane_bits=yb, index_bits=idx_bits, s1_bits=s1_bits, s2_bits=s2_bits,
            per_row=row_par)
        m.d.comb += [det.clear.eq(seq.det_clear), seq.det_length.eq(det.length),
                     seq.det_s1.eq(det.s1), seq.det_s2.eq(det.s2),
                     seq.det_spike_count.eq(det.spike_count)]
        if row_par:
            m.d.comb += seq.det_row_length.eq(det.row_length)
        if seq.gain_unit:
            m.submodules.gain_unit = gunit = GainUnit(
                root_bits=hw.gain_root_bits, num_bits=hw.gain_num_bits,
                n_bits=len(seq.gu_n), s1_bits=s1_bits, s2_bits=s2_bits,
                eps_bits=len(seq.gu_eps), shift_bits=len(seq.gu_shift),
                frac_bits=num.rsqrt_frac_bits, gain_bits=gb)
            m.d.comb += [gunit.start.eq(seq.gu_start), gunit.n.eq(seq.gu_n),
                         gunit.s1.eq(seq.gu_s1), gunit.s2.eq(seq.gu_s2),
                         gunit.eps_int.eq(seq.gu_eps), gunit.shift.eq(seq.gu_shift),
                         seq.gu_done.eq(gunit.done), seq.gu_g.eq(gunit.g)]

        # ---- ACC feed (spinal_hw/feed.py): the memories' read ports and the array ----------
        m.submodules.feed = feed = feed_class(hw)(hw, len(seq.index))
        m.d.comb += [
            feed.index.eq(seq.index), feed.first.eq(seq.first), feed.par.eq(par),
            feed.wrow.eq(seq.wrow), in_r.addr.eq(feed.in_addr), feed.in_data.eq(in_r.data),
            *([] if hw.bit_serial else [pe.operand.eq(feed.operand)]),
            pe.weight.eq(feed.weight), pe.en.eq(feed.en),
        ]
        if hw.bit_serial:
            # The feed takes each layer's bit-planes from the sequencer.
            m.d.comb += ([feed.planes.eq(seq.planes)] if ext else
                         [feed.plane.eq(seq.plane), feed.negate.eq(seq.negate)])
        for b in range(2):
            for r in range(lanes_n):
                m.d.comb += [list_r[b][r].addr.eq(feed.list_addr),
                             feed.list_data[b][r].eq(list_r[b][r].data),
                             ybuf_r[b][r].addr.eq(feed.y_addr[r]),
                             feed.y_data[b][r].eq(ybuf_r[b][r].data)]
                if ext:
                    m.d.comb += list_r[b][r].en.eq(feed.list_en)
        if ext:
            wiring.connect(m, feed.wreq, wiring.flipped(self.wreq))
            wiring.connect(m, wiring.flipped(self.wrsp), feed.wrsp)
            m.d.comb += [feed.run.eq(seq.run), feed.n.eq(seq.n), feed.clear.eq(seq.feed_clear),
                         seq.advance.eq(feed.advance), seq.feed_done.eq(feed.done)]
        else:
            m.d.comb += feed.issue.eq(seq.issue)
            for r, port in enumerate(w_r):
                m.d.comb += [port.addr.eq(feed.w_addr[r]), feed.w_data[r].eq(port.data)]
            if row_par:
                m.d.comb += feed.row_len.eq(seq.row_len)
        m.d.sync += [
            self.weight_reads.eq(self.weight_reads + feed.reads),
            self.accumulates.eq(self.accumulates
                                + feed.useful * (seq.cols if has_partial_tiles(hw) else C)),
        ]

        # ---- neuron units -----------------------------------------------------------------
        step = seq.step
        acc_rows = [Array(pe.acc[t * C + c] for t in range(T)) for c in range(C)]

        if share > 1:
            # The unit's stages read their constants one cycle after another (rowsum in
            # the first, bias in the third, beta and threshold in the fourth), each that
            # of the column whose step it holds: each constant memory is addressed a cycle
            # ahead at the tile's row of that column (memimage.UNIT_FIELDS), so every unit
            # finds its column's constant in its own lane, with no select among its columns.
            col_at = [seq.step_col]
            for i in range(NeuronUnit.LATENCY - 1):
                col_at.append(Signal(range(share), name=f"step_col_{i + 1}"))
                m.d.sync += col_at[-1].eq(col_at[-2])
            # The rowsum is read one cycle ahead (the tile's first step enters the cycle
            # after NEU_WAIT takes its row). The later stages' constants are read two ahead
            # into a register of their own: these memories are deep enough to be block RAM,
            # whose read is slow to its output, and the membrane update that takes beta and
            # threshold is the unit's longest path.
            stages = {"rowsum": 0, "bias": NeuronUnit.BIAS_STAGE,
                      "beta": NeuronUnit.LEAK_STAGE, "threshold": NeuronUnit.LEAK_STAGE}
            for name, stage in stages.items():
                port = cports[name]
                if stage < 2:
                    ahead = seq.next_col if stage == 0 else col_at[0]
                    m.d.comb += port.addr.eq(seq.const_addr * share + ahead)
                    continue
                m.d.comb += port.addr.eq(seq.const_addr * share + col_at[stage - 2])
                held = Signal.like(port.data, name=f"c_{name}_held")
                m.d.sync += held.eq(port.data)
                cvals[name] = data.View(cvals[name].shape(), held)

        # Each unit's accumulator is selected a cycle ahead (the sequencer's next step and
        # column) into a register: the T-way select then ends at a register instead of
        # running on through the unit's multiplier, the path that set the Fmax. The
        # accumulators hold still from the end of ACC to the end of NEU, so the register
        # holds what the select would have given.
        a_ahead = []
        for u in range(U):
            a_r = Signal(signed(hw.acc_bits), name=f"a_ahead_{u}")
            if share == 1:
                m.d.sync += a_r.eq(acc_rows[u][seq.next_step])
            else:
                m.d.sync += a_r.eq(Array(acc_rows[u * share + k][seq.next_step]
                                         for k in range(share))[seq.next_col])
            a_ahead.append(a_r)

        for u, unit in enumerate(units):
            m.d.comb += [
                unit.valid.eq(seq.step_valid), unit.first.eq(step == 0),
                unit.a.eq(a_ahead[u]), unit.s1.eq(seq.step_s1),
                unit.g.eq(seq.step_g), unit.n.eq(seq.n_in),
                unit.rowsum.eq(cvals["rowsum"][u]), unit.bias.eq(cvals["bias"][u]),
                unit.beta.eq(cvals["beta"][u]), unit.threshold.eq(cvals["threshold"][u]),
                unit.norm.eq(seq.norm), unit.lif.eq(seq.lif), unit.prod_shift.eq(seq.prod_shift),
            ]
        if share > 1:
            wb_col = Signal(range(share))
        col_ok = [Signal(name=f"col_ok_{c}") for c in range(U)]
        for u in range(U):
            # The column of unit u's result now leaving it (the write-back counts them).
            col = u if share == 1 else u * share + wb_col
            m.d.comb += col_ok[u].eq(col < seq.ncols)
        with m.If(units[0].out_valid):
            sz = sum(unit.sat_z & col_ok[c] for c, unit in enumerate(units))
            sm = sum(unit.sat_mem & col_ok[c] for c, unit in enumerate(units))
            m.d.sync += [
                self.sat_current[layer].eq(self.sat_current[layer] + sz),
                self.sat_membrane[layer].eq(self.sat_membrane[layer] + sm),
            ]

        # ---- back engine (spinal_hw/writeback.py): results, spike detector, buffers -------
        m.submodules.writeback = wb = WriteBack(hw)
        if share > 1:
            m.d.comb += wb_col.eq(wb.unit_col)
        m.d.comb += [
            wb.start.eq(seq.back_start), seq.back_idle.eq(wb.idle), wb.load.eq(seq.neu_load),
            wb.cols.eq(seq.ncols), wb.base.eq(seq.nbase), wb.par.eq(par), wb.lif.eq(seq.lif),
            wb.unit_valid.eq(units[0].out_valid),
            wb.unit_spk.eq(Cat(unit.spk for unit in units)),
            wb.out_bias.eq(cvals["out_bias"]),
            det.valid.eq(wb.det_valid), det.index.eq(wb.det_index), det.word.eq(wb.det_word),
            det.spikes.eq(wb.det_spikes),
            wb.act_t.eq(seq.act_t), wb.act_k.eq(seq.act_k), seq.action.eq(wb.action),
        ]
        m.d.comb += [wb.unit_mem[c].eq(unit.mem) for c, unit in enumerate(units)]
        if wb.residual:
            m.d.comb += wb.res_add.eq(seq.res_add)
        for i, b in enumerate(wb.old_buffers):
            m.d.comb += [ybuf_old[b].addr.eq(wb.old_addr), wb.old_data[i].eq(ybuf_old[b].data)]
        for b in range(2):
            m.d.comb += [
                ybuf_w[b].addr.eq(wb.y_addr), ybuf_w[b].data.eq(wb.y_data),
                ybuf_w[b].en.eq(wb.y_en[b]),
            ]
            for r in range(lanes_n):
                addr, en = ((det.row_addr[r], det.row_en[r]) if row_par else
                            (det.list_addr, det.list_en))
                m.d.comb += [list_w[b][r].addr.eq(addr), list_w[b][r].data.eq(det.list_data),
                             list_w[b][r].en.eq(en & (par == b))]
        with m.If(wb.act_valid):
            m.d.sync += self.sat_output.eq(self.sat_output + wb.sat_hits)

        # A new inference clears the counters kept here (after their updates: it wins).
        with m.If(seq.start):
            m.d.sync += [self.weight_reads.eq(0), self.accumulates.eq(0),
                         self.sat_output.eq(0)]
            for k in range(n_layers):
                m.d.sync += [self.sat_current[k].eq(0), self.sat_membrane[k].eq(0)]
        return m
