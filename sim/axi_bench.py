"""The AXI shell's cocotb test bench: a TB class on cocotbext-axi and the simulation transport
of :class:`spinal_hw.shell.driver.SpinalDriver`.

:class:`AxiTB` owns the clock, ``aresetn`` and the three bus drivers (``AxiStreamSource`` on
``s_axis``, ``AxiStreamSink`` on ``m_axis``, ``AxiLiteMaster`` on ``s_axil``), with the idle
(TVALID pauses on the tokens) and back-pressure (TREADY pauses on the actions) knobs of
cocotbext-axi's pause generators; a design with external weights (``m_axi_*`` ports) gets
the DRAM model too, cocotbext-axi's ``AxiRamRead`` (the read half of ``AxiRam``) on
``m_axi``, holding ``mem/weights_ext.hex`` at a base address, with its own knobs
(AR-channel stalls: random read latency; R-channel pauses). :class:`CocotbTransport` is the
driver's transport over them, so the tests run the host driver's own code. Everything the
bench needs to know about the design comes from the generated directory's JSON and register map
(:func:`spinal_hw.shell.driver.load_regmap`), never from a copy.
"""

from __future__ import annotations

import logging
import random
from collections.abc import Iterator
from pathlib import Path

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import ClockCycles, RisingEdge, Timer, with_timeout
from cocotbext.axi import (
    AxiLiteBus,
    AxiLiteMaster,
    AxiRamRead,
    AxiReadBus,
    AxiStreamBus,
    AxiStreamFrame,
    AxiStreamSink,
    AxiStreamSource,
)

from spinal_hw.shell.driver import RegisterMap, SpinalDriver, Transport

__all__ = ["AXI_RAM_LATENCY", "AxiTB", "CocotbTransport", "open_driver", "pauses",
           "weight_image"]

PERIOD_NS = 10
#: Cycles from an AR handshake to the first R beat of cocotbext-axi's ``AxiRamRead`` without
#: pause generators (its AR sink samples the address on the edge, its read process queues the
#: beat, its R source drives it on the next edge): the fixed latency the cycle model is given
#: (``expected_counters(..., axi_read_latency=AXI_RAM_LATENCY)``); the tests assert the
#: cycles equal the model with it, so a change in cocotbext-axi's timing shows there.
AXI_RAM_LATENCY = 2
#: Bytes of the DRAM model (a sparse memory: only what is written is stored).
RAM_BYTES = 1 << 40


def weight_image(directory: str | Path, data_bits: int) -> bytes:
    """``mem/weights_ext.hex`` of a generated directory as the bytes the AXI4 master reads:
    beat ``i`` (one hex line) at byte ``i * data_bits / 8``, little-endian."""
    lane = data_bits // 8
    lines = (Path(directory) / "mem" / "weights_ext.hex").read_text().split()
    return b"".join(int(line, 16).to_bytes(lane, "little") for line in lines)


def pauses(probability: float, seed: int) -> Iterator[bool]:
    """A pause generator: each cycle paused with ``probability`` (reproducible by ``seed``)."""
    rng = random.Random(seed)
    while True:
        yield rng.random() < probability


class AxiTB:
    """The shell under test: clock, reset and the bus drivers.

    Parameters
    ----------
    dut : the cocotb handle of ``<prefix>_axi``
    weights : bytes, optional
        With external weights: the image the DRAM model holds (:func:`weight_image`).
    weight_base : int
        Its byte address (the host writes it to ``WEIGHT_BASE_HI:LO``, :meth:`set_weight_base`).
    """

    def __init__(self, dut, weights: bytes | None = None, weight_base: int = 0):
        self.dut = dut
        # cocotbext-axi logs every reset edge at INFO: keep the log to what went wrong.
        logging.getLogger(f"cocotb.{dut._name}").setLevel(logging.WARNING)
        Clock(dut.aclk, PERIOD_NS, unit="ns").start()
        dut.aresetn.value = 0
        # The drivers watch aresetn themselves: reset drops their frame in flight.
        self.source = AxiStreamSource(AxiStreamBus.from_prefix(dut, "s_axis"), dut.aclk,
                                      dut.aresetn, reset_active_level=False)
        self.sink = AxiStreamSink(AxiStreamBus.from_prefix(dut, "m_axis"), dut.aclk,
                                  dut.aresetn, reset_active_level=False)
        self.lite = AxiLiteMaster(AxiLiteBus.from_prefix(dut, "s_axil"), dut.aclk,
                                  dut.aresetn, reset_active_level=False)
        self.ram = None
        self.weight_base = weight_base
        if hasattr(dut, "m_axi_araddr"):
            # Reset with aresetn, as a DRAM controller on the same reset is: a burst in
            # flight is abandoned with the master's state.
            self.ram = AxiRamRead(AxiReadBus.from_prefix(dut, "m_axi"), dut.aclk, dut.aresetn,
                                  reset_active_level=False, size=RAM_BYTES)
            logging.getLogger(f"cocotb.{dut._name}.m_axi").setLevel(logging.WARNING)
            if weights is not None:
                self.ram.write(weight_base, weights)

    def set_memory_pauses(self, ar: float, r: float, seed: int = 3) -> None:
        """DRAM-model stalls: ``ARREADY`` low with probability ``ar`` per cycle (random read
        latency), ``RVALID`` paused with probability ``r`` (R-channel pauses); 0: none."""
        self.ram.ar_channel.set_pause_generator(pauses(ar, seed) if ar else None)
        self.ram.r_channel.set_pause_generator(pauses(r, seed + 1) if r else None)

    def set_idle(self, probability: float, seed: int = 1) -> None:
        """TVALID pauses on the token stream (``probability`` per cycle; 0: none)."""
        self.source.set_pause_generator(pauses(probability, seed) if probability else None)

    def set_backpressure(self, probability: float, seed: int = 2) -> None:
        """TREADY pauses on the action stream."""
        self.sink.set_pause_generator(pauses(probability, seed) if probability else None)

    async def reset(self, cycles: int = 4) -> None:
        """Hold ``aresetn`` low for ``cycles`` (queued packets of the drivers are dropped)."""
        self.dut.aresetn.value = 0
        await ClockCycles(self.dut.aclk, cycles)
        self.source.clear()
        self.sink.clear()
        self.dut.aresetn.value = 1
        await ClockCycles(self.dut.aclk, 2)

    async def send_raw(self, data: bytes) -> None:
        """A token packet of any length (TLAST on its last beat), past the driver's checks."""
        await self.source.send(AxiStreamFrame(data))
        await self.source.wait()

    async def cycles(self, n: int) -> None:
        await ClockCycles(self.dut.aclk, n)


class CocotbTransport(Transport):
    """:class:`~spinal_hw.shell.driver.Transport` over an :class:`AxiTB`."""

    def __init__(self, tb: AxiTB, timeout_cycles: int = 1_000_000):
        self.tb = tb
        self.timeout_ns = timeout_cycles * PERIOD_NS

    async def read32(self, offset: int) -> int:
        return await self.tb.lite.read_dword(offset)

    async def write32(self, offset: int, value: int) -> None:
        await self.tb.lite.write_dword(offset, value)

    async def read_many(self, offsets: list[int]) -> list[int]:
        # All reads queued at once: the master issues them back to back.
        events = [self.tb.lite.init_read(o, 4) for o in offsets]
        out = []
        for event in events:
            await event.wait()
            out.append(int.from_bytes(event.data.data, "little"))
        return out

    async def write_many(self, writes: list[tuple[int, int]]) -> None:
        # All writes queued at once, in order (the driver's memory loads: thousands of them).
        events = [self.tb.lite.init_write(o, (v & 0xFFFF_FFFF).to_bytes(4, "little"))
                  for o, v in writes]
        for event in events:
            await event.wait()

    async def send(self, data: bytes) -> None:
        await self.tb.source.send(AxiStreamFrame(data))

    async def recv(self) -> bytes:
        frame = await with_timeout(self.tb.sink.recv(), self.timeout_ns, "ns")
        return bytes(frame.tdata)

    async def wait_irq(self, timeout_s: float) -> bool:
        if int(self.tb.dut.irq.value):
            return True
        try:
            await with_timeout(RisingEdge(self.tb.dut.irq), int(timeout_s * 1e9), "ns")
        except cocotb.triggers.SimTimeoutError:
            return False
        return True


async def open_driver(dut, regmap: RegisterMap, **tb_args) -> tuple[AxiTB, SpinalDriver]:
    """A reset bench (:class:`AxiTB` with ``tb_args``) and an identified driver; with
    external weights, ``WEIGHT_BASE`` is written with the bench's base."""
    tb = AxiTB(dut, **tb_args)
    await Timer(1, "ns")
    await tb.reset()
    drv = await SpinalDriver.open(CocotbTransport(tb), regmap)
    if tb.ram is not None:
        await drv.set_weight_base(tb.weight_base)
    return tb, drv
