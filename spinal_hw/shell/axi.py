"""The AXI shell: the accelerator behind AXI4-Stream data ports and an AXI4-Lite register
block, with ``aclk``, ``aresetn`` and an interrupt.

Port names follow the AMBA conventions that Vivado's IP packager, LiteX and cocotbext-axi
infer interfaces from (``s_axis_t*``, ``m_axis_t*``, ``s_axil_*``), flat rather than
Amaranth's ``__``-joined interface paths.
"""

from __future__ import annotations

from amaranth import Array, Cat, ClockDomain, Const, Module, Mux, Signal
from amaranth.hdl import ResetInserter
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from ..core import SpinalAccelerator
from ..params import HardwareParams
from .axi_master import AxiReadMaster, ReadMasterParams, ar_members, r_members
from .regmap import RegisterMap, stream_bytes

__all__ = ["OKAY", "SLVERR", "AxiShell"]

OKAY, SLVERR = 0b00, 0b10


def _lite_members(addr_bits: int) -> dict[str, wiring.Member]:
    return {
        "s_axil_awaddr": In(addr_bits), "s_axil_awprot": In(3), "s_axil_awvalid": In(1),
        "s_axil_awready": Out(1),
        "s_axil_wdata": In(32), "s_axil_wstrb": In(4), "s_axil_wvalid": In(1),
        "s_axil_wready": Out(1),
        "s_axil_bresp": Out(2), "s_axil_bvalid": Out(1), "s_axil_bready": In(1),
        "s_axil_araddr": In(addr_bits), "s_axil_arprot": In(3), "s_axil_arvalid": In(1),
        "s_axil_arready": Out(1),
        "s_axil_rdata": Out(32), "s_axil_rresp": Out(2), "s_axil_rvalid": Out(1),
        "s_axil_rready": In(1),
    }


class AxiShell(wiring.Component):
    """:class:`~spinal_hw.core.SpinalAccelerator` as an AXI peripheral.

    Ports
    -----
    aclk, aresetn : In(1)
        The clock, and its reset (active low, sampled on ``aclk``; it resets everything,
        the registers included).
    s_axis_tdata : In(8 * TOKEN_BYTES); s_axis_tvalid, s_axis_tlast : In(1);
    s_axis_tready : Out(1)
        Token words, ``TOKEN_WORDS`` per inference (T x d_in, token-major), a signed
        ``input_bits`` word in the low bits of each beat (higher bits ignored); TLAST on the
        last word. A packet whose TLAST comes early is dropped at its TLAST, one whose last
        word has no TLAST is dropped up to its TLAST; both reset the core (nothing of the
        packet is computed, no action word comes out), set ``STATUS.ERR_*`` and count in
        ``EARLY_TLAST_COUNT`` / ``LATE_TLAST_COUNT``.
    m_axis_tdata : Out(8 * ACTION_BYTES); m_axis_tvalid, m_axis_tlast : Out(1);
    m_axis_tready : In(1)
        Action words, ``ACTION_WORDS`` per inference (T x d_out, step-major), sign-extended
        to the bytes; TLAST on the last word of each inference. ``CTRL.SOFT_RESET`` while
        they stream out finishes their packet early: the word on offer as it was, then
        (unless that was the last) a word 0 with TLAST, and ``STATUS.ACTIONS_CUT`` set, so a
        DMA's transfer ends and the host drops the short packet
        (:meth:`~spinal_hw.shell.driver.SpinalDriver.soft_reset` does). ``aresetn`` ends it
        without TLAST (the stream's consumer is reset with it).
    s_axil_* : AXI4-Lite slave, 32-bit data, ``addr_bits`` address
        The register map (:func:`spinal_hw.shell.regmap.register_map`); ``SLVERR`` for an
        unmapped address or a write to a read-only register.
    irq : Out(1)
        ``STATUS.DONE & CTRL.IRQ_ENABLE`` (a level; write 1 to ``STATUS.DONE`` to clear).

    m_axi_ar*, m_axi_r* : AXI4 read master; only with external weights
        The weight rows, fetched by :class:`~spinal_hw.shell.axi_master.AxiReadMaster` from
        ``WEIGHT_BASE_HI:LO + row * AXI_ROW_BYTES`` in INCR bursts of at most
        ``AXI_MAX_BURST`` beats, ``AXI_OUTSTANDING`` in flight; data ``AXI_DATA_BITS`` wide.
        A beat with RRESP SLVERR/DECERR sets ``STATUS.ERR_AXI_READ`` and counts in
        ``AXI_READ_ERRORS`` (its data is used: the inference ends). ``aresetn`` resets the
        master with the rest: the memory must be reset with it (AXI); a soft reset or a
        dropped packet resets only the core, and the master discards the beats still owed.

    Latency and throughput: the core's (one inference at a time; a token beat per cycle
    while the core loads, an action beat per cycle while it streams out), plus nothing: the
    streams pass through combinationally. With external weights, a weight row reaches the
    core ``AxiReadMaster.LATENCY`` cycles plus the memory's read latency after the core
    requests it (:func:`spinal_hw.cycle_model.expected_counters` with ``axi_read_latency``).
    Register reads answer in one cycle after the
    address, writes one cycle after address and data (taken together).

    With on-chip weights the map has the run-time memory window (``MEM_*``): the core is
    built with write ports (``SpinalAccelerator(hw, writable=True)``) and a commit of the
    staged row writes it in the cycle the AXI4-Lite write is taken, unless ``STATUS.BUSY``
    then (refused: ``SLVERR``, counted in ``MEM_REFUSED``, nothing written), so an inference
    never sees a change of its numbers.

    Parameters
    ----------
    hw : HardwareParams
    regs : RegisterMap
        The design's map; every register in it must be one this shell implements.
    """

    def __init__(self, hw: HardwareParams, regs: RegisterMap):
        self.hw, self.regs = hw, regs
        #: The wrapped accelerator (its ports are what :func:`spinal_hw.generate.describe`
        #: lists for the core).
        self.core = SpinalAccelerator(hw, writable="MEM_CTRL" in regs)
        tb, ab = stream_bytes(hw)
        master = {}
        if hw.external_weights:
            # The master is built from the map's registers: what the driver reads is what
            # the hardware does.
            self.master_params = ReadMasterParams(
                data_bits=regs["AXI_DATA_BITS"].value, beats_per_row=hw.beats_per_row,
                row_bytes=regs["AXI_ROW_BYTES"].value, max_burst=regs["AXI_MAX_BURST"].value,
                outstanding=regs["AXI_OUTSTANDING"].value)
            master = {**ar_members(), **r_members(self.master_params.data_bits)}
        super().__init__({
            "aclk": In(1), "aresetn": In(1),
            "s_axis_tdata": In(8 * tb), "s_axis_tvalid": In(1), "s_axis_tready": Out(1),
            "s_axis_tlast": In(1),
            "m_axis_tdata": Out(8 * ab), "m_axis_tvalid": Out(1), "m_axis_tready": In(1),
            "m_axis_tlast": Out(1),
            **_lite_members(regs.addr_bits),
            "irq": Out(1),
            **master,
        })

    def elaborate(self, platform):
        m = Module()
        hw, regs = self.hw, self.regs
        m.domains.sync = cd = ClockDomain("sync")
        m.d.comb += [cd.clk.eq(self.aclk), cd.rst.eq(~self.aresetn)]

        core_rst = Signal()          # soft reset or a dropped packet: the core starts over
        core = self.core
        m.submodules.core = ResetInserter(core_rst)(core)
        n_tok = hw.rows * hw.layers[0].n_in
        n_act = hw.rows * hw.layers[-1].n_out

        # ---- token stream: TLAST checked against the word count -----------------------------
        tok_count = Signal(range(n_tok))
        discard = Signal()           # swallowing the rest of a packet that had no TLAST
        early_err, late_err = Signal(), Signal()          # sticky STATUS bits
        early_event, late_event = Signal(), Signal()
        early_count, late_count = Signal(32), Signal(32)
        final = tok_count == n_tok - 1
        beat = self.s_axis_tvalid & self.s_axis_tready
        bad = self.s_axis_tlast != final
        ib = hw.num.input_bits
        m.d.comb += core.tokens.payload.eq(self.s_axis_tdata[:ib])
        with m.If(discard):
            m.d.comb += self.s_axis_tready.eq(1)
            with m.If(beat & self.s_axis_tlast):
                m.d.sync += discard.eq(0)
        with m.Else():
            # A beat is taken only while the core loads, so a malformed packet never cuts
            # into the inference before it; a bad beat is consumed but not passed on.
            m.d.comb += [self.s_axis_tready.eq(core.tokens.ready),
                         core.tokens.valid.eq(self.s_axis_tvalid & ~bad)]
            with m.If(beat):
                with m.If(bad):
                    m.d.comb += core_rst.eq(1)
                    m.d.sync += tok_count.eq(0)
                    with m.If(self.s_axis_tlast):
                        m.d.comb += early_event.eq(1)
                        m.d.sync += early_count.eq(early_count + 1)
                    with m.Else():
                        m.d.comb += late_event.eq(1)
                        m.d.sync += [late_count.eq(late_count + 1), discard.eq(1)]
                with m.Else():
                    m.d.sync += tok_count.eq(Mux(final, 0, tok_count + 1))

        # ---- action stream: sign-extended, TLAST on the last word --------------------------
        act_count = Signal(range(n_act))
        act_last = act_count == n_act - 1
        # A core reset (soft reset) in the middle of an action packet finishes it: the word
        # on offer goes out as it was (AXI4-Stream: TVALID, TDATA and TLAST hold until
        # TREADY), then, unless that was the last word, one word 0 with TLAST; the sticky
        # STATUS.ACTIONS_CUT tells the host to drop the packet.
        closing, held, hold_last = Signal(), Signal(), Signal()
        hold = Signal(len(self.m_axis_tdata))
        cut_event = Signal()
        with m.If(closing):
            m.d.comb += [self.m_axis_tvalid.eq(1),
                         self.m_axis_tdata.eq(Mux(held, hold, 0)),
                         self.m_axis_tlast.eq(~held | hold_last)]
            with m.If(self.m_axis_tready):
                m.d.sync += held.eq(0)
                with m.If(~held | hold_last):
                    m.d.sync += closing.eq(0)
        with m.Else():
            m.d.comb += [self.m_axis_tdata.eq(core.actions.payload),   # signed: sign-extends
                         self.m_axis_tvalid.eq(core.actions.valid),
                         core.actions.ready.eq(self.m_axis_tready),
                         self.m_axis_tlast.eq(act_last)]
            sent = self.m_axis_tvalid & self.m_axis_tready
            with m.If(sent):
                m.d.sync += act_count.eq(Mux(act_last, 0, act_count + 1))
            # Still open after this cycle: words left, or a first word on offer.
            left_open = Mux(sent, ~act_last, (act_count != 0) | self.m_axis_tvalid)
            with m.If(core_rst & left_open):
                m.d.comb += cut_event.eq(1)
                m.d.sync += [closing.eq(1), held.eq(self.m_axis_tvalid & ~sent),
                             hold.eq(self.m_axis_tdata), hold_last.eq(act_last)]

        # ---- control and status -----------------------------------------------------------
        irq_en, soft, done = Signal(), Signal(), Signal()
        inferences = Signal(32)
        with m.If(soft):
            m.d.comb += core_rst.eq(1)
            m.d.sync += [tok_count.eq(0), act_count.eq(0),
                         discard.eq(discard | (tok_count != 0))]
        with m.If(core.done):
            m.d.sync += inferences.eq(inferences + 1)
        m.d.comb += self.irq.eq(done & irq_en)
        busy = core.busy | discard

        weight_base = {name: Signal(32, name=name.lower())
                       for name in ("WEIGHT_BASE_LO", "WEIGHT_BASE_HI") if name in regs}
        axi_err, axi_err_event, axi_errors = Signal(), Signal(), Signal(32)
        cut = Signal()               # sticky STATUS.ACTIONS_CUT
        extra = {}
        if hw.external_weights:
            m.submodules.axi_master = master = AxiReadMaster(hw.weight_addr_bits,
                                                             self.master_params)
            wiring.connect(m, core.wreq, master.wreq)
            wiring.connect(m, master.wrsp, core.wrsp)
            m.d.comb += [master.base.eq(Cat(weight_base["WEIGHT_BASE_LO"],
                                            weight_base["WEIGHT_BASE_HI"])),
                         master.flush.eq(core_rst), axi_err_event.eq(master.read_error)]
            for name, member in {**ar_members(), **r_members(1)}.items():
                port, inner = getattr(self, name), getattr(master, name)
                m.d.comb += (port.eq(inner) if member.flow == wiring.Out else inner.eq(port))
            with m.If(master.read_error):
                m.d.sync += axi_errors.eq(axi_errors + 1)
            extra = {"AXI_READ_ERRORS": axi_errors}
        # CTRL and STATUS read back their fields at the table's bit positions.
        field_sigs = {"IRQ_ENABLE": irq_en, "SOFT_RESET": Const(0, 1), "BUSY": busy,
                      "DONE": done, "ERR_EARLY_TLAST": early_err, "ERR_LATE_TLAST": late_err,
                      "ERR_AXI_READ": axi_err, "ACTIONS_CUT": cut}
        fielded = {}
        for name in ("CTRL", "STATUS"):
            fielded[name] = sig = Signal(32, name=f"{name.lower()}_value")
            for f in regs[name].fields:
                m.d.comb += sig[f.lsb:f.lsb + f.width].eq(field_sigs[f.name])
        # The run-time memory window (MEM_*): a staged row, its address, a commit.
        window = "MEM_CTRL" in regs
        mem_regs = {}                # registers written as plain 32-bit words (strobed)
        if window:
            from .regmap import MEM_ROW_BITS, MEM_SELECT_BITS, MEM_SELECT_LSB

            mem_addr = Signal(32, name="mem_addr")
            mem_row = mem_addr[:MEM_ROW_BITS]
            mem_sel = mem_addr[MEM_SELECT_LSB:MEM_SELECT_LSB + MEM_SELECT_BITS]
            mem_data = [Signal(32, name=f"mem_data_{k}")
                        for k in range(regs["MEM_WORDS"].value)]
            mem_commits, mem_refused = Signal(32), Signal(32)
            mem_regs = {"MEM_ADDR": mem_addr,
                        **{f"MEM_DATA_{k}": sig for k, sig in enumerate(mem_data)}}
            extra.update({"MEM_CTRL": Const(0, 32),     # COMMIT is a pulse: reads 0
                          "MEM_COMMITS": mem_commits, "MEM_REFUSED": mem_refused, **mem_regs})
            n_mems = regs["MEM_COUNT"].value
            depth = Array(Const(regs[f"MEM_DEPTH_{k}"].value) for k in range(n_mems))
            m.d.comb += [core.mem_wr_sel.eq(mem_sel), core.mem_wr_addr.eq(mem_row),
                         core.mem_wr_data.eq(Cat(*mem_data))]
        readable = {
            **fielded,
            "INFERENCES": inferences, "EARLY_TLAST_COUNT": early_count,
            "LATE_TLAST_COUNT": late_count, **weight_base, **extra,
        }

        # ---- AXI4-Lite: the read multiplexer and the writes, from the one table ----------
        def value(reg):
            if reg.value is not None:
                return Const(reg.value, 32)
            if reg.counter is not None:
                port = getattr(core, reg.counter)
                if not reg.index:
                    return port
                flat = (reg.index[0] * hw.rows + reg.index[1]) if len(reg.index) == 2 \
                    else reg.index[0]
                return port[flat]
            if reg.name not in readable:
                raise ValueError(f"register map: the AXI shell has no register {reg.name!r}")
            return readable[reg.name]

        word = slice(2, regs.addr_bits)
        rvalid, rdata, rresp = Signal(), Signal(32), Signal(2)
        m.d.comb += [self.s_axil_arready.eq(~rvalid), self.s_axil_rvalid.eq(rvalid),
                     self.s_axil_rdata.eq(rdata), self.s_axil_rresp.eq(rresp)]
        with m.If(rvalid & self.s_axil_rready):
            m.d.sync += rvalid.eq(0)
        with m.If(self.s_axil_arvalid & self.s_axil_arready):
            m.d.sync += rvalid.eq(1)
            with m.Switch(self.s_axil_araddr[word]):
                for reg in regs.registers:
                    with m.Case(reg.offset >> 2):
                        m.d.sync += [rdata.eq(value(reg)), rresp.eq(OKAY)]
                with m.Default():
                    m.d.sync += [rdata.eq(0), rresp.eq(SLVERR)]

        bvalid, bresp = Signal(), Signal(2)
        take = self.s_axil_awvalid & self.s_axil_wvalid & ~bvalid
        m.d.comb += [self.s_axil_awready.eq(take), self.s_axil_wready.eq(take),
                     self.s_axil_bvalid.eq(bvalid), self.s_axil_bresp.eq(bresp)]
        with m.If(bvalid & self.s_axil_bready):
            m.d.sync += bvalid.eq(0)
        strobe = Signal(32)
        m.d.comb += strobe.eq(Mux(self.s_axil_wstrb[0], 0xFF, 0)
                              | Mux(self.s_axil_wstrb[1], 0xFF00, 0)
                              | Mux(self.s_axil_wstrb[2], 0xFF0000, 0)
                              | Mux(self.s_axil_wstrb[3], 0xFF000000, 0))
        wbits = self.s_axil_wdata & strobe
        ctrl, status = regs["CTRL"], regs["STATUS"]
        bit = {f.name: f.lsb for f in ctrl.fields + status.fields}
        clear = {name: Signal(name=f"clear_{name.lower()}")
                 for name in ("DONE", "ERR_EARLY_TLAST", "ERR_LATE_TLAST", "ERR_AXI_READ",
                              "ACTIONS_CUT") if name in bit}
        m.d.sync += soft.eq(0)
        with m.If(take):
            m.d.sync += [bvalid.eq(1), bresp.eq(OKAY)]
            with m.Switch(self.s_axil_awaddr[word]):
                with m.Case(ctrl.offset >> 2):
                    m.d.sync += [irq_en.eq(Mux(strobe[bit["IRQ_ENABLE"]],
                                               wbits[bit["IRQ_ENABLE"]], irq_en)),
                                 soft.eq(wbits[bit["SOFT_RESET"]])]
                with m.Case(status.offset >> 2):
                    m.d.comb += [clear[name].eq(wbits[bit[name]]) for name in clear]
                for name, sig in weight_base.items():
                    with m.Case(regs[name].offset >> 2):
                        m.d.sync += sig.eq((sig & ~strobe) | wbits)
                for name, sig in mem_regs.items():
                    with m.Case(regs[name].offset >> 2):
                        # Bits no field defines read 0 (MEM_ADDR 27:24).
                        keep = sum(((1 << f.width) - 1) << f.lsb for f in regs[name].fields) \
                            if regs[name].fields else 0xFFFF_FFFF
                        m.d.sync += sig.eq(((sig & ~strobe) | wbits) & keep)
                if window:
                    commit = regs["MEM_CTRL"].fields[0]
                    with m.Case(regs["MEM_CTRL"].offset >> 2):
                        with m.If(wbits[commit.lsb]):
                            # Refused iff STATUS.BUSY in the cycle the write is taken: the
                            # first token beat of the same cycle finds the row written.
                            ok = ~busy & (mem_sel < n_mems) & (mem_row < depth[mem_sel])
                            with m.If(ok):
                                m.d.comb += core.mem_wr_en.eq(1)
                                m.d.sync += [mem_row.eq(mem_row + 1),
                                             mem_commits.eq(mem_commits + 1)]
                            with m.Else():
                                m.d.sync += [bresp.eq(SLVERR), mem_refused.eq(mem_refused + 1)]
                with m.Default():
                    m.d.sync += bresp.eq(SLVERR)
        # Sticky bits: an event in the cycle of the clearing write wins (it is not lost).
        for name, sig, event in (("DONE", done, core.done),
                                 ("ERR_EARLY_TLAST", early_err, early_event),
                                 ("ERR_LATE_TLAST", late_err, late_event),
                                 ("ERR_AXI_READ", axi_err, axi_err_event),
                                 ("ACTIONS_CUT", cut, cut_event)):
            if name not in clear:
                continue
            with m.If(clear[name]):
                m.d.sync += sig.eq(0)
            with m.If(event):
                m.d.sync += sig.eq(1)
        return m
