"""cocotb tests of the AXI shell's run-time memory window (``MEM_*``), through the host
driver's :meth:`~spinal_hw.shell.driver.SpinalDriver.load_weights`.

Parameters (:func:`sim.runner.load_params`): ``design`` (the generated directory of artifact
A, whose ``mem/*.hex`` the simulation loads at time 0), ``other`` (artifact B, saved; same
topology), ``foreign`` (a saved artifact of another topology), ``vectors`` (``.npy`` input
words ``[N, T, d_in]``), ``out`` (``weight_window.npz``: the actions of each phase, for the
host to compare with the golden models of A and B), ``idle`` / ``backpressure`` / ``seed``.
The protocol checks (SLVERR on a refused commit, the counters, the driver's errors) are
asserted here.
"""

from __future__ import annotations

from pathlib import Path

import cocotb
import numpy as np

from quantize.artifact import load_artifact
from sim.axi_bench import open_driver
from sim.runner import load_params
from spinal_hw import memimage
from spinal_hw.shell.axi import OKAY, SLVERR
from spinal_hw.shell.driver import DriverError, load_regmap
from spinal_hw.shell.regmap import MEM_SELECT_LSB


async def _counts(drv) -> tuple[int, int]:
    return await drv.read("MEM_COMMITS"), await drv.read("MEM_REFUSED")


async def _commit(tb, drv, select: int, row: int) -> int:
    """One staged-row commit at (select, row); its BRESP."""
    await drv.write("MEM_ADDR", select << MEM_SELECT_LSB | row)
    resp = await tb.lite.write(drv.map["MEM_CTRL"].offset,
                               drv._mask("MEM_CTRL", "COMMIT").to_bytes(4, "little"))
    return resp.resp


@cocotb.test()
async def weights_swapped_at_run_time(dut):
    """A's vectors; B's weights loaded over AXI4-Lite, B's vectors; commits during an
    inference refused (SLVERR, counted, the inference computed on one set of numbers), a
    driver's load during one raises; out-of-range commits refused; back to A."""
    params = load_params()
    regmap = load_regmap(params["design"])
    vectors = np.load(params["vectors"])
    out = Path(params["out"])
    out.mkdir(parents=True, exist_ok=True)
    tb, drv = await open_driver(dut, regmap)
    seed = int(params.get("seed", 1))
    tb.set_idle(float(params.get("idle", 0)), seed)
    tb.set_backpressure(float(params.get("backpressure", 0)), seed + 1)
    design, other = params["design"], params["other"]
    rows = sum(regmap[f"MEM_DEPTH_{k}"].value for k in range(len(regmap.memories)))

    a1, _ = await drv.run(vectors, counters=False)
    # An artifact of another topology: refused before anything is written.
    try:
        await drv.load_weights(load_artifact(params["foreign"]))
    except DriverError as e:
        assert "topology is not the device's" in str(e), str(e)
    else:
        raise AssertionError("load_weights took an artifact of another topology")
    assert await _counts(drv) == (0, 0)
    # B as an artifact: its images packed for the device's array.
    written = await drv.load_weights(load_artifact(other))
    assert sum(written.values()) == rows and set(written) == set(regmap.memories)
    assert await _counts(drv) == (rows, 0)
    b1, _ = await drv.run(vectors, counters=False)

    # A commit while an inference runs: refused, counted, nothing written, ROW kept. The
    # action stream is held (TREADY low), so the inference stays busy as long as needed.
    tb.set_backpressure(0)
    tb.sink.pause = True
    await drv.transport.send(drv.pack_tokens(vectors[0]))
    for _ in range(10_000):
        if (await drv.status())["BUSY"]:
            break
    for k in range(regmap["MEM_WORDS"].value):
        await drv.write(f"MEM_DATA_{k}", 0x5A5A_5A5A)       # garbage, never to land
    assert await _commit(tb, drv, 0, 0) == SLVERR
    assert await drv.read("MEM_ADDR") == 0, "a refused commit stepped MEM_ADDR.ROW"
    assert await _counts(drv) == (rows, 1)
    # The driver's load of A's biases during the inference: every row refused, an error.
    k = regmap.memories.index("c_bias")
    width, depth = regmap[f"MEM_WIDTH_{k}"].value, regmap[f"MEM_DEPTH_{k}"].value
    path = Path(design) / "mem" / "c_bias.hex"
    bias = memimage.parse_hex(path.read_text(), width, str(path))
    try:
        await drv.load_weights({"c_bias": bias})
    except DriverError as e:
        assert f"{depth} of {depth} row commits refused" in str(e), str(e)
    else:
        raise AssertionError("load_weights during an inference did not raise")
    assert await _counts(drv) == (rows, depth + 1)
    assert (await drv.status())["BUSY"] == 1
    tb.sink.pause = False
    busy = drv.unpack_actions(await drv.transport.recv())     # computed on B, untouched
    tb.set_backpressure(float(params.get("backpressure", 0)), seed + 2)
    # Out of range: a select past the memories, a row past one's depth.
    await tb.cycles(10)
    assert await _commit(tb, drv, len(regmap.memories), 0) == SLVERR
    assert await _commit(tb, drv, 0, regmap["MEM_DEPTH_0"].value) == SLVERR
    assert await _counts(drv) == (rows, depth + 3)
    assert await _commit(tb, drv, 0, 0) == OKAY        # idle and in range: taken
    assert await drv.read("MEM_ADDR") == 1

    # A again from its directory's mem/*.hex (row 0 of the weights rewritten with it).
    await drv.load_weights(design)
    a2, _ = await drv.run(vectors, counters=False)
    np.savez(out / "weight_window.npz", a1=a1, b1=b1, busy=busy[None], a2=a2)
