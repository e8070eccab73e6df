"""cocotb bench of :class:`~sim.tests_cocotb.proof_design.Accumulator`.

Parameters (:func:`sim.runner.load_params`): ``values`` (list of int, the beats),
``gaps`` (list of int, idle cycles before each beat, default none) and ``expect_offset``
(int added to the expected sum, default 0: a non-zero one makes the test fail on purpose,
to prove failure reporting).
"""

from __future__ import annotations

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import ClockCycles, FallingEdge, ReadOnly, RisingEdge

from sim.runner import load_params


@cocotb.test()
async def accumulates_stream(dut) -> None:
    """Stream the beats with idle gaps, wait for done, compare the sum once."""
    params = load_params()
    values = [int(v) for v in params["values"]]
    gaps = [int(g) for g in params.get("gaps", [0] * len(values))]
    Clock(dut.clk, 10, unit="ns").start()
    dut.rst.value = 1
    dut.count.value = len(values)
    dut.data__valid.value = 0
    dut.data__payload.value = 0
    await ClockCycles(dut.clk, 2)
    await FallingEdge(dut.clk)
    dut.rst.value = 0
    for value, gap in zip(values, gaps, strict=True):
        dut.data__valid.value = 0
        for _ in range(gap):
            await FallingEdge(dut.clk)
        dut.data__valid.value = 1
        dut.data__payload.value = value
        # Drive on the falling edge, sample ready before the rising edge that takes the beat.
        await ReadOnly()
        assert dut.data__ready.value == 1, "accumulator refused a beat before count"
        await FallingEdge(dut.clk)
    dut.data__valid.value = 0
    if int(dut.done.value) != 1:
        await RisingEdge(dut.done)
    await ReadOnly()
    expected = sum(values) + int(params.get("expect_offset", 0))
    got = dut.sum.value.to_signed()
    assert got == expected, f"sum {got} != expected {expected}"
    assert dut.data__ready.value == 0, "accumulator still ready after done"
