"""The AXI4-Lite register map of the shell: one table, four renderings.

:func:`register_map` builds the map of one design from its :class:`HardwareParams` (and its
content hash) as plain data; everything else is rendered from that one table, so the forms
cannot disagree:

- the decode of :class:`spinal_hw.shell.axi.AxiShell` (its read multiplexer and its writable
  registers are elaborated from :attr:`RegisterMap.registers`; a register the shell does not
  know is an error at elaboration),
- a Markdown table (:meth:`RegisterMap.markdown`, ``<prefix>_regs.md`` and
  ``docs/registers.md`` for the compact config),
- a C header (:meth:`RegisterMap.c_header`, ``<prefix>_regs.h``),
- the Python driver's map (:meth:`RegisterMap.to_json`, ``<prefix>_regs.json``, which
  :class:`spinal_hw.shell.driver.SpinalDriver` reads back with :meth:`RegisterMap.from_json`).

Layout: 32-bit registers at word-aligned byte offsets. The identification block sits at fixed
offsets in every design (``MAGIC`` at 0, ``VERSION`` at 4), so a driver can tell a spinal
shell and the map's format before it trusts anything else; the rest is allocated in table
order, each group starting on a 16-byte boundary and each array (per layer, per layer and
step) contiguous, row-major.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from typing import Any

from quantize.backends import COUNTER_TABLE
from spinal_hw.config import ceil_log2

from .. import memimage
from ..params import HardwareParams
from .axi_master import AXI4_MAX_BURST, master_params
from .weights import TOPOLOGY_WORDS, topology_hash

__all__ = ["MAGIC", "VERSION", "Field", "Register", "RegisterMap", "content_hash",
           "register_map"]

#: ``MAGIC`` reads ASCII "SPNL" (big-endian letters in a little-endian word's bytes 3..0).
MAGIC = 0x53504E4C
#: The register map's format version: bump it when a register moves or changes meaning.
VERSION = 1
#: Words of the content hash in the identification block (the SHA-256's first 128 bits).
HASH_WORDS = 4
#: The smallest address window (4 KiB, the granule of Vivado's address editor).
MIN_ADDR_BITS = 12

DATAFLOW_CODES = {"broadcast": 0, "row_parallel": 1}
#: ``PE`` register codes (``array.pe``); the register exists in bit-serial designs only, so
#: that a multiplying design's map (and Verilog) is what it was before there was a choice.
PE_CODES = {"multiply": 0, "bit_serial": 1}
PLACEMENT_CODES = {"on-chip": 0, "external": 1}


@dataclass(frozen=True)
class Field:
    """A bit field of a control or status register.

    Attributes
    ----------
    name : str
    lsb, width : int
    access : {"rw", "w1p", "ro", "w1c"}
        ``w1p``: writing 1 pulses it for one cycle (reads 0); ``w1c``: sticky, writing 1
        clears it.
    doc : str
    """

    name: str
    lsb: int
    width: int
    access: str
    doc: str


@dataclass(frozen=True)
class Register:
    """One 32-bit register.

    Attributes
    ----------
    name : str
        Upper case, unique; an array element is ``<ARRAY>_<i>[_<j>]``.
    offset : int
        Byte offset in the AXI4-Lite window.
    access : {"ro", "rw"}
        ``rw`` registers (or their fields) are written by the host; a write elsewhere is
        answered ``SLVERR`` and changes nothing.
    group : str
        ``id``, ``param``, ``control``, ``counter`` or ``weights``.
    doc : str
    value : int or None
        The constant an ``id`` or ``param`` register reads.
    counter : str or None
        The core's counter port a ``counter`` register reads (a name of
        :data:`quantize.backends.COUNTER_TABLE`).
    index : tuple of int
        The element of an array register (``(layer,)``, ``(spiking layer, step)``).
    fields : tuple of Field
    """

    name: str
    offset: int
    access: str
    group: str
    doc: str
    value: int | None = None
    counter: str | None = None
    index: tuple[int, ...] = ()
    fields: tuple[Field, ...] = ()

    @property
    def array(self) -> str | None:
        """The array this register is an element of (``SPIKE_COUNTS``), or None."""
        return self.name.rsplit("_", len(self.index))[0] if self.index else None


@dataclass(frozen=True)
class RegisterMap:
    """The register map of one design (see the module docstring).

    Attributes
    ----------
    prefix : str
        The design's ``--name``: C macros are ``<PREFIX>_...``.
    top : str
        The shell's module name.
    content_hash : str
        The design's SHA-256 (:func:`content_hash`), 64 hex digits.
    registers : tuple of Register
        In offset order.
    addr_bits : int
        Width of the AXI4-Lite address (the window is ``2 ** addr_bits`` bytes).
    magic, version : int
    memories : tuple of str
        The memories behind the run-time write window (``MEM_*``), in ``MEM_ADDR.SELECT``
        order; empty without the window.
    """

    prefix: str
    top: str
    content_hash: str
    registers: tuple[Register, ...]
    addr_bits: int
    magic: int = MAGIC
    version: int = VERSION
    memories: tuple[str, ...] = ()
    _by_name: dict[str, Register] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._by_name.update({r.name: r for r in self.registers})

    def __getitem__(self, name: str) -> Register:
        return self._by_name[name]

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def arrays(self) -> dict[str, dict[str, Any]]:
        """Each array's ``base`` offset, ``shape`` and element ``stride`` (bytes)."""
        out: dict[str, dict[str, Any]] = {}
        for r in self.registers:
            if r.array is None:
                continue
            a = out.setdefault(r.array, {"base": r.offset, "shape": [0] * len(r.index),
                                         "stride": 4, "group": r.group, "counter": r.counter})
            a["shape"] = [max(s, i + 1) for s, i in zip(a["shape"], r.index, strict=True)]
        return out

    # -- the driver's map ---------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """Plain data: what ``<prefix>_regs.json`` holds and :meth:`from_json` reads."""
        return {"format": "spinal-hw register map", "version": self.version,
                "magic": self.magic, "prefix": self.prefix, "top": self.top,
                "content_hash": self.content_hash, "addr_bits": self.addr_bits,
                "registers": [_register_json(r) for r in self.registers],
                "arrays": self.arrays(), "memories": list(self.memories)}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RegisterMap:
        """The map :meth:`to_json` wrote.

        Raises
        ------
        ValueError
            Not a spinal-hw register map, or one of another format version.
        """
        if not isinstance(data, dict) or data.get("format") != "spinal-hw register map":
            raise ValueError("not a spinal-hw register map (field 'format')")
        if data.get("version") != VERSION:
            raise ValueError(f"register map format version {data.get('version')!r}; this "
                             f"driver reads version {VERSION}")
        regs = tuple(Register(
            name=r["name"], offset=r["offset"], access=r["access"], group=r["group"],
            doc=r["doc"], value=r.get("value"), counter=r.get("counter"),
            index=tuple(r.get("index", ())),
            fields=tuple(Field(**f) for f in r.get("fields", ()))) for r in data["registers"])
        return cls(prefix=data["prefix"], top=data["top"], content_hash=data["content_hash"],
                   registers=regs, addr_bits=data["addr_bits"], magic=data["magic"],
                   version=data["version"], memories=tuple(data.get("memories", ())))

    # -- documentation --------------------------------------------------------------------
    def markdown(self) -> str:
        """A Markdown page: every register, its fields and its reset or constant value."""
        lines = [f"# Register map of `{self.top}`", "",
                 f"Generated by `spinal-hw generate --shell axi` from the one table of "
                 f"`spinal_hw/shell/regmap.py` (format version {self.version}); the C header "
                 f"`{self.prefix}_regs.h`, the driver's `{self.prefix}_regs.json` and the "
                 f"shell's decode come from the same table.", "",
                 f"AXI4-Lite, 32-bit data, {self.addr_bits}-bit byte address "
                 f"({(1 << self.addr_bits) // 1024} KiB window). Unmapped addresses read 0 "
                 f"with `SLVERR`; writes to read-only registers are refused with `SLVERR`. "
                 f"Content hash `{self.content_hash}`.", "",
                 "| offset | name | access | value | description |",
                 "| --- | --- | --- | --- | --- |"]
        for r in self.registers:
            value = "" if r.value is None else f"`0x{r.value:x}`" if r.group == "id" \
                else str(r.value)
            lines.append(f"| `0x{r.offset:03x}` | `{r.name}` | {r.access} | {value} | "
                         f"{r.doc} |")
        if self.memories:
            lines += ["", "## Run-time memory writes", "",
                      "The on-chip memories (" + ", ".join(f"{k} `{name}`" for k, name in
                                                           enumerate(self.memories))
                      + ", by `MEM_ADDR.SELECT`) load from `mem/*.hex` at start-up and can "
                      "be rewritten row by row: write the row, low bits first, to "
                      "`MEM_DATA_*`, its memory and row to `MEM_ADDR`, then 1 to "
                      "`MEM_CTRL.COMMIT` (`MEM_ADDR.ROW` steps, so the next row needs only "
                      "its data and a commit). A commit while `STATUS.BUSY` is refused, not "
                      "deferred: nothing is written, `SLVERR`, `MEM_REFUSED` + 1. Rows are "
                      "`mem/*.hex`'s lines; `SpinalDriver.load_weights` does it all and "
                      "checks `TOPOLOGY_*` first."]
        fielded = [r for r in self.registers if r.fields]
        for r in fielded:
            lines += ["", f"## `{r.name}` fields", "", "| bits | name | access | description |",
                      "| --- | --- | --- | --- |"]
            for f in r.fields:
                bits = str(f.lsb) if f.width == 1 else f"{f.lsb + f.width - 1}:{f.lsb}"
                lines.append(f"| {bits} | `{f.name}` | {f.access} | {f.doc} |")
        return "\n".join(lines) + "\n"

    def c_header(self) -> str:
        """A C header: offsets, field masks, constants and array accessors."""
        p = self.prefix.upper()
        guard = f"{p}_REGS_H"
        out = [f"/* Register map of {self.top} (format version {self.version}), generated by",
               " * spinal-hw generate --shell axi from spinal_hw/shell/regmap.py. Do not edit.",
               " */", f"#ifndef {guard}", f"#define {guard}", "",
               f"#define {p}_MAGIC 0x{self.magic:08x}u",
               f"#define {p}_REGMAP_VERSION {self.version}u",
               f'#define {p}_CONTENT_HASH "{self.content_hash}"',
               f"#define {p}_ADDR_BITS {self.addr_bits}u", ""]
        for r in self.registers:
            out.append(f"#define {p}_REG_{r.name} 0x{r.offset:03x}u /* {r.access}: "
                       f"{_c_comment(r.doc)} */")
            if r.value is not None and r.group == "param":
                out.append(f"#define {p}_{r.name} {r.value}u")
            for f in r.fields:
                mask = ((1 << f.width) - 1) << f.lsb
                out.append(f"#define {p}_{r.name}_{f.name} 0x{mask:08x}u /* {f.access}: "
                           f"{_c_comment(f.doc)} */")
        for k, name in enumerate(self.memories):
            out.append(f"#define {p}_MEM_SELECT_{name.upper()} {k}u")
        out.append("")
        for name, a in self.arrays().items():
            shape = a["shape"]
            idx = ", ".join("ijk"[: len(shape)])
            if len(shape) == 1:
                linear = "(i)"
            else:
                linear = f"((i) * {shape[1]}u + (j))"
            out.append(f"#define {p}_REG_{name}({idx}) (0x{a['base']:03x}u + 4u * {linear})")
            for d, n in enumerate(shape):
                out.append(f"#define {p}_{name}_DIM{d} {n}u")
        out += ["", f"#endif /* {guard} */", ""]
        return "\n".join(out)


def _c_comment(text: str) -> str:
    return text.replace("*/", "* /").replace("`", "")


def _register_json(r: Register) -> dict[str, Any]:
    d = asdict(r)
    d["index"] = list(r.index)
    return {k: v for k, v in d.items() if v not in (None, [], ())}


def content_hash(parameters: dict[str, Any], layers: list[dict[str, Any]],
                 images: dict[str, str]) -> str:
    """SHA-256 (hex) of what the design computes: its parameters and layers (as the
    design's JSON gives them) and its memory images (file name -> hex text).

    The generator's code is not part of it: two designs that compute the same with the
    same memories share a hash. A driver recomputes it from the JSON and ``mem/*.hex`` of a
    generated directory (:func:`spinal_hw.shell.driver.directory_hash`).
    """
    h = hashlib.sha256()
    h.update(json.dumps({"parameters": parameters, "layers": layers}, sort_keys=True,
                        separators=(",", ":")).encode())
    for name in sorted(images):
        h.update(b"\0" + name.encode() + b"\0" + images[name].encode())
    return h.hexdigest()


class _Allocator:
    def __init__(self) -> None:
        self.offset = 0
        self.regs: list[Register] = []

    def at(self, offset: int) -> None:
        if offset < self.offset:
            raise ValueError(f"register map: offset 0x{offset:x} already used")
        self.offset = offset

    def group(self) -> None:
        self.offset = -(-self.offset // 16) * 16

    def add(self, name: str, access: str, group: str, doc: str, **kw: Any) -> None:
        self.regs.append(Register(name, self.offset, access, group, doc, **kw))
        self.offset += 4


def register_map(hw: HardwareParams, digest: str, prefix: str = "spinal",
                 top: str | None = None, *, axi_max_burst: int = AXI4_MAX_BURST,
                 axi_outstanding: int | None = None) -> RegisterMap:
    """The register map of ``hw``'s shell (the one table).

    Parameters
    ----------
    hw : HardwareParams
    digest : str
        The design's :func:`content_hash` (hex).
    prefix : str
        The design's name prefix.
    top : str, optional
        The shell's module name (default ``<prefix>_axi``).
    axi_max_burst, axi_outstanding : int, optional
        With external weights, the AXI4 read master's longest burst and bursts in flight
        (:func:`spinal_hw.shell.axi_master.master_params`); the shell builds its master from
        the map's ``AXI_*`` registers, so the two cannot disagree.

    Raises
    ------
    InputError
        With external weights, a bus width or burst parameter the read master cannot take.
    """
    num, arr = hw.num, hw.array
    master = master_params(hw, axi_max_burst, axi_outstanding) if hw.external_weights \
        else None
    T = hw.rows
    a = _Allocator()
    # -- identification: fixed offsets in every format version --------------------------
    a.add("MAGIC", "ro", "id", 'ASCII "SPNL": a spinal-hw shell', value=MAGIC)
    a.add("VERSION", "ro", "id", "format version of this register map", value=VERSION)
    for k in range(HASH_WORDS):
        a.add(f"HASH_{k}", "ro", "id",
              f"content hash: hex digits {8 * k}..{8 * k + 7} of the design's SHA-256",
              value=int(digest[8 * k:8 * k + 8], 16))
    # -- control and status ---------------------------------------------------------------
    a.at(0x020)
    a.add("CTRL", "rw", "control", "control",
          fields=(Field("IRQ_ENABLE", 0, 1, "rw", "drive `irq` while `STATUS.DONE` is set"),
                  Field("SOFT_RESET", 1, 1, "w1p",
                        "reset the core and both streams' word counters: the inference in "
                        "flight is dropped, the rest of a token packet cut by it is swallowed "
                        "up to its TLAST, an action packet cut by it is finished with a word "
                        "0 with TLAST and `STATUS.ACTIONS_CUT` (the host drops it); the "
                        "registers keep their values"),))
    status_fields = (
        Field("BUSY", 0, 1, "ro", "an inference is loading, computing or streaming its "
              "actions"),
        Field("DONE", 1, 1, "w1c", "an inference completed (its last action word left); "
              "`irq` follows it when enabled"),
        Field("ERR_EARLY_TLAST", 2, 1, "w1c", "a token packet ended before `TOKEN_WORDS` "
              "words; it was dropped"),
        Field("ERR_LATE_TLAST", 3, 1, "w1c", "a token packet had no TLAST on word "
              "`TOKEN_WORDS`; it was dropped up to its TLAST"),
        Field("ACTIONS_CUT", 4, 1, "w1c", "a soft reset finished an action packet early (the "
              "word on offer, then a word 0 with TLAST); the host drops that packet"))
    if hw.external_weights:
        status_fields += (Field("ERR_AXI_READ", 5, 1, "w1c", "a weight beat came back with "
                                "RRESP SLVERR or DECERR (counted in `AXI_READ_ERRORS`)"),)
    a.add("STATUS", "rw", "control", "status; write 1 to a sticky bit to clear it",
          fields=status_fields)
    a.add("INFERENCES", "ro", "control", "inferences completed since reset (wraps)")
    a.add("EARLY_TLAST_COUNT", "ro", "control",
          "token packets dropped for a TLAST before their last word, since reset")
    a.add("LATE_TLAST_COUNT", "ro", "control",
          "token packets dropped for no TLAST on their last word, since reset")
    if hw.external_weights:
        a.add("WEIGHT_BASE_LO", "rw", "weights",
              "byte address of `mem/weights_ext.hex`'s beat 0 in the external memory, bits "
              "31:0 (the AXI4 read master adds it to every weight address; bits below "
              "`AXI_DATA_BITS / 8` are ignored)")
        a.add("WEIGHT_BASE_HI", "rw", "weights", "the same, bits 63:32")
        a.add("AXI_READ_ERRORS", "ro", "weights",
              "weight beats the AXI4 read master received with RRESP SLVERR or DECERR, "
              "since reset (their data was used: the inference is wrong, not hung)")
    # -- parameters: what a driver must never hard-code -----------------------------------
    a.at(0x040)
    first, last = hw.layers[0], hw.layers[-1]
    token_bytes, action_bytes = stream_bytes(hw)
    params = [
        ("ROWS", T, "PE rows = time steps T of the window"),
        ("COLUMNS", arr.columns, "neuron columns of the array"),
        ("INPUT_BITS", num.input_bits, "bits of a signed token word"),
        ("WEIGHT_BITS", num.weight_bits, "bits of a signed weight"),
        ("MEMBRANE_BITS", num.membrane_bits, "bits of a signed action word"),
        ("TOKEN_WORDS", T * first.n_in, "token words per inference (T x d_in, token-major)"),
        ("ACTION_WORDS", T * last.n_out, "action words per inference (T x d_out, step-major)"),
        ("TOKEN_BYTES", token_bytes, "bytes of `s_axis_tdata` (a token word, sign ignored "
                                     "above INPUT_BITS)"),
        ("ACTION_BYTES", action_bytes, "bytes of `m_axis_tdata` (an action word, "
                                       "sign-extended)"),
        ("DATAFLOW", DATAFLOW_CODES[arr.dataflow], "0 broadcast, 1 row parallel"),
        ("WEIGHT_PLACEMENT", PLACEMENT_CODES[hw.weight_store], "0 on chip, 1 external"),
        ("CLOCK_KHZ", round(arr.clock_mhz * 1000), "the clock the design is built for (kHz)"),
        ("LAYERS", len(hw.layers), "layers of the network"),
        ("SPIKING_LAYERS", len(hw.spike_layers), "LIF layers (rows of `SPIKE_COUNTS`)"),
        ("NEURON_SHARE", arr.neuron_share, "columns per neuron unit"),
    ]
    if hw.bit_serial:
        params.append(("PE", PE_CODES[arr.pe], "1 bit-serial PEs (absent: 0, multiplying)"))
    if master is not None:
        params += [
            ("AXI_DATA_BITS", master.data_bits, "bits of `m_axi_rdata` (a weight beat)"),
            ("AXI_ROW_BYTES", master.row_bytes, "byte stride of the weight rows in external "
                                                "memory (beats per row x AXI_DATA_BITS / 8)"),
            ("AXI_MAX_BURST", master.max_burst, "longest AXI4 burst the read master issues "
                                                "(beats; also cut at 4 KiB boundaries)"),
            ("AXI_OUTSTANDING", master.outstanding, "AXI4 read bursts in flight at most"),
        ]
    for name, value, doc in params:
        a.add(name, "ro", "param", doc, value=int(value))
    a.group()
    for layer in hw.layers:
        a.add(f"LAYER_IN_{layer.index}", "ro", "param",
              f"inputs of layer {layer.index} ({layer.q.name})", value=layer.n_in,
              index=(layer.index,))
    a.group()
    for layer in hw.layers:
        a.add(f"LAYER_OUT_{layer.index}", "ro", "param",
              f"neurons of layer {layer.index} ({layer.q.name}, {layer.q.kind})",
              value=layer.n_out, index=(layer.index,))
    # -- counters of the last inference: every counter port of the core -------------------
    a.group()
    a.at(max(a.offset, 0x100))
    n_layers, n_spiking = len(hw.layers), len(hw.spike_layers)
    for c in COUNTER_TABLE:
        a.group()
        upper = c.name.upper()
        if not c.shape:
            a.add(upper, "ro", "counter", f"`{c.name}` of the last inference", counter=c.name)
        elif c.shape == "layers":
            for k in range(n_layers):
                a.add(f"{upper}_{k}", "ro", "counter",
                      f"`{c.name}` of layer {k} in the last inference", counter=c.name,
                      index=(k,))
        elif c.shape == "spiking layers x T":
            for s in range(n_spiking):
                for t in range(T):
                    a.add(f"{upper}_{s}_{t}", "ro", "counter",
                          f"spikes of LIF layer {s} at step {t} in the last inference",
                          counter=c.name, index=(s, t))
        else:
            raise ValueError(f"register map: counter {c.name!r} has shape {c.shape!r}, "
                             f"which the map cannot lay out")
    memories = _memory_window(a, hw)
    addr_bits = max(MIN_ADDR_BITS, ceil_log2(a.offset))
    return RegisterMap(prefix=prefix, top=top or f"{prefix}_axi", content_hash=digest,
                       registers=tuple(a.regs), addr_bits=addr_bits, memories=memories)


#: Bits of ``MEM_ADDR``: the row (low) and the memory's select code (high).
MEM_ROW_BITS, MEM_SELECT_LSB, MEM_SELECT_BITS = 24, 28, 4


def _memory_window(a: _Allocator, hw: HardwareParams) -> tuple[str, ...]:
    """The run-time write window of the on-chip memories (weights, constants, gains; the
    select order of :func:`spinal_hw.memimage.memories`): a staged row, its address and a
    commit; the names of the memories in select order. None with external weights (their
    weights are the AXI4 master's; the window is for on-chip designs)."""
    if hw.external_weights:
        return ()
    mems = memimage.memories(hw, rows=False)
    words = -(-max(mem.width for mem in mems) // 32)
    if len(mems) > 1 << MEM_SELECT_BITS or max(m.depth for m in mems) > 1 << MEM_ROW_BITS:
        raise ValueError("register map: the memories do not fit MEM_ADDR's fields")
    a.group()
    a.add("MEM_ADDR", "rw", "memory", "the row the next commit writes, and its memory",
          fields=(Field("ROW", 0, MEM_ROW_BITS, "rw", "row; +1 after each committed row"),
                  Field("SELECT", MEM_SELECT_LSB, MEM_SELECT_BITS, "rw",
                        "memory: " + ", ".join(f"{k} `{m.name}` (`{m.file}`)"
                                               for k, m in enumerate(mems)))))
    a.add("MEM_CTRL", "rw", "memory", "commit the staged row",
          fields=(Field("COMMIT", 0, 1, "w1p",
                        "write `MEM_DATA_*` (low bits first) to row `MEM_ADDR.ROW` of memory "
                        "`MEM_ADDR.SELECT`, then step `ROW`. Refused while `STATUS.BUSY` (an "
                        "inference is loading, computing or streaming: it always runs on one "
                        "set of numbers) or for a row or select outside the memories: nothing "
                        "is written, `ROW` stays, the write answers `SLVERR` and "
                        "`MEM_REFUSED` counts it"),))
    a.add("MEM_COMMITS", "ro", "memory", "rows committed since reset")
    a.add("MEM_REFUSED", "ro", "memory", "commits refused since reset (busy, or out of range)")
    a.add("MEM_WORDS", "ro", "param", "32-bit words of the staged row (`MEM_DATA_*`)",
          value=words)
    a.add("MEM_COUNT", "ro", "param", "memories behind the window (`MEM_ADDR.SELECT` codes)",
          value=len(mems))
    topology = topology_hash(hw)
    for k in range(TOPOLOGY_WORDS):
        a.add(f"TOPOLOGY_{k}", "ro", "param",
              f"topology hash, hex digits {8 * k}..{8 * k + 7}: what the Verilog depends "
              f"on but the memories' contents (`spinal_hw/shell/weights.py`)",
              value=int(topology[8 * k:8 * k + 8], 16))
    a.group()
    for k in range(words):
        a.add(f"MEM_DATA_{k}", "rw", "memory",
              f"staged row, bits {32 * k + 31}..{32 * k} (the bits past the memory's width "
              f"are ignored)", index=(k,))
    a.group()
    for k, m in enumerate(mems):
        a.add(f"MEM_DEPTH_{k}", "ro", "param", f"rows of `{m.name}` (`{m.file}`)",
              value=m.depth, index=(k,))
    a.group()
    for k, m in enumerate(mems):
        a.add(f"MEM_WIDTH_{k}", "ro", "param", f"bits of a row of `{m.name}`", value=m.width,
              index=(k,))
    return tuple(m.name for m in mems)


def stream_bytes(hw: HardwareParams) -> tuple[int, int]:
    """Bytes of the token stream's and the action stream's TDATA (words padded up)."""
    return -(-hw.num.input_bits // 8), -(-hw.num.membrane_bits // 8)
