"""The host driver (spinal_hw/shell/driver.py) off the simulator: identification against the
register map, word packing, counters shaped like an RTL run's, the generated directory's
content hash, and the memory-mapped transport on file-backed windows (the simulated shell
itself is driven in tests/test_shell.py)."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from quantize.flow import untrained_artifact
from spinal_hw.config import load_config
from spinal_hw.generate import generate
from spinal_hw.params import HardwareParams
from spinal_hw.shell.driver import (
    FIFO,
    DriverError,
    MmioTransport,
    SpinalDriver,
    Transport,
    directory_hash,
    load_regmap,
)
from spinal_hw.shell.regmap import register_map

from .conftest import CONFIGS

DIGEST = "fedcba9876543210" * 4


class Registers(Transport):
    """A device that is only its register file: constants from the map, counters given."""

    def __init__(self, regmap, **overrides):
        self.words = {r.offset: r.value or 0 for r in regmap.registers}
        for name, value in overrides.items():
            self.words[regmap[name].offset] = value
        self.packets: list[bytes] = []

    async def read32(self, offset):
        return self.words[offset]

    async def write32(self, offset, value):
        self.words[offset] = value

    async def send(self, data):
        self.packets.append(data)

    async def recv(self):
        raise AssertionError("not used")


@pytest.fixture(scope="module")
def regmap():
    hw = HardwareParams.from_artifact(untrained_artifact(load_config(CONFIGS / "compact.yaml")))
    return register_map(hw, DIGEST, "p0")


def _open(regmap, **overrides):
    return asyncio.run(SpinalDriver.open(Registers(regmap, **overrides), regmap))


def test_identify_reads_the_parameters_from_the_device(regmap):
    drv = _open(regmap)
    assert drv.token_shape == (4, 64) and drv.action_shape == (4, 7)
    assert drv.params["TOKEN_BYTES"] == 1 and drv.params["ACTION_BYTES"] == 3


@pytest.mark.parametrize("override, message", [
    ({"MAGIC": 0xDEADBEEF}, "MAGIC reads 0xdeadbeef, not 0x53504e4c"),
    ({"VERSION": 7}, "VERSION reads 7; the register map is version 1"),
    ({"HASH_2": 0}, "another design is loaded"),
    ({"COLUMNS": 32}, "COLUMNS reads 32, the register map says 16"),
])
def test_identify_refuses_another_device(regmap, override, message):
    with pytest.raises(DriverError, match=message):
        _open(regmap, **override)


def test_words_pack_to_little_endian_beats_and_actions_sign_extend(regmap):
    drv = _open(regmap)
    words = np.zeros((4, 64), dtype=np.int64)
    words[0, :3] = [-1, 127, -128]
    packet = drv.pack_tokens(words)
    assert len(packet) == 256 and packet[:3] == bytes([0xFF, 0x7F, 0x80])
    actions = np.arange(28).reshape(4, 7) - 14
    actions[3, 6] = -(1 << 23)
    data = b"".join(int(a).to_bytes(3, "little", signed=True) for a in actions.reshape(-1))
    assert np.array_equal(drv.unpack_actions(data), actions)
    with pytest.raises(DriverError, match=r"input words must lie in \[-128, 127\]"):
        drv.pack_tokens(words + 200)
    with pytest.raises(DriverError, match=r"integer \[4, 64\]"):
        drv.pack_tokens(words[:, :10])
    with pytest.raises(DriverError, match="83 bytes, not 84"):
        drv.unpack_actions(data[:-1])


def test_counters_come_back_shaped_like_an_rtl_run(regmap):
    drv = _open(regmap, CYCLES=1401, SPIKE_COUNTS_2_3=9, SAT_CURRENT_1=4)
    c = asyncio.run(drv.counters())
    assert c["cycles"] == 1401 and c["spike_counts"].shape == (3, 4)
    assert c["spike_counts"][2, 3] == 9 and c["sat_current"].tolist() == [0, 4, 0, 0]


def test_control_writes_use_the_tables_bits(regmap):
    drv = _open(regmap)
    dev = drv.transport
    asyncio.run(drv.enable_irq())
    assert dev.words[regmap["CTRL"].offset] == 1
    asyncio.run(drv.soft_reset())
    assert dev.words[regmap["CTRL"].offset] == 0b11
    asyncio.run(drv.clear("DONE", "ERR_LATE_TLAST"))
    assert dev.words[regmap["STATUS"].offset] == 0b1010


def test_directory_hash_is_the_registers_and_follows_the_memories(tmp_path):
    artifact = untrained_artifact(load_config(CONFIGS / "compact.yaml"))
    generate(artifact, tmp_path / "d", shell="axi", name="p0")
    regs = load_regmap(tmp_path / "d")
    assert directory_hash(tmp_path / "d") == regs.content_hash
    gains = tmp_path / "d" / "mem" / "gains.hex"
    gains.write_text(gains.read_text().replace("0", "1", 1))
    assert directory_hash(tmp_path / "d") != regs.content_hash
    generate(artifact, tmp_path / "bare")
    with pytest.raises(DriverError, match="no AXI shell design"):
        load_regmap(tmp_path / "bare")
    assert json.loads((tmp_path / "d" / "p0_axi.json").read_text())["shell"]["content_hash"] \
        == regs.content_hash


def test_mmio_transport_on_file_backed_windows(tmp_path):
    regs, fifo = tmp_path / "uio0", tmp_path / "uio1"
    regs.write_bytes(bytes(2 * 4096))
    fifo.write_bytes(bytes(4096))
    # The shell's window at 0x1000 of its "device": /dev/mem at a physical base, say.
    t = MmioTransport(str(regs), 0x1000, fifo=str(fifo), size=4096)
    try:
        asyncio.run(t.write32(0x24, 0xA1B2C3D4))
        assert asyncio.run(t.read32(0x24)) == 0xA1B2C3D4
        t.fifo.write(FIFO["TDFV"], 100)                      # room for 100 words
        asyncio.run(t.send(bytes(range(1, 7))))                # 6 bytes: two words
        assert t.fifo.read(FIFO["TLR"]) == 6
        assert t.fifo.read(FIFO["TDFD"]) == 0x0605            # the last word written, padded
        t.fifo.write(FIFO["RDFO"], 1)
        t.fifo.write(FIFO["RLR"], 6)
        t.fifo.write(FIFO["RDFD"], 0x44332211)
        assert asyncio.run(t.recv()) == bytes([0x11, 0x22, 0x33, 0x44, 0x11, 0x22])
    finally:
        t.close()
    raw = regs.read_bytes()
    assert raw[0x1024:0x1028] == bytes([0xD4, 0xC3, 0xB2, 0xA1])   # little-endian word


def test_soft_reset_drops_the_action_packet_it_cut(regmap):
    """STATUS.ACTIONS_CUT after the reset: the shell finished an open action packet early;
    the driver receives and drops it and clears the bit (without it, nothing is received)."""
    cut = next(f for f in regmap["STATUS"].fields if f.name == "ACTIONS_CUT")

    class Cut(Registers):
        received = 0

        async def recv(self):
            self.received += 1
            return b"\0" * 6

    dev = Cut(regmap, STATUS=1 << cut.lsb)
    drv = asyncio.run(SpinalDriver.open(dev, regmap))
    asyncio.run(drv.soft_reset())
    assert dev.received == 1 and dev.words[regmap["STATUS"].offset] == 1 << cut.lsb  # w1c
    assert dev.words[regmap["CTRL"].offset] & 0b10
