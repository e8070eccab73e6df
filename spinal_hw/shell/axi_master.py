"""The AXI4 read master that fetches the weight rows of an external-weights design.

It stands in the AXI shell (:class:`spinal_hw.shell.axi.AxiShell`) between the core's
external weight port (``wreq``/``wrsp``, :class:`spinal_hw.feed.ExternalFeed`) and a DRAM
controller: each row address the core requests becomes one or more INCR bursts at
``base + row * row_bytes``, and the read data goes back to the core beat for beat.
"""

from __future__ import annotations

from dataclasses import dataclass

from amaranth import Module, Mux, Signal, unsigned
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from ..errors import InputError
from ..params import HardwareParams

__all__ = ["AXI_DATA_BITS", "AxiReadMaster", "ReadMasterParams", "check_data_bits",
           "master_params"]

#: Data widths the master's port takes (``array.external_bus_bits`` with ``--shell axi``):
#: AXI4 allows 8 to 1024 bits in powers of two; below 64 the weight port is not worth a
#: DRAM burst.
AXI_DATA_BITS = (64, 128, 256, 512, 1024)
#: AXI4's longest INCR burst and the boundary no burst may cross.
AXI4_MAX_BURST, PAGE_BYTES = 256, 4096
#: ``m_axi_araddr`` bits (``WEIGHT_BASE_HI:LO`` is a 64-bit address).
ADDR_BITS = 64
#: ``ARCACHE`` = normal non-cacheable bufferable (what Xilinx's masters drive).
ARCACHE = 0b0011
INCR = 0b01


@dataclass(frozen=True)
class ReadMasterParams:
    """What the master of one design is built with (the register map shows each).

    Attributes
    ----------
    data_bits : int
        ``RDATA`` width (``array.external_bus_bits``).
    beats_per_row : int
        Data beats of one weight row.
    row_bytes : int
        Byte stride of the rows in memory (``beats_per_row x data_bits / 8``).
    max_burst : int
        Longest burst issued (beats, 1..256); a row is split into bursts of at most this
        many beats, and at every 4 KiB boundary.
    outstanding : int
        Bursts in flight (address accepted, last beat not yet returned) at most.
    """

    data_bits: int
    beats_per_row: int
    row_bytes: int
    max_burst: int
    outstanding: int


def check_data_bits(bus: int) -> int:
    """``bus`` (``array.external_bus_bits``) if the read master takes it.

    Raises
    ------
    InputError
        ``bus`` is not one of :data:`AXI_DATA_BITS`.
    """
    if bus not in AXI_DATA_BITS:
        raise InputError(f"array.external_bus_bits: {bus} is not a data width the AXI4 read "
                         f"master takes; expected one of "
                         f"{', '.join(map(str, AXI_DATA_BITS))} with --shell axi")
    return bus


def master_params(hw: HardwareParams, max_burst: int = AXI4_MAX_BURST,
                  outstanding: int | None = None) -> ReadMasterParams:
    """The read master of ``hw`` (a design with external weights).

    ``outstanding`` defaults to what the core can have in flight: the external feed keeps
    ``external_latency // beats_per_row + 3`` rows requested and not yet received, each at
    most ``ceil(beats_per_row / max_burst)`` bursts plus one for a 4 KiB split, so the
    default never throttles the core.

    Raises
    ------
    InputError
        ``array.external_bus_bits`` is not an AXI4 data width of :data:`AXI_DATA_BITS`, or
        ``max_burst``/``outstanding`` outside 1..256.
    """
    bus = check_data_bits(hw.array.external_bus_bits)
    if not 1 <= max_burst <= AXI4_MAX_BURST:
        raise InputError(f"AXI4 max burst: {max_burst} beats; expected 1..{AXI4_MAX_BURST}")
    beats = hw.beats_per_row
    row_bytes = beats * bus // 8
    if outstanding is None:
        rows = hw.array.external_latency // beats + 3
        outstanding = min(256, rows * (-(-beats // max_burst) + 1))
    if not 1 <= outstanding <= 256:
        raise InputError(f"AXI4 outstanding reads: {outstanding}; expected 1..256")
    return ReadMasterParams(data_bits=bus, beats_per_row=beats, row_bytes=row_bytes,
                            max_burst=max_burst, outstanding=outstanding)


def ar_members() -> dict[str, wiring.Member]:
    """The AR channel of a master (flat AMBA names)."""
    return {
        "m_axi_arid": Out(1), "m_axi_araddr": Out(ADDR_BITS), "m_axi_arlen": Out(8),
        "m_axi_arsize": Out(3), "m_axi_arburst": Out(2), "m_axi_arlock": Out(1),
        "m_axi_arcache": Out(4), "m_axi_arprot": Out(3), "m_axi_arvalid": Out(1),
        "m_axi_arready": In(1),
    }


def r_members(data_bits: int) -> dict[str, wiring.Member]:
    """The R channel of a master."""
    return {
        "m_axi_rid": In(1), "m_axi_rdata": In(data_bits), "m_axi_rresp": In(2),
        "m_axi_rlast": In(1), "m_axi_rvalid": In(1), "m_axi_rready": Out(1),
    }


class AxiReadMaster(wiring.Component):
    """Weight rows over AXI4: row addresses in, INCR bursts out, read data back in order.

    Ports
    -----
    wreq : In(stream.Signature(unsigned(row_addr_bits)))
        Row addresses (the core's ``wreq``).
    wrsp : Out(stream.Signature(unsigned(data_bits)))
        The rows' data beats, in request order, low beat first (the core's ``wrsp``).
    base : In(64)
        Byte address of row 0 (``WEIGHT_BASE_HI:LO``); its bits below ``data_bits / 8`` are
        ignored (the rows must be aligned to a beat).
    flush : In(1)
        The core is reset: the row being split is abandoned after the burst already offered
        (AXI forbids withdrawing ``ARVALID``), and every beat still owed by the memory is
        taken and discarded, so nothing stale reaches the next inference.
    idle : Out(1)
        No burst in flight and none being issued.
    read_error : Out(1)
        A beat came back with ``RRESP`` SLVERR or DECERR this cycle (its data is still
        passed on, so the inference ends; the shell counts and flags it).
    m_axi_ar*, m_axi_r* : AXI4 read address and read data channels
        ``ARID`` 0, ``ARSIZE`` the full data width, ``ARBURST`` INCR, ``ARCACHE`` 0b0011,
        ``ARPROT`` 0, ``ARLOCK`` 0; ``RID`` is ignored (one ID: the memory answers in
        order).

    Every row becomes ``ceil(beats_per_row / max_burst)`` bursts, one more where the row
    crosses a 4 KiB boundary (the burst is cut there); at most ``outstanding`` bursts are in
    flight.

    Latency: ``ARVALID`` rises the cycle after ``wreq`` is taken (:data:`LATENCY`); ``RDATA``
    reaches ``wrsp`` combinationally. Throughput: one burst address per cycle, so a row of
    ``B`` beats split into ``p <= B`` bursts takes ``p`` cycles of the AR channel and the next
    row is taken in the cycle its last burst goes out; one data beat per cycle. With a memory
    that returns its first beat ``L`` cycles after the address handshake and the rest back
    to back, a row requested in cycle ``c`` reaches ``wrsp`` from cycle ``c + LATENCY + L``.

    Parameters
    ----------
    row_addr_bits : int
        Width of a row address.
    params : ReadMasterParams
    """

    #: Cycles from ``wreq`` taken to ``ARVALID``.
    LATENCY = 1

    def __init__(self, row_addr_bits: int, params: ReadMasterParams):
        self.p = params
        super().__init__({
            "wreq": In(stream.Signature(unsigned(row_addr_bits))),
            "wrsp": Out(stream.Signature(unsigned(params.data_bits))),
            "base": In(ADDR_BITS), "flush": In(1), "idle": Out(1), "read_error": Out(1),
            **ar_members(), **r_members(params.data_bits),
        })

    def elaborate(self, platform):
        m = Module()
        p = self.p
        lane_bytes = p.data_bits // 8
        size = lane_bytes.bit_length() - 1
        page_beats = PAGE_BYTES // lane_bytes
        B = p.beats_per_row

        # The row being split into bursts: its next burst's beat address and beats left.
        cur_valid = Signal()
        cur_addr = Signal(ADDR_BITS - size)          # in beats
        cur_rem = Signal(range(B + 1))
        cur_drop = Signal()                          # offered before a flush: discard its data
        pending = Signal(range(p.outstanding + 1))   # bursts in flight
        drop = Signal(range(p.outstanding + 1))      # of them, the oldest to discard

        # The next burst: the beats left, at most max_burst, and never past the 4 KiB page.
        to_page = Signal(range(page_beats + 1))
        length = Signal(range(max(B, 1) + 1))
        m.d.comb += to_page.eq(page_beats - cur_addr[:12 - size])
        capped = Mux(cur_rem > p.max_burst, p.max_burst, cur_rem)
        m.d.comb += length.eq(Mux(capped > to_page, to_page, capped))
        final = length == cur_rem

        arvalid = cur_valid & (pending < p.outstanding)
        ar_fire = arvalid & self.m_axi_arready
        m.d.comb += [
            self.m_axi_arvalid.eq(arvalid),
            self.m_axi_araddr.eq(cur_addr << size), self.m_axi_arlen.eq(length - 1),
            self.m_axi_arsize.eq(size), self.m_axi_arburst.eq(INCR),
            self.m_axi_arcache.eq(ARCACHE), self.m_axi_arprot.eq(0), self.m_axi_arlock.eq(0),
            self.m_axi_arid.eq(0),
        ]

        # A new row once the last burst of the current one goes out (or there is none).
        take = ~self.flush & (~cur_valid | (ar_fire & final))
        m.d.comb += self.wreq.ready.eq(take)
        with m.If(ar_fire):
            m.d.sync += [cur_addr.eq(cur_addr + length), cur_rem.eq(cur_rem - length)]
            with m.If(final):
                m.d.sync += [cur_valid.eq(0), cur_drop.eq(0)]
        with m.If(self.wreq.valid & take):
            row_beats = self.wreq.payload * B
            m.d.sync += [cur_valid.eq(1), cur_rem.eq(B),
                         cur_addr.eq(self.base[size:] + row_beats)]
        with m.If(self.flush):
            # An offered burst stays offered (AXI: ARVALID holds until ARREADY) and becomes
            # the row's last; a row not yet offered is forgotten.
            with m.If(arvalid & ~self.m_axi_arready):
                m.d.sync += [cur_rem.eq(length), cur_drop.eq(1)]
            with m.Else():
                m.d.sync += [cur_valid.eq(0), cur_drop.eq(0)]

        # Read data: to the core, or discarded while the oldest bursts are a flushed row's.
        dropping = drop != 0
        r_fire = self.m_axi_rvalid & self.m_axi_rready
        r_end = r_fire & self.m_axi_rlast
        m.d.comb += [
            self.m_axi_rready.eq(dropping | self.wrsp.ready),
            self.wrsp.valid.eq(self.m_axi_rvalid & ~dropping),
            self.wrsp.payload.eq(self.m_axi_rdata),
            self.read_error.eq(r_fire & self.m_axi_rresp[1]),
        ]
        pending_next = pending + ar_fire - r_end
        m.d.sync += pending.eq(pending_next)
        with m.If(self.flush):
            m.d.sync += drop.eq(pending_next)
        with m.Else():
            m.d.sync += drop.eq(drop - (r_end & dropping) + (ar_fire & cur_drop))
        m.d.comb += self.idle.eq(~cur_valid & (pending == 0))
        return m
