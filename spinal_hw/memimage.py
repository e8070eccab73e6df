"""Memory images of one design: the artifact's weights, per-neuron constants and gain tables
packed into the rows (and external-port beats) the accelerator reads.

Pure Python (no Amaranth): the top (:mod:`spinal_hw.core`) initialises its memories from
these, the generator writes them as ``mem/*.hex``, and the simulator harnesses serve the
external weight port from :func:`weight_beats`. The layout is the memory map of
``spinal_accel.json`` (:func:`spinal_hw.generate.describe`):

- weights: row ``weight_base + tile * n_in + j`` holds, in lane ``c``, the weight from input
  ``j`` to neuron ``tile * columns + c`` (lanes past the layer's last neuron are zero);
- constants the neuron units read (:data:`UNIT_FIELDS`): row ``(const_base + tile) * share
  + k`` holds, in lane ``u``, neuron ``tile * columns + u * share + k``'s value of one field
  (:func:`const_fields`; ``share`` is ``array.neuron_share``, lane ``u`` the unit's), so each
  unit reads its column's constant from its own lane at the column's row and no unit selects
  among its columns' constants; ``out_bias``, which the write-back reads for every column at
  once: row ``const_base + tile``, lane ``c`` neuron ``tile * columns + c``;
- gains: ``gain_base + spike count`` of each LayerNorm layer on binary spikes.

:func:`memories` lists the on-chip memories in one order (weights, the constants, gains):
the core's optional write ports (``SpinalAccelerator(hw, writable=True)``), the ``mem/*.hex``
files the AXI shell loads with ``$readmemh`` and the shell's run-time write window
(``MEM_ADDR.SELECT``) all follow it, so an image, a file and a select code cannot disagree.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .params import HardwareParams

__all__ = ["UNIT_FIELDS", "MemoryImage", "const_depth", "const_fields", "const_lanes",
           "const_layout", "const_rows", "gain_rows", "hex_text", "memories", "pack",
           "parse_hex", "unpack", "weight_beats", "weight_rows"]

#: The constants the neuron units read, one row per column a unit serves (the others, the
#: write-back's, one row per tile).
UNIT_FIELDS = ("bias", "beta", "threshold", "rowsum")


def pack(values: Iterable[int], bits: int) -> int:
    """Little-endian concatenation of two's-complement ``bits``-wide words (lane 0 in the
    low bits)."""
    mask = (1 << bits) - 1
    word = 0
    for k, v in enumerate(values):
        word |= (int(v) & mask) << (k * bits)
    return word


def unpack(word: int, bits: int, count: int, *, signed: bool = True) -> list[int]:
    """The ``count`` lanes of ``word`` (the inverse of :func:`pack`), as signed
    two's-complement values unless ``signed`` is false."""
    mask, top = (1 << bits) - 1, 1 << (bits - 1)
    lanes = [(word >> (k * bits)) & mask for k in range(count)]
    return [v - (1 << bits) if signed and v & top else v for v in lanes]


def weight_rows(hw: HardwareParams) -> list[int]:
    """The on-chip weight memory: one row of ``columns`` weights per layer, tile and input."""
    c_n, wb = hw.array.columns, hw.num.weight_bits
    rows = []
    for layer in hw.layers:
        w = layer.q.weight
        for tile in range(layer.tiles):
            lo = tile * c_n
            block = w[lo:lo + c_n]
            for j in range(layer.n_in):
                rows.append(pack(list(block[:, j]) + [0] * (c_n - len(block)), wb))
    return rows


def weight_beats(hw: HardwareParams) -> list[int]:
    """The external memory image: each weight row as ``beats_per_row`` bus words, low bits
    first (row ``r`` beat ``k`` at ``r * beats_per_row + k``)."""
    bus = hw.array.external_bus_bits
    mask = (1 << bus) - 1
    return [(row >> (k * bus)) & mask for row in weight_rows(hw)
            for k in range(hw.beats_per_row)]


def const_fields(hw: HardwareParams) -> dict[str, int]:
    """Per-neuron constant memories and the width of one lane of each."""
    num = hw.num
    return {"bias": num.membrane_bits, "beta": num.beta_frac_bits + 1,
            "threshold": num.membrane_bits, "rowsum": hw.acc_bits,
            "out_bias": num.membrane_bits}


def const_lanes(hw: HardwareParams, field: str) -> int:
    """Lanes of a row of ``field``'s constant memory: one per neuron unit for
    :data:`UNIT_FIELDS`, one per column for the others."""
    return hw.neuron_units if field in UNIT_FIELDS else hw.array.columns


def const_depth(hw: HardwareParams, field: str) -> int:
    """Rows of ``field``'s constant memory: ``array.neuron_share`` per layer and tile for
    :data:`UNIT_FIELDS`, one per layer and tile for the others."""
    share = hw.array.neuron_share if field in UNIT_FIELDS else 1
    return hw.const_rows * share


def const_layout(hw: HardwareParams, field: str) -> np.ndarray:
    """``field``'s constants laid out as its memory holds them: ``(const_depth, const_lanes)``
    int64 values, entry ``[r, u]`` lane ``u`` of row ``r`` (zeros past a layer's last neuron
    and in a layer without the field)."""
    c_n = hw.array.columns
    share = hw.array.neuron_share if field in UNIT_FIELDS else 1
    blocks = []
    for layer in hw.layers:
        words = np.zeros(layer.tiles * c_n, dtype=np.int64)
        values = np.asarray(getattr(layer.q, field), dtype=np.int64)
        words[:values.size] = values
        # Column u * share + k of a tile: lane u of the tile's row k.
        blocks.append(words.reshape(layer.tiles, c_n // share, share).transpose(0, 2, 1)
                      .reshape(layer.tiles * share, c_n // share))
    return np.concatenate(blocks)


def const_rows(hw: HardwareParams, field: str, bits: int) -> list[int]:
    """The constant memory of ``field`` (a key of :func:`const_fields`, ``bits`` its lane
    width), packed: :func:`const_layout`'s rows."""
    return [pack(row.tolist(), bits) for row in const_layout(hw, field)]


def gain_rows(hw: HardwareParams) -> list[int]:
    """The gain table memory: every layer's table, in layer order; one zero row when no
    layer has one (a memory needs a row)."""
    rows = [int(g) for layer in hw.layers for g in layer.q.gain_table]
    return rows or [0]


@dataclass(frozen=True)
class MemoryImage:
    """One on-chip memory of the core and its image.

    Attributes
    ----------
    name : str
        The memory's name in the core and in the generated Verilog (``weights``,
        ``c_bias``, ..., ``gains``).
    file : str
        Its image beside the Verilog, relative to the design directory (``mem/<name>.hex``).
    width, depth : int
        Bits of a row and rows.
    rows : tuple of int
        The image, one unsigned ``width``-bit integer per row.
    """

    name: str
    file: str
    width: int
    depth: int
    rows: tuple[int, ...]


def memories(hw: HardwareParams, *, rows: bool = True) -> list[MemoryImage]:
    """The core's on-chip memories that hold the artifact's numbers, in select order:
    ``weights`` (absent with external weights), the :func:`const_fields` constants, then
    ``gains``. With ``rows=False`` only their shapes (``rows`` empty; packing a large
    network's weights takes a while)."""
    out = []
    if not hw.external_weights:
        image = tuple(weight_rows(hw)) if rows else ()
        out.append(MemoryImage("weights", "mem/weights.hex", hw.array.columns * hw.num.weight_bits,
                               hw.weight_rows, image))
    for name, bits in const_fields(hw).items():
        image = tuple(const_rows(hw, name, bits)) if rows else ()
        out.append(MemoryImage(f"c_{name}", f"mem/c_{name}.hex",
                               const_lanes(hw, name) * bits, const_depth(hw, name), image))
    gains = tuple(gain_rows(hw))
    out.append(MemoryImage("gains", "mem/gains.hex", hw.num.gain_bits, len(gains),
                           gains if rows else ()))
    return out


def hex_text(rows: Iterable[int], width: int) -> str:
    """``$readmemh`` text: one row per line, ``ceil(width / 4)`` hex digits, no address."""
    digits = (width + 3) // 4
    return "".join(f"{r:0{digits}x}\n" for r in rows)


def parse_hex(text: str, width: int, what: str) -> list[int]:
    """The rows of a :func:`hex_text` image (the subset of ``$readmemh`` syntax the generator
    writes: one hex row per line, blank lines ignored).

    Raises
    ------
    ValueError
        Naming ``what`` and the line: a token that is not hex or wider than ``width`` bits.
    """
    rows = []
    for k, line in enumerate(text.splitlines(), 1):
        token = line.strip()
        if not token:
            continue
        try:
            value = int(token, 16)
        except ValueError:
            raise ValueError(f"{what}: line {k} is not a hex row: {token[:40]!r}") from None
        if value >> width:
            raise ValueError(f"{what}: line {k} is wider than the memory's {width} bits")
        rows.append(value)
    return rows
