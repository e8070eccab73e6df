"""A cocotb test that never finishes: the clock runs and ``done`` never rises.

It proves that :func:`sim.runner.run`'s wall-clock timeout ends a hung bench with a
:class:`~spinal_hw.errors.SimulatorError` instead of hanging the caller.
"""

from __future__ import annotations

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import RisingEdge


@cocotb.test()
async def waits_for_done_that_never_comes(dut) -> None:
    """Hold the accumulator in reset so that ``done`` (count 1) can never rise."""
    Clock(dut.clk, 10, unit="ns").start()
    dut.rst.value = 1
    dut.count.value = 1
    dut.data__valid.value = 0
    await RisingEdge(dut.done)
