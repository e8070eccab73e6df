"""cocotb test module for ``spinal_tb`` (sim/harness.py): reset, then wait for ``finished``.

Everything per cycle happens in the simulator, the clock included; Python only applies the
resets the parameters ask for and waits for the harness to finish.
"""

from __future__ import annotations

import cocotb
from cocotb.triggers import ClockCycles, RisingEdge, with_timeout

from sim.runner import load_params

PERIOD_NS = 50  # the harness's own clock (sim/harness.py); only cycle counts matter


@cocotb.test()
async def run_vectors(dut):
    """Run every vector of ``vectors.hex``; optionally reset once in the middle."""
    params = load_params()
    dut.reload.value = 0
    dut.rst.value = 1
    await ClockCycles(dut.clk, 2)
    dut.rst.value = 0
    reset_at = params.get("reset_at")
    if reset_at:
        # A reset in the middle of an inference: the harness restarts every vector.
        await ClockCycles(dut.clk, int(reset_at))
        dut.rst.value = 1
        await ClockCycles(dut.clk, 2)
        dut.rst.value = 0
    timeout = int(params["timeout_cycles"])
    try:
        await with_timeout(RisingEdge(dut.finished), timeout * PERIOD_NS, "ns")
    except cocotb.triggers.SimTimeoutError:
        raise AssertionError(f"the accelerator did not finish {params['vectors']} inferences "
                             f"within {timeout} cycles (done never rose)") from None
