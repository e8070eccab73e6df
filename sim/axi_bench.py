"""The AXI shell's cocotb test bench: a TB class on cocotbext-axi and the simulation transport
of :class:`spinal_hw.shell.driver.SpinalDriver`.

:class:`AxiTB` owns the clock, ``aresetn`` and the three bus drivers (``AxiStreamSource`` on
``s_axis``, ``AxiStreamSink`` on ``m_axis``, ``AxiLiteMaster`` on ``s_axil``), with the idle
(TVALID pauses on the tokens) and back-pressure (TREADY pauses on the actions) knobs of
cocotbext-axi's pause generators. :class:`CocotbTransport` is the driver's transport over
them, so the tests run the host driver's own code. Everything the bench needs to know about
the design comes from the generated directory's JSON and register map
(:func:`spinal_hw.shell.driver.load_regmap`), never from a copy.
"""

from __future__ import annotations

import logging
import random
from collections.abc import Iterator

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import ClockCycles, RisingEdge, Timer, with_timeout
from cocotbext.axi import (
    AxiLiteBus,
    AxiLiteMaster,
    AxiStreamBus,
    AxiStreamFrame,
    AxiStreamSink,
    AxiStreamSource,
)

from spinal_hw.shell.driver import RegisterMap, SpinalDriver, Transport

__all__ = ["AxiTB", "CocotbTransport", "open_driver", "pauses"]

PERIOD_NS = 10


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
    """

    def __init__(self, dut):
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


async def open_driver(dut, regmap: RegisterMap) -> tuple[AxiTB, SpinalDriver]:
    """A reset bench and an identified driver."""
    tb = AxiTB(dut)
    await Timer(1, "ns")
    await tb.reset()
    return tb, await SpinalDriver.open(CocotbTransport(tb), regmap)
