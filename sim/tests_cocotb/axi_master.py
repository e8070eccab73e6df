"""cocotb tests of the AXI shell with external weights: its AXI4 read master
(:mod:`spinal_hw.shell.axi_master`) against cocotbext-axi's DRAM model, through the host
driver.

Parameters (:func:`sim.runner.load_params`): ``design``, ``vectors``, ``out``, ``idle`` and
``backpressure`` (token and action stream pauses) as in :mod:`sim.tests_cocotb.axi_shell`;
``ar_pause`` and ``r_pause`` (per-cycle stall probabilities of the DRAM model's AR and R
channels: random read latency and R-channel pauses; 0 for both is the fixed-latency memory
the cycle model describes), ``weight_base`` (byte address of the weights in the DRAM
model), ``seed``, ``reset_after``. Protocol checks are asserted here; the actions and
counters are written to ``<test>.npz`` for the host to compare with the golden and cycle
models.
"""

from __future__ import annotations

from pathlib import Path

import cocotb
import numpy as np

from sim.axi_bench import open_driver, weight_image
from sim.runner import load_params
from spinal_hw.shell.driver import load_regmap


def _setup():
    params = load_params()
    regmap = load_regmap(params["design"])
    vectors = np.load(params["vectors"])
    out = Path(params["out"])
    out.mkdir(parents=True, exist_ok=True)
    image = weight_image(params["design"], regmap["AXI_DATA_BITS"].value)
    base = int(params.get("weight_base", 0))
    return params, regmap, vectors, out, {"weights": image, "weight_base": base}


def _save(path: Path, actions, counters) -> None:
    np.savez(path, actions=actions, **{f"counter_{k}": v for k, v in counters.items()})


async def _open(dut, params, regmap, ram, memory_pauses: bool = True):
    tb, drv = await open_driver(dut, regmap, **ram)
    seed = int(params.get("seed", 1))
    tb.set_idle(float(params.get("idle", 0)), seed)
    tb.set_backpressure(float(params.get("backpressure", 0)), seed + 1)
    if memory_pauses:
        _memory_pauses(tb, params)
    return tb, drv


def _memory_pauses(tb, params) -> None:
    tb.set_memory_pauses(float(params.get("ar_pause", 0)), float(params.get("r_pause", 0)),
                         int(params.get("seed", 1)) + 2)


async def _until_reading(tb, drv, cycles: int) -> None:
    """Wait until the core computes and a weight burst is in flight, then ``cycles`` more
    (so a reset lands with beats owed by the memory)."""
    for _ in range(10_000):
        if (await drv.status())["BUSY"]:
            break
    await tb.cycles(cycles)
    for _ in range(100_000):
        if int(tb.dut.m_axi_arvalid.value) or int(tb.dut.m_axi_rvalid.value):
            return
        await tb.cycles(1)
    raise AssertionError("no weight burst while the core computed")


@cocotb.test()
async def weights_over_axi(dut):
    """Every vector, the weights read over AXI4 from the DRAM model at ``weight_base``:
    first with the memory's fixed latency (``weights_over_axi.npz``), then the first
    ``stalled_vectors`` again with the memory's AR and R pauses
    (``weights_over_axi_stalled.npz``)."""
    params, regmap, vectors, out, ram = _setup()
    tb, drv = await _open(dut, params, regmap, ram, memory_pauses=False)
    assert await drv.read("WEIGHT_BASE_LO") == ram["weight_base"] & 0xFFFF_FFFF
    assert await drv.read("WEIGHT_BASE_HI") == ram["weight_base"] >> 32
    actions, counters = await drv.run(vectors)
    _save(out / "weights_over_axi.npz", actions, counters)
    stalled = int(params.get("stalled_vectors", 3))
    if stalled:
        _memory_pauses(tb, params)
        actions, counters = await drv.run(vectors[:stalled])
        _save(out / "weights_over_axi_stalled.npz", actions, counters)
    assert (await drv.errors())["axi_read"] == 0
    assert (await drv.status())["ERR_AXI_READ"] == 0


@cocotb.test()
async def resets_mid_weight_reads(dut):
    """``aresetn`` and then a soft reset while weight bursts are in flight: nothing of the
    interrupted inference comes out, the beats still owed are not taken for the next one,
    which is exact (vectors 1 and 2; the base is written again after ``aresetn``)."""
    params, regmap, vectors, out, ram = _setup()
    tb, drv = await _open(dut, params, regmap, ram)
    at = int(params.get("reset_after", 20))
    await drv.transport.send(drv.pack_tokens(vectors[0]))
    await _until_reading(tb, drv, at)
    await tb.reset()
    assert await drv.read("WEIGHT_BASE_LO") == 0, "aresetn left WEIGHT_BASE"
    await drv.set_weight_base(ram["weight_base"])
    await tb.cycles(2 * at)
    assert tb.sink.empty(), "an action word came out after aresetn"
    a1, c1 = await drv.run(vectors[1:2])
    await drv.transport.send(drv.pack_tokens(vectors[0]))
    await _until_reading(tb, drv, at)
    await drv.soft_reset()
    await tb.cycles(2 * at)
    assert tb.sink.empty(), "an action word came out after a soft reset"
    a2, c2 = await drv.run(vectors[2:3])
    assert await drv.read("INFERENCES") == 2
    _save(out / "resets_mid_weight_reads.npz", np.concatenate([a1, a2]),
          {k: np.concatenate([c1[k], c2[k]]) for k in c1})


@cocotb.test()
async def read_errors_are_flagged_not_hung(dut):
    """The DRAM model answers SLVERR to some beats: the inference still ends (DONE, its
    action packet), ``STATUS.ERR_AXI_READ`` is set and ``AXI_READ_ERRORS`` counts every
    such beat; cleared, with the memory healthy again, the next inference is exact."""
    params, regmap, vectors, out, ram = _setup()
    tb, drv = await _open(dut, params, regmap, ram)
    healthy = tb.ram._read
    failures = 0

    async def failing(address, length):
        nonlocal failures
        # Every fifth beat fails (cocotbext-axi answers a read that raises with SLVERR).
        failures += 1
        if failures % 5 == 0:
            raise OSError("injected DRAM error")
        return await healthy(address, length)

    tb.ram._read = failing
    await drv.infer(vectors[0])
    tb.ram._read = healthy
    status = await drv.status()
    assert status["DONE"] == 1 and status["ERR_AXI_READ"] == 1 and status["BUSY"] == 0
    assert (await drv.errors())["axi_read"] == failures // 5 > 0
    await drv.clear("DONE", "ERR_AXI_READ")
    assert (await drv.status())["ERR_AXI_READ"] == 0
    actions, counters = await drv.run(vectors[1:2])
    assert (await drv.errors())["axi_read"] == failures // 5
    _save(out / "read_errors_are_flagged_not_hung.npz", actions, counters)
