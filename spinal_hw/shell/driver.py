"""The host driver of the AXI shell: the register map and the two streams, nothing else.

:class:`SpinalDriver` reads every parameter it needs (words per inference, bytes per beat,
layers, array) from the design's registers, checks them and the identification block against
the register map the generator wrote (``<prefix>_regs.json``), and runs inferences through a
:class:`Transport`. Two transports implement it:

- a simulation transport on cocotbext-axi (:class:`sim.axi_bench.CocotbTransport`: the
  shell's Verilog on Icarus or Verilator, as the tests drive it);
- :class:`MmioTransport`: a board, the register window mapped from a UIO device
  (``/dev/uioN``) or ``/dev/mem``, the streams through a memory-mapped AXI4-Stream FIFO
  (Xilinx PG080 ``axi_fifo_mm_s``) placed beside the shell in the block design.

The same driver code runs on both, so the host code proven in simulation is the code that
runs beside the board. The API is ``async`` (cocotb needs it); on a board, ``asyncio.run``
it.
"""

from __future__ import annotations

import abc
import asyncio
import json
import mmap
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from spinal_hw.errors import SpinalError

from .regmap import MAGIC, RegisterMap, content_hash

__all__ = ["DriverError", "MmioTransport", "SpinalDriver", "Transport", "directory_hash",
           "load_regmap"]


class DriverError(SpinalError):
    """The device is not the design of the register map, or it misbehaved."""


class Transport(abc.ABC):
    """How the driver reaches the shell: 32-bit register accesses and one packet per call on
    each stream."""

    @abc.abstractmethod
    async def read32(self, offset: int) -> int:
        """The register at byte ``offset`` of the AXI4-Lite window."""

    @abc.abstractmethod
    async def write32(self, offset: int, value: int) -> None:
        """Write all four bytes of the register at ``offset``."""

    async def read_many(self, offsets: list[int]) -> list[int]:
        """The registers at ``offsets``, in order (a transport that can keep several reads
        in flight overrides this)."""
        return [await self.read32(o) for o in offsets]

    async def write_many(self, writes: list[tuple[int, int]]) -> None:
        """``(offset, value)`` register writes, in order (a transport that can keep several
        writes in flight overrides this)."""
        for offset, value in writes:
            await self.write32(offset, value)

    @abc.abstractmethod
    async def send(self, data: bytes) -> None:
        """Send ``data`` on the token stream as one packet (TLAST on its last beat)."""

    @abc.abstractmethod
    async def recv(self) -> bytes:
        """The next packet of the action stream, up to and including its TLAST beat."""

    async def wait_irq(self, timeout_s: float) -> bool:
        """Wait for ``irq`` (False after ``timeout_s``); the default has no interrupt line
        and returns False at once, so the driver polls ``STATUS`` instead."""
        return False


def load_regmap(directory: str | Path) -> RegisterMap:
    """The register map of a generated shell directory (its ``<prefix>_regs.json``, named by
    the design's ``<top>.json``)."""
    root = Path(directory)
    for candidate in sorted(root.glob("*.json")):
        info = json.loads(candidate.read_text())
        if isinstance(info, dict) and info.get("top") == candidate.stem and "shell" in info:
            return RegisterMap.from_json(json.loads((root / info["shell"]["regmap"]).read_text()))
    raise DriverError(f"{root}: no AXI shell design (<top>.json with a 'shell' section)")


def directory_hash(directory: str | Path) -> str:
    """The content hash of a generated directory, recomputed from its ``<top>.json`` and
    ``mem/*.hex`` (:func:`spinal_hw.shell.regmap.content_hash`)."""
    root = Path(directory)
    for candidate in sorted(root.glob("*.json")):
        info = json.loads(candidate.read_text())
        if isinstance(info, dict) and info.get("top") == candidate.stem:
            images = {p.relative_to(root).as_posix(): p.read_text()
                      for p in sorted((root / "mem").glob("*.hex"))}
            return content_hash(info["parameters"], info["layers"], images)
    raise DriverError(f"{root}: no generated design (<top>.json)")


class SpinalDriver:
    """Inferences, counters, status and control of one shell over a :class:`Transport`.

    Open it with :meth:`open` (which checks the device against the map and reads the
    parameters); then :meth:`infer` or :meth:`run`.

    Attributes
    ----------
    params : dict of str to int
        Every ``param`` register, read from the device (``TOKEN_WORDS``, ``ROWS``, ...).
    layer_in, layer_out : list of int
        The ``LAYER_IN_k`` / ``LAYER_OUT_k`` registers.
    """

    def __init__(self, transport: Transport, regmap: RegisterMap):
        self.transport, self.map = transport, regmap
        self.params: dict[str, int] = {}
        self.layer_in: list[int] = []
        self.layer_out: list[int] = []

    @classmethod
    async def open(cls, transport: Transport, regmap: RegisterMap) -> SpinalDriver:
        """A driver whose device has been identified (:meth:`identify`)."""
        drv = cls(transport, regmap)
        await drv.identify()
        return drv

    async def read(self, name: str) -> int:
        """The register ``name`` of the map."""
        return await self.transport.read32(self.map[name].offset)

    async def write(self, name: str, value: int) -> None:
        await self.transport.write32(self.map[name].offset, value & 0xFFFF_FFFF)

    def _mask(self, register: str, name: str) -> int:
        for f in self.map[register].fields:
            if f.name == name:
                return ((1 << f.width) - 1) << f.lsb
        raise KeyError(f"{register} has no field {name}")

    async def identify(self) -> None:
        """Check ``MAGIC``, ``VERSION``, the content hash and every parameter register
        against the map, and keep the parameters.

        Raises
        ------
        DriverError
            Naming the first register that disagrees.
        """
        magic = await self.read("MAGIC")
        if magic != MAGIC:
            raise DriverError(f"MAGIC reads 0x{magic:08x}, not 0x{MAGIC:08x}: not a spinal-hw "
                              f"shell at this address")
        version = await self.read("VERSION")
        if version != self.map.version:
            raise DriverError(f"VERSION reads {version}; the register map is version "
                              f"{self.map.version}")
        hashed = "".join([f"{await self.read(f'HASH_{k}'):08x}" for k in range(4)])
        if not self.map.content_hash.startswith(hashed):
            raise DriverError(f"content hash {hashed} is not the register map's "
                              f"{self.map.content_hash[:32]}: another design is loaded")
        params: dict[str, int] = {}
        for reg in self.map.registers:
            if reg.group == "param":
                got = await self.transport.read32(reg.offset)
                if got != reg.value:
                    raise DriverError(f"{reg.name} reads {got}, the register map says "
                                      f"{reg.value}")
                params[reg.name] = got
        self.params = params
        self.layer_in = [params[f"LAYER_IN_{k}"] for k in range(params["LAYERS"])]
        self.layer_out = [params[f"LAYER_OUT_{k}"] for k in range(params["LAYERS"])]

    # -- words <-> bytes ------------------------------------------------------------------
    @property
    def token_shape(self) -> tuple[int, int]:
        """``(T, d_in)`` of one inference's input words."""
        return self.params["ROWS"], self.layer_in[0]

    @property
    def action_shape(self) -> tuple[int, int]:
        return self.params["ROWS"], self.layer_out[-1]

    def pack_tokens(self, words: np.ndarray) -> bytes:
        """Input words ``[T, d_in]`` as the token packet: one little-endian
        ``TOKEN_BYTES`` beat per word, token-major."""
        words = np.asarray(words)
        if words.shape != self.token_shape or not np.issubdtype(words.dtype, np.integer):
            raise DriverError(f"input words must be integer {list(self.token_shape)}, not "
                              f"{words.dtype} {list(words.shape)}")
        lo, hi = -(1 << (self.params["INPUT_BITS"] - 1)), 1 << (self.params["INPUT_BITS"] - 1)
        if words.min() < lo or words.max() >= hi:
            raise DriverError(f"input words must lie in [{lo}, {hi - 1}]")
        nb = self.params["TOKEN_BYTES"]
        return b"".join(int(w).to_bytes(nb, "little", signed=True)
                        for w in words.reshape(-1))

    def unpack_actions(self, data: bytes) -> np.ndarray:
        """The action packet as ``[T, d_out]`` signed words."""
        nb, n = self.params["ACTION_BYTES"], self.params["ACTION_WORDS"]
        if len(data) != nb * n:
            raise DriverError(f"the action packet has {len(data)} bytes, not {nb * n} "
                              f"({n} words of {nb})")
        words = [int.from_bytes(data[k * nb:(k + 1) * nb], "little", signed=True)
                 for k in range(n)]
        return np.array(words, dtype=np.int64).reshape(self.action_shape)

    # -- control and status ---------------------------------------------------------------
    async def status(self) -> dict[str, int]:
        """Each ``STATUS`` field."""
        word = await self.read("STATUS")
        return {f.name: (word >> f.lsb) & ((1 << f.width) - 1)
                for f in self.map["STATUS"].fields}

    async def clear(self, *fields: str) -> None:
        """Clear sticky ``STATUS`` bits (``"DONE"``, ``"ERR_EARLY_TLAST"``, ...)."""
        mask = 0
        for name in fields:
            mask |= self._mask("STATUS", name)
        await self.write("STATUS", mask)

    async def enable_irq(self, on: bool = True) -> None:
        await self.write("CTRL", self._mask("CTRL", "IRQ_ENABLE") if on else 0)

    async def soft_reset(self) -> None:
        """Drop the inference in flight (the registers keep their values). An action packet
        it cut short (``STATUS.ACTIONS_CUT``: the shell closed it with TLAST) is received and
        dropped, and the bit cleared, so the next :meth:`infer` reads its own packet."""
        ctrl = await self.read("CTRL")
        await self.write("CTRL", ctrl | self._mask("CTRL", "SOFT_RESET"))
        if "ACTIONS_CUT" in {f.name for f in self.map["STATUS"].fields} \
                and (await self.status())["ACTIONS_CUT"]:
            await self.transport.recv()
            await self.clear("ACTIONS_CUT")

    async def errors(self) -> dict[str, int]:
        """Token packets dropped since reset, by cause (and, with external weights, weight
        beats read with an AXI error response)."""
        out = {"early_tlast": await self.read("EARLY_TLAST_COUNT"),
               "late_tlast": await self.read("LATE_TLAST_COUNT")}
        if "AXI_READ_ERRORS" in self.map:
            out["axi_read"] = await self.read("AXI_READ_ERRORS")
        return out

    async def set_weight_base(self, address: int) -> None:
        """Where the external weights lie (the byte address of ``mem/weights_ext.hex``'s
        beat 0, aligned to ``AXI_DATA_BITS / 8``); only with external weights. ``aresetn``
        clears it: write it again after a reset.

        Raises
        ------
        DriverError
            The design's weights are on chip, or the address is not aligned or not 64-bit.
        """
        if "WEIGHT_BASE_LO" not in self.map:
            raise DriverError("this design's weights are on chip: it has no WEIGHT_BASE")
        lane = self.params["AXI_DATA_BITS"] // 8
        if not 0 <= address < 1 << 64 or address % lane:
            raise DriverError(f"weight base 0x{address:x} must be a 64-bit address aligned to "
                              f"{lane} bytes (AXI_DATA_BITS / 8)")
        await self.write("WEIGHT_BASE_LO", address & 0xFFFF_FFFF)
        await self.write("WEIGHT_BASE_HI", address >> 32)

    async def counters(self) -> dict[str, Any]:
        """Every counter of the last inference, shaped like an RTL run's (scalars; ``[L, T]``
        spike counts; ``[layers]`` saturations)."""
        out: dict[str, Any] = {}
        arrays: dict[str, dict[tuple[int, ...], int]] = {}
        regs = [reg for reg in self.map.registers if reg.group == "counter"]
        values = await self.transport.read_many([reg.offset for reg in regs])
        for reg, value in zip(regs, values, strict=True):
            if reg.index:
                arrays.setdefault(reg.counter, {})[reg.index] = value
            else:
                out[reg.counter] = value
        for name, cells in arrays.items():
            shape = tuple(max(i[d] for i in cells) + 1 for d in range(len(next(iter(cells)))))
            a = np.zeros(shape, dtype=np.int64)
            for index, value in cells.items():
                a[index] = value
            out[name] = a
        return out

    # -- inferences -----------------------------------------------------------------------
    async def infer(self, words: np.ndarray) -> np.ndarray:
        """One inference: input words ``[T, d_in]`` in, actions ``[T, d_out]`` out."""
        await self.transport.send(self.pack_tokens(words))
        return self.unpack_actions(await self.transport.recv())

    # -- run-time memory writes -----------------------------------------------------------
    async def load_weights(self, source: Any) -> dict[str, int]:
        """Rewrite the on-chip memories (weights, constants, gains) through the ``MEM_*``
        window: a staged row in ``MEM_DATA_*``, a commit per row (``MEM_CTRL.COMMIT``),
        ``MEM_ADDR.ROW`` stepping by itself.

        Parameters
        ----------
        source : Artifact, directory, or mapping
            An artifact of the device's topology (its images are packed for the device's
            array, read from the parameter registers, and its topology hash checked against
            ``TOPOLOGY_*``); a generated directory (its ``mem/*.hex``, its JSON's topology
            hash checked); or a mapping of memory name (``weights``, ``c_bias``, ...,
            ``gains``) to rows (unsigned ints) for some or all memories, whose topology is
            the caller's to vouch for (only shapes are checked).

        Returns
        -------
        dict of str to int
            Rows written per memory.

        Raises
        ------
        DriverError
            No window on this device, a source of another topology or shape, or commits the
            device refused (an inference ran: ``STATUS.BUSY``; the memories then hold a mix
            of old and new rows, so load again when the device is idle).
        """
        if "MEM_CTRL" not in self.map:
            raise DriverError("this design has no run-time memory window (MEM_*): its "
                              "weights are external, or it was generated before issue 15")
        from .regmap import MEM_SELECT_LSB

        names = list(self.map.memories)
        shape = {name: (await self.read(f"MEM_DEPTH_{k}"), await self.read(f"MEM_WIDTH_{k}"))
                 for k, name in enumerate(names)}
        rows = await self._weight_source(source, shape)
        for name, image in rows.items():
            depth, width = shape[name]
            if len(image) != depth or any(not 0 <= int(r) < 1 << width for r in image):
                raise DriverError(f"memory {name}: {len(image)} rows, expected {depth} of "
                                  f"{width} unsigned bits")
        words = self.map["MEM_WORDS"].value
        data = [self.map[f"MEM_DATA_{k}"].offset for k in range(words)]
        staged = await self.transport.read_many(data)
        commit = self._mask("MEM_CTRL", "COMMIT")
        writes: list[tuple[int, int]] = []
        for name, image in rows.items():
            k = names.index(name)
            used = -(-shape[name][1] // 32)
            writes.append((self.map["MEM_ADDR"].offset, k << MEM_SELECT_LSB))
            for row in image:
                row = int(row)
                for w in range(used):
                    word = (row >> (32 * w)) & 0xFFFF_FFFF
                    if staged[w] != word:        # a staged word that stays is not rewritten
                        writes.append((data[w], word))
                        staged[w] = word
                writes.append((self.map["MEM_CTRL"].offset, commit))
        before = await self.transport.read_many([self.map["MEM_COMMITS"].offset,
                                                 self.map["MEM_REFUSED"].offset])
        await self.transport.write_many(writes)
        after = await self.transport.read_many([self.map["MEM_COMMITS"].offset,
                                                self.map["MEM_REFUSED"].offset])
        total = sum(len(image) for image in rows.values())
        refused = (after[1] - before[1]) & 0xFFFF_FFFF
        if refused:
            raise DriverError(f"{refused} of {total} row commits refused (STATUS.BUSY: an "
                              f"inference ran); the memories hold old and new rows: load "
                              f"again when the device is idle")
        if (after[0] - before[0]) & 0xFFFF_FFFF != total:
            raise DriverError(f"MEM_COMMITS rose by {after[0] - before[0]}, not {total}")
        return {name: len(image) for name, image in rows.items()}

    async def _weight_source(self, source: Any, shape: dict[str, tuple[int, int]]
                             ) -> dict[str, list[int]]:
        """The rows ``source`` names, memory by memory, its topology checked."""
        from quantize.artifact import Artifact

        from .. import memimage
        from . import weights

        device = "".join([f"{await self.read(f'TOPOLOGY_{k}'):08x}"
                          for k in range(weights.TOPOLOGY_WORDS)])
        if isinstance(source, Artifact):
            hw = weights.device_hardware(source, self.params)
            if not weights.topology_hash(hw).startswith(device):
                raise DriverError(f"artifact {source.path or '(in memory)'}: its topology is "
                                  f"not the device's (TOPOLOGY_* reads {device})")
            return weights.images(hw)
        if isinstance(source, (str, Path)):
            try:
                info = weights.design_info(source)
            except SpinalError as e:
                raise DriverError(str(e)) from None
            if not info["shell"]["topology_hash"].startswith(device):
                raise DriverError(f"{source}: a design of another topology than the device's")
            out = {}
            for name, (_, width) in shape.items():
                path = Path(source) / "mem" / f"{name}.hex"
                try:
                    out[name] = memimage.parse_hex(path.read_text(), width, str(path))
                except (OSError, ValueError) as e:
                    raise DriverError(str(e)) from None
            return out
        unknown = sorted(set(source) - set(shape))
        if unknown:
            raise DriverError(f"no memory {unknown[0]!r} behind the window; it has "
                              f"{', '.join(shape)}")
        return {name: [int(r) for r in source[name]] for name in shape if name in source}

    async def run(self, words: np.ndarray, *, counters: bool = True
                  ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``N`` inferences of ``words[N, T, d_in]``: actions ``[N, T, d_out]`` and, with
        ``counters``, each counter stacked over the inferences (``[N]``, ``[N, L, T]``,
        ``[N, layers]``)."""
        actions, rows = [], []
        for w in np.asarray(words):
            actions.append(await self.infer(w))
            if counters:
                rows.append(await self.counters())
        stacked = {k: np.stack([np.asarray(r[k]) for r in rows]) for k in rows[0]} if rows \
            else {}
        return np.stack(actions), stacked


#: Register offsets of the AXI4-Stream FIFO (Xilinx PG080, ``axi_fifo_mm_s``, AXI4-Lite
#: data interface) that :class:`MmioTransport` drives.
FIFO = {"ISR": 0x00, "TDFR": 0x08, "TDFV": 0x0C, "TDFD": 0x10, "TLR": 0x14, "RDFR": 0x18,
        "RDFO": 0x1C, "RDFD": 0x20, "RLR": 0x24}
FIFO_RESET_KEY = 0xA5


class _Window:
    """A memory-mapped register window: 32-bit aligned loads and stores only (a byte-wise
    copy would split a register access on the bus)."""

    def __init__(self, path: str, offset: int, size: int):
        page = mmap.PAGESIZE
        base = offset - offset % page
        self.fd = os.open(path, os.O_RDWR | os.O_SYNC)
        self.map = mmap.mmap(self.fd, size + offset - base, mmap.MAP_SHARED,
                             mmap.PROT_READ | mmap.PROT_WRITE, offset=base)
        self.words = memoryview(self.map).cast("I")
        self.skip = (offset - base) // 4

    def read(self, offset: int) -> int:
        return self.words[self.skip + offset // 4]

    def write(self, offset: int, value: int) -> None:
        self.words[self.skip + offset // 4] = value & 0xFFFF_FFFF

    def close(self) -> None:
        self.words.release()
        self.map.close()
        os.close(self.fd)


class MmioTransport(Transport):
    """A board: the shell's AXI4-Lite window and an AXI4-Stream FIFO, memory-mapped.

    Block design (Zynq-7000 / PYNQ class): the processor's AXI master reaches the shell's
    ``s_axil`` and an ``axi_fifo_mm_s`` (PG080, AXI4-Lite data interface, 32-bit); the
    FIFO's ``AXI_STR_TXD`` feeds ``s_axis`` and ``m_axis`` feeds its ``AXI_STR_RXD``,
    through AXI4-Stream data-width converters between the FIFO's 4 bytes and the shell's
    ``TOKEN_BYTES`` / ``ACTION_BYTES`` (byte order little-endian, the packet boundary the
    FIFO's TLR/RLR length); ``irq`` to the interrupt controller (a UIO device, say).

    Parameters
    ----------
    regs : str
        The device file of the shell's window: ``/dev/uioN`` (map 0 at offset 0) or
        ``/dev/mem``.
    regs_offset : int
        Its physical base address with ``/dev/mem`` (0 for a UIO map).
    fifo, fifo_offset : str, int
        The same for the AXI4-Stream FIFO.
    size : int
        Bytes of the shell's window (``2 ** addr_bits`` of the map).
    irq : str, optional
        A UIO device whose interrupt is the shell's ``irq`` (re-armed by writing 1 to it).
    poll_s : float
        Sleep between polls of the receive FIFO's occupancy.
    """

    def __init__(self, regs: str, regs_offset: int = 0, *, fifo: str, fifo_offset: int = 0,
                 size: int = 4096, irq: str | None = None, poll_s: float = 1e-5):
        self.regs = _Window(regs, regs_offset, size)
        self.fifo = _Window(fifo, fifo_offset, 0x40)
        self.irq_fd = os.open(irq, os.O_RDWR) if irq else None
        self.poll_s = poll_s

    def close(self) -> None:
        self.regs.close()
        self.fifo.close()
        if self.irq_fd is not None:
            os.close(self.irq_fd)

    async def read32(self, offset: int) -> int:
        return self.regs.read(offset)

    async def write32(self, offset: int, value: int) -> None:
        self.regs.write(offset, value)

    async def send(self, data: bytes) -> None:
        padded = data + bytes(-len(data) % 4)
        words = np.frombuffer(padded, dtype="<u4")
        while self.fifo.read(FIFO["TDFV"]) < len(words):
            await asyncio.sleep(self.poll_s)
        for w in words:
            self.fifo.write(FIFO["TDFD"], int(w))
        # Writing the length in bytes starts the packet; its last beat carries TLAST.
        self.fifo.write(FIFO["TLR"], len(data))

    async def recv(self) -> bytes:
        while self.fifo.read(FIFO["RDFO"]) == 0:
            await asyncio.sleep(self.poll_s)
        length = self.fifo.read(FIFO["RLR"]) & 0x7F_FFFF
        words = [self.fifo.read(FIFO["RDFD"]) for _ in range(-(-length // 4))]
        return b"".join(w.to_bytes(4, "little") for w in words)[:length]

    async def wait_irq(self, timeout_s: float) -> bool:
        if self.irq_fd is None:
            return False
        import select

        os.write(self.irq_fd, (1).to_bytes(4, "little"))        # unmask
        deadline = time.monotonic() + timeout_s
        while True:
            ready, _, _ = select.select([self.irq_fd], [], [], 0)
            if ready:
                os.read(self.irq_fd, 4)
                return True
            if time.monotonic() >= deadline:
                return False
            await asyncio.sleep(self.poll_s)
