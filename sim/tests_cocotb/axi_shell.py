"""cocotb tests of the AXI shell (``<prefix>_axi``), through the host driver.

Parameters (:func:`sim.runner.load_params`): ``design`` (the generated directory),
``vectors`` (``.npy`` input words ``[N, T, d_in]``), ``out`` (a directory: each test writes
``<test>.npz`` of what it read, for the host to compare with the golden model and the cycle
model), ``idle`` and ``backpressure`` (pause probabilities per cycle on the token and action
streams), ``seed``. The protocol checks (TLAST, nothing stale after a reset, error
counters, SLVERR) are asserted here; the numbers are compared by the host.
"""

from __future__ import annotations

from pathlib import Path

import cocotb
import numpy as np
from cocotbext.axi import AxiStreamFrame

from sim.axi_bench import open_driver
from sim.runner import load_params
from spinal_hw.shell.axi import SLVERR
from spinal_hw.shell.driver import load_regmap


def _setup():
    params = load_params()
    regmap = load_regmap(params["design"])
    vectors = np.load(params["vectors"])
    out = Path(params["out"])
    out.mkdir(parents=True, exist_ok=True)
    return params, regmap, vectors, out


def _save(path: Path, actions, counters) -> None:
    np.savez(path, actions=actions, **{f"counter_{k}": v for k, v in counters.items()})


async def _until_busy(tb, drv, cycles: int) -> None:
    """Wait until the core computes, then ``cycles`` more."""
    for _ in range(10_000):
        if (await drv.status())["BUSY"]:
            break
    await tb.cycles(cycles)


@cocotb.test()
async def streams_vectors(dut):
    """Every vector through the driver with random pauses; DONE and irq after each one."""
    params, regmap, vectors, out = _setup()
    tb, drv = await open_driver(dut, regmap)
    seed = int(params.get("seed", 1))
    tb.set_idle(float(params.get("idle", 0)), seed)
    tb.set_backpressure(float(params.get("backpressure", 0)), seed + 1)
    await drv.enable_irq()
    actions, rows = [], []
    for w in vectors:
        actions.append(await drv.infer(w))
        assert await drv.transport.wait_irq(1e-3), "irq did not rise after an inference"
        assert (await drv.status())["DONE"] == 1
        rows.append(await drv.counters())
        await drv.clear("DONE")
        assert int(dut.irq.value) == 0, "irq stayed high after DONE was cleared"
    assert await drv.read("INFERENCES") == len(vectors)
    counters = {k: np.stack([np.asarray(r[k]) for r in rows]) for k in rows[0]}
    _save(out / "streams_vectors.npz", np.stack(actions), counters)


@cocotb.test()
async def resets_mid_inference(dut):
    """aresetn, then a soft reset, in the middle of an inference, and a soft reset in the
    middle of a token packet: nothing of the interrupted one comes out, and the next
    inference is exact (vectors 1, 2, 1)."""
    params, regmap, vectors, out = _setup()
    tb, drv = await open_driver(dut, regmap)
    at = int(params.get("reset_after", 50))
    await drv.transport.send(drv.pack_tokens(vectors[0]))
    await _until_busy(tb, drv, at)
    await tb.reset()
    await tb.cycles(2 * at)
    assert tb.sink.empty(), "an action word came out after aresetn"
    assert await drv.read("INFERENCES") == 0
    a1, c1 = await drv.run(vectors[1:2])
    await drv.transport.send(drv.pack_tokens(vectors[0]))
    await _until_busy(tb, drv, at)
    await drv.soft_reset()
    await tb.cycles(2 * at)
    assert tb.sink.empty(), "an action word came out after a soft reset"
    a2, c2 = await drv.run(vectors[2:3])
    assert await drv.read("INFERENCES") == 2
    # A soft reset in the middle of a token packet: the rest of it is swallowed up to its
    # TLAST (not taken for a new inference, not counted as an error).
    await tb.source.send(AxiStreamFrame(drv.pack_tokens(vectors[0])))
    await tb.cycles(drv.params["TOKEN_WORDS"] // 2)
    tb.source.pause = True
    await drv.soft_reset()
    tb.source.pause = False
    await tb.source.wait()
    await tb.cycles(2 * at)
    assert tb.sink.empty(), "the rest of a packet cut by a soft reset was computed"
    assert (await drv.status())["BUSY"] == 0
    assert await drv.errors() == {"early_tlast": 0, "late_tlast": 0}
    a3, c3 = await drv.run(vectors[1:2])
    _save(out / "resets_mid_inference.npz", np.concatenate([a1, a2, a3]),
          {k: np.concatenate([c1[k], c2[k], c3[k]]) for k in c1})


@cocotb.test()
async def malformed_token_packets(dut):
    """Early and late TLAST: dropped, counted, flagged, never a hang; the next inference is
    exact. irq only with IRQ_ENABLE; byte strobes; unmapped and read-only registers answer
    SLVERR."""
    _, regmap, vectors, out = _setup()
    tb, drv = await open_driver(dut, regmap)
    packet = drv.pack_tokens(vectors[0])
    n = drv.params["TOKEN_BYTES"]
    await tb.send_raw(packet[: 3 * n])                      # TLAST on word 3 of many
    await tb.cycles(20)
    assert await drv.errors() == {"early_tlast": 1, "late_tlast": 0}
    assert (await drv.status())["ERR_EARLY_TLAST"] == 1
    await tb.send_raw(packet + packet[: 5 * n])             # no TLAST on the last word
    await tb.cycles(20)
    assert await drv.errors() == {"early_tlast": 1, "late_tlast": 1}
    status = await drv.status()
    assert status["ERR_LATE_TLAST"] == 1 and status["BUSY"] == 0
    assert tb.sink.empty(), "a dropped packet produced action words"
    await drv.clear("ERR_EARLY_TLAST", "ERR_LATE_TLAST")
    status = await drv.status()
    assert status["ERR_EARLY_TLAST"] == status["ERR_LATE_TLAST"] == 0
    assert await drv.read("INFERENCES") == 0
    # A late packet followed at once by a good one: the good one is computed.
    await tb.send_raw(packet + packet[:n])
    actions, counters = await drv.run(vectors[:2])
    assert await drv.errors() == {"early_tlast": 1, "late_tlast": 2}
    # DONE is set, but without IRQ_ENABLE the line stays low.
    assert (await drv.status())["DONE"] == 1 and int(dut.irq.value) == 0
    # Byte strobes: a write to byte lane 1 of CTRL leaves IRQ_ENABLE (bit 0) alone.
    ctrl = regmap["CTRL"].offset
    await tb.lite.write(ctrl, b"\x01")
    assert await drv.read("CTRL") == 1 and int(dut.irq.value) == 1
    await tb.lite.write(ctrl + 1, b"\x00")
    assert await drv.read("CTRL") == 1
    await drv.enable_irq(False)
    assert int(dut.irq.value) == 0
    top = 1 << regmap.addr_bits
    resp = await tb.lite.read(top - 4, 4)
    assert resp.resp == SLVERR, f"unmapped read answered {resp.resp}"
    wresp = await tb.lite.write(regmap["MAGIC"].offset, b"\0\0\0\0")
    assert wresp.resp == SLVERR, f"write to MAGIC answered {wresp.resp}"
    assert await drv.read("MAGIC") == regmap.magic
    _save(out / "malformed_token_packets.npz", actions, counters)
