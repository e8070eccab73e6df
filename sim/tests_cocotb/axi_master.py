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
from cocotb.triggers import RisingEdge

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


async def _cut(tb, drv, words, through: int) -> None:
    """Start an inference and soft-reset it while its action packet is open: the sink takes
    the words on offer for ``through`` cycles from the first one (0: none), then stalls."""
    tb.sink.pause = True
    await drv.transport.send(drv.pack_tokens(words))
    for _ in range(1_000_000):
        if int(tb.dut.m_axis_tvalid.value):
            break
        await tb.cycles(1)
    if through:
        tb.sink.pause = False
        await tb.cycles(through)
        tb.sink.pause = True
        await tb.cycles(2)


@cocotb.test()
async def soft_reset_closes_an_open_action_packet(dut):
    """A soft reset while the actions stream out finishes their packet (a word on offer
    goes out unchanged, TVALID never drops, then a word 0 with TLAST) and sets
    STATUS.ACTIONS_CUT; the driver's
    soft_reset drops that packet; the next inference is exact (vector 1, three times)."""
    _, regmap, vectors, out, ram = _setup()
    tb, drv = await open_driver(dut, regmap, **ram)
    n_act, nb = drv.params["ACTION_WORDS"], drv.params["ACTION_BYTES"]
    violations = []

    async def stream_rule():
        # AXI4-Stream: a beat on offer stays on offer, unchanged, until it is taken.
        offered = None
        while True:
            await RisingEdge(dut.aclk)
            valid, ready = int(dut.m_axis_tvalid.value), int(dut.m_axis_tready.value)
            beat = (int(dut.m_axis_tdata.value), int(dut.m_axis_tlast.value))
            if offered is not None and (not valid or beat != offered):
                violations.append((offered, valid, beat))
            offered = beat if valid and not ready else None

    monitor = cocotb.start_soon(stream_rule())
    ctrl = regmap["CTRL"]
    soft = next(f for f in ctrl.fields if f.name == "SOFT_RESET")
    cuts, lengths, actions, counters = [], [], [], []
    for through in (0, max(1, n_act // 2)):
        await _cut(tb, drv, vectors[0], through)
        await drv.write("CTRL", 1 << soft.lsb)                  # raw: the shell alone
        assert (await drv.status())["ACTIONS_CUT"] == 1
        tb.sink.pause = False
        frame = await drv.transport.recv()
        assert len(frame) % nb == 0 and len(frame) <= nb * n_act, len(frame)
        cuts += [int.from_bytes(frame[k:k + nb], "little", signed=True)
                 for k in range(0, len(frame), nb)]
        lengths.append(len(frame) // nb)
        await drv.clear("ACTIONS_CUT")
        assert (await drv.status())["BUSY"] == 0
        a, c = await drv.run(vectors[1:2])
        actions.append(a)
        counters.append(c)
    # Through the driver: the short packet is received and dropped for the host.
    await _cut(tb, drv, vectors[0], max(1, n_act // 2))
    reset = cocotb.start_soon(drv.soft_reset())
    await tb.cycles(40)              # the reset is taken while the sink still stalls
    tb.sink.pause = False
    await reset
    assert (await drv.status())["ACTIONS_CUT"] == 0
    a, c = await drv.run(vectors[1:2])
    actions.append(a)
    counters.append(c)
    monitor.kill()
    assert not violations, f"TVALID/TDATA changed before TREADY: {violations[:3]}"
    np.savez(out / "soft_reset_closes_an_open_action_packet.npz",
             actions=np.concatenate(actions), cut_words=np.array(cuts),
             cut_lengths=np.array(lengths),
             **{f"counter_{k}": np.concatenate([c[k] for c in counters]) for k in counters[0]})
