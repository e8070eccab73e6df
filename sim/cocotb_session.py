"""cocotb test module of a persistent session (:mod:`sim.session`): serve batches until told.

The host listens on a Unix socket named in the parameters; this test connects and answers
one line per request. ``run <vectors> <timeout_cycles> [<reset_at>]``: the host has written
the batch's ``vectors.hex`` and ``knobs.hex``; hold reset, pulse ``reload`` so that the
harness reads them, release reset (and with ``reset_at``, reset again for two cycles that
many cycles later), wait for ``finished`` (the harness has then written ``results.hex`` and
``counters.hex``) and answer ``done``. ``quit`` ends the test. Everything per cycle stays in
the simulator, as in :mod:`sim.cocotb_bench`. The compiled Verilator harness
(:file:`sim/verilator_main.cpp`) answers the same lines.
"""

from __future__ import annotations

import socket

import cocotb
from cocotb.triggers import ClockCycles, RisingEdge, with_timeout

from sim.runner import load_params

PERIOD_NS = 50  # the harness's own clock (sim/harness.py)


@cocotb.test()
async def serve(dut):
    """Answer the host's requests until it sends ``quit`` or closes the socket."""
    params = load_params()
    dut.reload.value = 0
    dut.rst.value = 1
    await ClockCycles(dut.clk, 2)
    # Connected only after time 0: the host writes a request's input files once connected,
    # and the harness's time-0 $readmemh must not read them while they are replaced.
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    conn.connect(params["socket"])
    stream = conn.makefile("rwb", buffering=0)
    try:
        while True:
            # Blocking here stops simulated time, which is what a paused bench should do.
            line = stream.readline().decode().split()
            if not line or line[0] == "quit":
                return
            if line[0] != "run" or len(line) not in (3, 4):
                stream.write(f"error unknown request {' '.join(line)!r}\n".encode())
                continue
            timeout = int(line[2])
            dut.rst.value = 1
            dut.reload.value = 1
            await ClockCycles(dut.clk, 2)
            dut.reload.value = 0
            dut.rst.value = 0
            if len(line) == 4 and int(line[3]):
                # A reset in the middle of an inference: the harness restarts every vector.
                await ClockCycles(dut.clk, int(line[3]))
                dut.rst.value = 1
                await ClockCycles(dut.clk, 2)
                dut.rst.value = 0
            try:
                await with_timeout(RisingEdge(dut.finished), timeout * PERIOD_NS, "ns")
            except cocotb.triggers.SimTimeoutError:
                stream.write(f"error the accelerator did not finish {line[1]} inferences "
                             f"within {timeout} cycles (done never rose)\n".encode())
                continue
            stream.write(b"done\n")
    finally:
        stream.close()
        conn.close()
