"""Analytic resource model: LUT, FF, carry, BRAM, DSP per block, without synthesis.

Each block's resources are a linear function of a few structural quantities of the design
(:func:`features`): per PE and per accumulator bit for the PE array, per neuron unit, per
accumulator bit and per product bit and choice of its rounding shift for the neuron units, a
fixed part and one per row for the spike detector, per gain-unit bit, and for the control
block a fixed part, one per PE position (the spike registers and the accumulators' selects),
one per register bit (the output layer's membranes and the action registers) and one per bit
of the constant ROMs Yosys maps to logic on the family (:func:`rom_logic_bits`, a quantity
per family); the memories' block RAMs at their geometry (:func:`block_rams`: which memories
Yosys builds of block RAM on the family, and how many blocks each takes at its best aspect
ratio, :data:`MEMORY_LIBRARY`), a quantity per family too. The row-parallel dataflow
(per-row lists, weight lanes and weight-ROM read ports) and the external weight port (row
register, beat assembly, tag FIFO) add quantities of their own, zero elsewhere, and so do
bit-serial PEs (``array.pe: bit_serial``: adders in place of the multiplying PEs, the feed's
plane shifters and the plane counters in the control), fitted after the others, on what the
multiplying designs' fit leaves of the bit-serial designs (:data:`SERIAL_QUANTITIES`), so
that they move no multiplying design's model.
The coefficients are fitted per family and block (least squares, non-negative) on full
Yosys syntheses of a spread of small designs (``bench/estimate.py --calibrate`` writes
``spinal_hw/configs/resources/calibration.json``, with the points, the measured counts and the tool
version, and the digest of the generator's sources it was fitted on: ``predict`` says
whether the generator changed since, and refuses a calibration of other quantities).
``tests/test_resources.py`` holds the model within +-10 % of synthesis on every
calibration design, ``tests/test_estimate.py`` on a live synthesis of a design that is not
one (the compact config); ``bench/estimate.py --holdout`` measures how it interpolates.

The AXI shell (``spinal-hw estimate --shell axi``) is the core's model plus a ``shell`` block
(:func:`shell_features`): what the shell design adds over the bare core, its own modules
(registers and their read multiplexer, the streams' checks, the memory window or the AXI4
read master) and the difference of its writable core (the constant ROMs the bare core
builds of logic are RAM there), fitted on the shell syntheses minus the bare ones of
``bench/estimate.py``'s ``SHELL_POINTS`` (``--calibrate-shell``; the calibration file's
``shell`` section, with its own digest of the generator and shell sources, so that the
core's calibration and its digest stay as they were).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CalibrationError
from .feed import ExternalFeed
from .generate import SHELLS, generator_digest
from .params import HardwareParams
from .paths import CALIBRATION_FILE
from .writeback import membrane_columns, old_buffers

__all__ = [
    "CALIBRATION_FILE",
    "FAMILY_QUANTITY",
    "FITTED",
    "MEMORY_LIBRARY",
    "REPORTED",
    "ROW_PARALLEL_TOLERANCE",
    "SERIAL_QUANTITIES",
    "MemoryShape",
    "block_rams",
    "caveats",
    "const_rom_bits",
    "design_resources",
    "evaluate",
    "features",
    "fit",
    "fit_shell",
    "generator_digest",
    "load_calibration",
    "memory_mapping",
    "memory_shapes",
    "predict",
    "rom_bit_functions",
    "rom_logic_bits",
    "rom_logic_luts",
    "shell_digest",
    "shell_features",
    "shift_choices",
]


#: Resources the model predicts (``mux`` and ``lutram`` are reported by synthesis only).
FITTED = ("lut", "ff", "carry", "dsp", "bram")


#: Separates a family-specific quantity's name and family (``rom_bit@ecp5``): only that
#: family's fits take it. One named after a resource (``bram@ecp5``) is the only quantity of
#: that resource's fit on that family; every other fit leaves it out (its coefficient 0).
FAMILY_QUANTITY = "@"


def features(hw: HardwareParams) -> dict[str, dict[str, float]]:
    """Structural quantities of ``hw`` that each block's resources scale with.

    The row-parallel dataflow and the external weight port add quantities that are zero in the
    broadcast, on-chip design: per-row lists and their length registers, the per-row weight-lane
    selection, and one more read port of the weight ROM and of the spike buffers per row (a read
    port beyond a block RAM's two is a copy of the memory); the external port replaces the
    weight ROM by a row register, its beat assembly and the tag FIFO. Neuron units shared by
    ``array.neuron_share`` columns count once per unit; the top selects each unit's column's
    accumulator and steers the results back, per shared column and bit (a unit's constants are a
    lane of their own, read at its column's row). Bit-serial PEs (``array.pe: bit_serial``) are
    quantities of their own (``add_pe``, ``add_pe_acc_bit``: adders and accumulators, no
    multiplier), and so are their planes' logic in the control (``plane_base``, the plane
    counters; ``plane_pe``, per PE position, the shifted weight and row enable it takes;
    ``plane_row_bit``, each row's select of its operand's bit; ``plane_shift_bit``, the feed's
    shifted weights, ``array_weight_bits`` per column, and per row and column more in a
    row-parallel feed of residual counts; ``plane_lane_bit``, the row-parallel rows' select of
    the shared or their own weight row at that width); a multiplying design has them 0, and a
    bit-serial one its multiplying PEs' ``pe`` and ``pe_acc_bit``.

    Quantities of one family are named ``name@family`` (:data:`FAMILY_QUANTITY`): the constant
    ROMs built of logic there (``rom_bit@ecp5``, their read bits, and ``rom_lut@ecp5``, their
    LUTs: a ROM that is block RAM on one family may be logic on another). The memories' block
    RAMs are counted at their geometry, per family (``bram@xilinx7``, ``bram@ecp5``,
    ``bram@ice40``: :func:`block_rams`), the quantity of that family's BRAM fit alone
    (:data:`FAMILY_QUANTITY`); their bits (``weight_bit``, ``buffer_bit`` and the row-parallel
    ports') are kept as quantities for the extrapolation caveats, the memories' LUT and FF
    counts being zero.
    """
    T, C = hw.rows, hw.array.columns
    num = hw.num
    shapes = memory_shapes(hw)
    pes = T * C
    units = hw.neuron_units
    choices = len(shift_choices(hw))
    # Output slots the action stream's index can address (the others are never read, and
    # synthesis removes them): the tiles' slots up to the index's power of two.
    d_out = hw.layers[-1].n_out
    out_slots = min(hw.layers[-1].tiles * C, 1 << d_out.bit_length())
    y_depth = max(layer.n_out for layer in hw.spike_layers)
    row_par = 1.0 if hw.array.dataflow == "row_parallel" else 0.0
    ext = 1.0 if hw.external_weights else 0.0
    lists = T if row_par else 1
    ybuf_bits = 2 * y_depth * T * hw.count_bits
    buffer_bits = (hw.layers[0].n_in * T * num.input_bits + ybuf_bits
                   + 2 * lists * y_depth * hw.index_bits)
    weight_bits = 0.0 if ext else hw.weight_bits_total
    has_gain = 1.0 if hw.counts_norm_layers else 0.0
    # The tag FIFO of the external port holds one input index per request in flight.
    tag_depth = ExternalFeed.tag_depth(hw.array.external_latency, hw.beats_per_row)
    # Bit-serial PEs only add (an accumulator and its adder each, no multiplier); the feed
    # shifts and negates each column's weight by the plane, once per column for the weight
    # row every PE row takes (broadcast, external, and the row-parallel input layer), and
    # the row-parallel feed also shifts each row's own weight row where residual counts take
    # several planes (spikes take one: no shift).
    serial = 1.0 if hw.bit_serial else 0.0
    mult_pes, add_pes = pes * (1.0 - serial), pes * serial
    shifters = serial * C * (1 + (T if row_par and hw.has_counts_layers else 0))
    return {
        "pe_array": {"pe": mult_pes, "pe_acc_bit": mult_pes * hw.acc_bits,
                     "add_pe": add_pes, "add_pe_acc_bit": add_pes * hw.acc_bits},
        # The product's rounding shift, one of the layers' shifts: a select of p_bits among
        # as many choices (spinal_hw.neuron.rshift_round), one two-way select fewer.
        "neuron_units": {"unit": units, "unit_acc_bit": units * hw.acc_bits,
                         "unit_shift_bit": units * hw.p_bits * (choices - 1)},
        "spike_detector": {"base": 1.0, "row": T, "row_list_bit": row_par * T * hw.index_bits},
        "gain_unit": {"base": has_gain,
                      "bit": has_gain * (hw.gain_root_bits + hw.gain_num_bits)},
        # A column count that is not a power of two: measured, about 160 LUTs more control
        # on 7-series in the calibration's 3- and 6-column designs than the other quantities
        # give (the compact config's 3-column check in tests/test_estimate.py).
        "control": {"base": 1.0, "pe": pes, "npot_columns": float(C & (C - 1) != 0),
                    # The write-back's membranes (the output layer's columns) and the
                    # action registers, T per column or slot.
                    "register_bit": T * (membrane_columns(hw) + out_slots) * num.membrane_bits,
                    # The constant and gain ROMs that Yosys builds of logic on each family
                    # (the others are block RAM, counted with the memories): their distinct
                    # functions of the address (a read register each) and LUTs.
                    **{f"rom_bit{FAMILY_QUANTITY}{family}": rom_logic_bits(shapes, family)
                       for family in MEMORY_LIBRARY},
                    **{f"rom_lut{FAMILY_QUANTITY}{family}": rom_logic_luts(shapes, family)
                       for family in MEMORY_LIBRARY},
                    "row_list_bit": row_par * T * hw.index_bits,
                    "row_weight_bit": row_par * (T - 1) * hw.row_bits,
                    # A ROM with several read ports may be built of logic, one copy per
                    # port: on some families at any port count, on others (iCE40) beyond
                    # the two ports of a block RAM.
                    "row_rom_bit": row_par * T * weight_bits,
                    "row_rom_wide_bit": row_par * (T > 2) * T * weight_bits,
                    # Residual counts: the write-back adds the old word, lane by lane.
                    "residual_add_bit": (T * hw.count_bits) if hw.net.residual else 0.0,
                    # Shared units: a (share:1) select of the accumulator per unit and the
                    # results' steering per column (each unit's constants are a lane of
                    # their own, memimage.UNIT_FIELDS: no select).
                    "share_mux_bit": (C - units) * (hw.acc_bits + num.membrane_bits),
                    # ... and the registers each unit's bias, beta and threshold are held in
                    # after their memories (spinal_hw.core).
                    "share_held_bit": float(hw.array.neuron_share > 1) * units
                    * (2 * num.membrane_bits + num.beta_frac_bits + 1),
                    "external_base": ext,
                    "external_row_bit": ext * (hw.row_bits + hw.array.external_bus_bits
                                               * (hw.beats_per_row - 1)),
                    "external_tag_bit": ext * tag_depth * hw.index_bits,
                    # Bit-serial: the sequencer's plane counter and the planes' delay line
                    # (the external feed's plane counter and held operand address), and the
                    # feed's plane shifters, array_weight_bits wide each.
                    "plane_base": serial,
                    # Per PE position: the shifted weight each PE takes and its row's enable.
                    "plane_pe": add_pes,
                    # Each row's enable: its operand's bit at the plane (a select per row).
                    "plane_row_bit": serial * T * num.input_bits,
                    "plane_shift_bit": shifters * hw.array_weight_bits,
                    # The row-parallel rows' select between the shared and their own weight
                    # row, at the shifted width, per row and column.
                    "plane_lane_bit": serial * row_par * T * C * hw.array_weight_bits},
        "memories": {"weight_bit": weight_bits,
                     "weight_port_bit": weight_bits * (lists - 1),
                     "buffer_bit": buffer_bits,
                     "buffer_port_bit": ybuf_bits * (lists - 1),
                     # The block RAMs of the memories at their geometry, per family: the
                     # only quantity of that family's BRAM fit (FAMILY_QUANTITY).
                     **{f"bram{FAMILY_QUANTITY}{family}": _blocks(shapes, family)
                        for family in MEMORY_LIBRARY}},
    }


def const_rom_bits(hw: HardwareParams) -> int:
    """Bits of the constant ROMs (every lane at its full width) and of the gain ROM."""
    num = hw.num
    lane = 2 * num.membrane_bits + num.beta_frac_bits + 1 + hw.acc_bits + num.membrane_bits
    gain_rows = sum(layer.q.gain_table.size for layer in hw.layers)
    return hw.const_rows * hw.array.columns * lane + gain_rows * num.gain_bits


def shift_choices(hw: HardwareParams) -> tuple[int, ...]:
    """The product shifts a neuron unit selects among: the layers' distinct ``prod_shift``
    (the ``shifts`` of :class:`spinal_hw.neuron.NeuronUnit`)."""
    return tuple(sorted({layer.q.prod_shift for layer in hw.layers}))


def rom_logic_bits(shapes: list[MemoryShape], family: str) -> float:
    """The distinct functions of the address (:class:`MemoryShape`'s ``functions``) of the
    constant and gain ROMs among ``shapes`` (:func:`memory_shapes`) that
    :func:`memory_mapping` builds of logic on ``family``: their read registers."""
    return float(sum(_functions(m) for m in _logic_roms(shapes, family)))


def rom_logic_luts(shapes: list[MemoryShape], family: str) -> float:
    """The LUTs of those ROMs: per function, one per ``1 / rom_logic`` rows
    (:data:`MEMORY_LIBRARY`, Yosys' own cost: the rows one LUT's inputs address, 64 on
    7-series, 16 on ECP5 and iCE40)."""
    rows = 1 / MEMORY_LIBRARY[family]["rom_logic"]
    return float(sum(_functions(m) * _ceil(m.depth, round(rows))
                     for m in _logic_roms(shapes, family)))


def _functions(m: MemoryShape) -> int:
    return m.width if m.functions is None else m.functions


def _logic_roms(shapes: list[MemoryShape], family: str) -> list[MemoryShape]:
    return [m for m in shapes if m.write_groups == 0 and m.name != "weights"
            and memory_mapping(m, family)[0] == "logic"]


# -- block RAM geometry -----------------------------------------------------------------------
#: What Yosys' ``memory_libmap`` weighs when it builds a memory on each family: the libraries
#: ``synth_xilinx -family xc7`` (``lutrams_xc5v.txt``, ``brams_xc4v.txt`` with 36 Kb blocks
#: and cascades), ``synth_ecp5`` (``lutrams_trellis.txt``, ``brams_16kd.txt``) and
#: ``synth_ice40`` (``brams.txt``) pass it, as of the pinned Yosys. Per family: the cost of a
#: bit built of logic (``rom_logic``: xc7 passes ``-logic-cost-rom 1/64``; ``ram_logic``),
#: then the LUT RAMs (``lutram``) and block RAMs (``block``) in the order Yosys lists them (a
#: tie keeps the first, and logic before any RAM). A block RAM: ``name``; ``units``, what one
#: counts in the family's ``bram_unit`` (:data:`spinal_hw.estimate.FAMILIES`: a RAMB18E1 0.5);
#: ``cost``, Yosys' cost of one; ``abits``, its address bits at its narrowest width;
#: ``widths``, its data widths, narrowest first (width ``k`` of the list is ``2 ** (abits -
#: k)`` rows deep); ``write_widths``, the widths its write port takes where it does not take
#: them all; ``byte``, the bits one write enable covers (0: one enable); ``ports``, ``"tdp"``
#: (two read/write ports) or ``"sdp"`` (a write and a read port); ``emulation``, Yosys'
#: emulation cost of the core's synchronous, non-transparent read port on it, for a ROM and
#: for a RAM. A LUT RAM: ``cost`` and ``widthscale`` (the part of the cost that scales with the
#: bits used), ``depths`` (rows -> bits of one), ``reads`` (read ports beside the write port)
#: and ``emulation``, named as in Yosys' library; none takes a ROM (``prune_rom`` in every
#: one of these libraries; the single-port ones, whose read shares the write address, are
#: left out: the core's buffers read and write at separate address signals).
MEMORY_LIBRARY: dict[str, dict[str, Any]] = {
    "xilinx7": {
        "rom_logic": 1 / 64, "ram_logic": 1.0,
        "lutram": [
            {"name": "$__XILINX_LUTRAM_DP_", "cost": 8, "widthscale": 8,
             "depths": {32: 4, 64: 2, 128: 1}, "reads": 1, "emulation": 2},
            {"name": "$__XILINX_LUTRAM_QP_", "cost": 7, "widthscale": 7,
             "depths": {32: 2, 64: 1}, "reads": 3, "emulation": 2},
            {"name": "$__XILINX_LUTRAM_SDP_", "cost": 8, "widthscale": 7,
             "depths": {32: 6, 64: 3}, "reads": 1, "emulation": 2},
        ],
        "block": [
            {"name": "RAMB18E1", "units": 0.5, "cost": 129, "abits": 14,
             "widths": (1, 2, 4, 9, 18), "byte": 9, "ports": "tdp", "emulation": (2, 2)},
            {"name": "RAMB36E1", "units": 1.0, "cost": 257, "abits": 15,
             "widths": (1, 2, 4, 9, 18, 36), "byte": 9, "ports": "tdp", "emulation": (2, 2)},
            {"name": "RAMB36E1 cascade", "units": 2.0, "cost": 513, "abits": 16,
             "widths": (1, 2, 4, 9), "byte": 9, "ports": "tdp", "emulation": (2, 2)},
            {"name": "RAMB18E1 SDP", "units": 0.5, "cost": 129, "abits": 14,
             "widths": (1, 2, 4, 9, 18, 36), "byte": 9, "ports": "sdp", "emulation": (2, 2)},
            {"name": "RAMB36E1 SDP", "units": 1.0, "cost": 257, "abits": 15,
             "widths": (1, 2, 4, 9, 18, 36, 72), "byte": 9, "ports": "sdp", "emulation": (2, 2)},
        ]},
    "ecp5": {
        "rom_logic": 1 / 16, "ram_logic": 1.0,
        "lutram": [
            {"name": "$__TRELLIS_DPR16X4_", "cost": 4, "widthscale": 0, "depths": {16: 4},
             "reads": 1, "emulation": 2},
        ],
        "block": [
            {"name": "DP16KD", "units": 1.0, "cost": 128, "abits": 14,
             "widths": (1, 2, 4, 9, 18), "byte": 9, "ports": "tdp", "emulation": (2, 14)},
            {"name": "PDPW16KD", "units": 1.0, "cost": 128, "abits": 14,
             "widths": (1, 2, 4, 9, 18, 36), "write_widths": (36,), "byte": 9,
             "ports": "sdp", "emulation": (2, 14)},
        ]},
    "ice40": {
        "rom_logic": 1 / 16, "ram_logic": 1.0,
        "lutram": [],
        "block": [
            {"name": "SB_RAM40_4K", "units": 1.0, "cost": 64, "abits": 11,
             "widths": (2, 4, 8, 16), "write_widths": (2, 4, 8), "byte": 0, "ports": "sdp",
             "emulation": (2, 14)},
            {"name": "SB_RAM40_4K (bit enables)", "units": 1.0, "cost": 64, "abits": 11,
             "widths": (2, 4, 8, 16), "write_widths": (16,), "byte": 1, "ports": "sdp",
             "emulation": (2, 14)},
        ]},
}

# memory_libmap's weights of the address multiplexer and write-enable decoder a memory
# deeper than one block needs (per read-data bit, per write enable and extra block row).
_FACTOR_MUX = 0.5
_FACTOR_DEMUX = 0.5


@dataclass(frozen=True)
class MemoryShape:
    """One memory of the core as Yosys sees it before mapping.

    Attributes
    ----------
    name : str
        Its name in the Verilog (``weights``, ``in_buf``, ``ybuf0``, ``list1_2``, ...).
    depth, width : int
        Rows and bits of a row.
    reads : int
        Read ports (all synchronous).
    write_groups : int
        Write enables of its write port (0: a ROM).
    functions : int or None
        A ROM's distinct functions of the address among its bits: a bit equal to another or
        to its complement in every row is the same LUT (``None``: every bit its own).
    """

    name: str
    depth: int
    width: int
    reads: int
    write_groups: int
    functions: int | None = None


def memory_shapes(hw: HardwareParams, writable: bool = False) -> list[MemoryShape]:
    """The core's memories (:class:`spinal_hw.core.SpinalAccelerator`): its ROMs
    (:func:`spinal_hw.memimage.memories`: the weights, one read port per row-parallel row,
    the constants and the gains, one each, as wide as the bits that vary between their rows)
    and its buffers: the input buffer (one write enable per row), the two spike buffers (a
    read port per row-parallel row, and one for the old words of a residual layer,
    :func:`spinal_hw.writeback.old_buffers`) and the active lists (two, or two per row).
    With ``writable`` those of the AXI shell's writable core (``SpinalAccelerator(hw,
    writable=True)``): the ROMs are RAMs with a write port, at their full width."""
    from . import memimage

    T = hw.rows
    row_par = hw.array.dataflow == "row_parallel"
    lanes = T if row_par else 1
    y_depth = max(layer.n_out for layer in hw.spike_layers)
    out = []
    for m in memimage.memories(hw, rows=False):
        if writable:
            out.append(MemoryShape(m.name, m.depth, m.width,
                                   lanes if m.name == "weights" else 1, 1))
            continue
        if m.name == "weights":
            out.append(MemoryShape(m.name, m.depth, m.width, lanes, 0))
            continue
        # Yosys drops the bits of a ROM that are the same in every row (the constants'
        # sign extension, mostly), which can tip its choice between logic and block RAM.
        if m.name == "gains":
            image, bits = np.asarray(memimage.gain_rows(hw), dtype=np.int64)[:, None], m.width
        else:
            field = m.name[2:]
            image, bits = memimage.const_layout(hw, field), memimage.const_fields(hw)[field]
        varying, functions = rom_bit_functions(image, bits)
        out.append(MemoryShape(m.name, m.depth, varying, 1, 0, functions))
    out.append(MemoryShape("in_buf", hw.layers[0].n_in, T * hw.num.input_bits, 1, T))
    old = old_buffers(hw)
    out += [MemoryShape(f"ybuf{b}", y_depth, T * hw.count_bits, lanes + (b in old), 1)
            for b in range(2)]
    out += [MemoryShape(f"list{b}_{r}" if row_par else f"list{b}", y_depth, hw.index_bits, 1,
                        1) for b in range(2) for r in range(lanes)]
    return out


def rom_bit_functions(image: np.ndarray, bits: int) -> tuple[int, int]:
    """The bits of a ROM that vary between its rows, and the distinct functions of the
    address among them: ``image`` is the ROM's rows by lanes of ``bits`` (two's complement),
    a row's bit ``k * bits + b`` bit ``b`` of lane ``k``. Yosys drops the bits that are the same
    in every row (the constants' sign extension, mostly), and a bit equal to another, or to its
    complement, in every row is one LUT (a ROM of a few rows has few functions, however wide).
    A bit of more than 62 bits' lanes counts as a function of its own."""
    if bits > 62:
        from .memimage import pack

        rows = [pack(row, bits) for row in image.tolist()]
        varying = _varying_bits(rows)
        return varying, varying
    words = image & ((1 << bits) - 1)
    planes = ((words[:, :, None] >> np.arange(bits)) & 1).astype(np.uint8)
    planes = planes.reshape(len(image), -1)
    # Each bit as the rows where it differs from row 0: a constant bit is all zeros, and a
    # bit and its complement are the same column.
    planes ^= planes[0]
    packed = np.ascontiguousarray(np.packbits(planes, axis=0).T)
    varying = packed.any(axis=1)
    keys = packed[varying].view(np.dtype((np.void, packed.shape[1]))).ravel()
    return int(varying.sum()), len(np.unique(keys))


def _varying_bits(rows: list[int]) -> int:
    """Bits that differ between some rows of a memory image."""
    diff = 0
    for row in rows:
        diff |= row ^ rows[0]
    return diff.bit_count()


def _ceil(a: int, b: int) -> int:
    return -(-a // b)


def _swizzled(mem: MemoryShape, byte: int) -> int:
    """Bits of a row of ``mem`` laid out in a RAM whose write enables cover ``byte`` bits:
    each write-enable group starts on a byte (a 9-bit byte holds 8 bits and a spare)."""
    if mem.write_groups <= 1:
        return _ceil(mem.width, byte) * byte
    return mem.write_groups * _ceil(mem.width // mem.write_groups, byte) * byte


def _block_option(mem: MemoryShape, ram: dict[str, Any]) -> tuple[float, float] | None:
    """(cost, blocks) of ``mem`` on the block RAM ``ram`` at its cheapest width, as
    memory_libmap weighs it (:func:`memory_mapping`), or ``None`` where no width fits its
    write port."""
    rom = mem.write_groups == 0
    if ram["ports"] == "tdp":
        # Two ports: a ROM reads on both; a RAM writes on one and reads on the other.
        copies = _ceil(mem.reads, 2) if rom else mem.reads
    else:
        copies = mem.reads
    best = None
    widths = ram["widths"]
    for k, unit in enumerate(widths):
        if not rom and ram.get("write_widths") and unit not in ram["write_widths"]:
            continue
        depth = 1 << (ram["abits"] - k)
        # Write-enable groups start on a byte of the block (9-bit bytes hold 8 bits and
        # one spare); a ROM packs its bits densely.
        bits = _swizzled(mem, 1 if rom else min(ram["byte"] or unit, unit))
        rows = _ceil(mem.depth, depth)
        # Deep memories put their address ranges side by side across the blocks' width.
        blocks = _ceil(rows * bits, unit)
        cost = ram["cost"] * blocks * copies + ram["emulation"][0 if rom else 1]
        cost += _FACTOR_MUX * (rows - 1) * mem.width * mem.reads
        if not rom and rows > 1:
            cost += _FACTOR_DEMUX * rows * mem.write_groups
        if best is None or cost < best[0]:
            best = (cost, blocks * copies * ram["units"])
    return best


def _lutram_option(mem: MemoryShape, ram: dict[str, Any]) -> float | None:
    """Cost of ``mem`` in the LUT RAM ``ram`` at its cheapest depth (``None``: a ROM)."""
    if mem.write_groups == 0:
        return None
    copies = _ceil(mem.reads, ram["reads"])
    best = None
    for depth, unit in ram["depths"].items():
        rows = _ceil(mem.depth, depth)
        blocks = _ceil(rows * _swizzled(mem, unit), unit)
        cost = (ram["cost"] - ram["widthscale"]) * blocks * copies
        cost += ram["widthscale"] * rows * mem.width / unit * copies + ram["emulation"]
        cost += _FACTOR_MUX * (rows - 1) * mem.width * mem.reads
        if rows > 1:
            cost += _FACTOR_DEMUX * rows * mem.write_groups
        if best is None or cost < best:
            best = cost
    return best


def memory_mapping(mem: MemoryShape, family: str) -> tuple[str, float]:
    """Where Yosys builds ``mem`` on ``family`` and the block RAMs it takes (in the family's
    ``bram_unit``): ``("logic", 0)``, ``("lutram", 0)`` or ``(block name, blocks)``.

    The rule follows ``memory_libmap``'s choice by cost (:data:`MEMORY_LIBRARY`). Logic costs
    ``rom_logic`` or ``ram_logic`` per bit. A block RAM costs its ``cost`` per block at the
    cheapest of its widths: ``d`` rows of ``w`` bits hold a ``depth`` x ``width`` memory in
    ``ceil(ceil(depth / d) * width / w)`` blocks (Yosys places the address ranges side by side
    across the blocks' width; a RAM's write-enable groups start on a ``byte``), once per read
    port beyond the block's ports; plus half a point per read-data bit and block row beyond
    the first (the read multiplexer), half a point per write enable and block row of a deeper
    RAM (the write decoder) and the read port's ``emulation``. A LUT RAM likewise, per LUT.
    The cheapest wins; a tie goes to logic, then to the RAM and width listed first. That is
    Yosys' own rule for these memories (no wide ports, one clock, independent addresses);
    on the calibration designs it gives every design's synthesised block RAM count exactly
    (``tests/test_resources.py``).
    """
    lib = MEMORY_LIBRARY[family]
    bits = mem.depth * mem.width
    best: tuple[float, str, float] = (bits * (lib["ram_logic"] if mem.write_groups
                                              else lib["rom_logic"]), "logic", 0.0)
    for ram in lib["lutram"]:
        cost = _lutram_option(mem, ram)
        if cost is not None and cost < best[0]:
            best = (cost, "lutram", 0.0)
    for ram in lib["block"]:
        option = _block_option(mem, ram)
        if option is not None and option[0] < best[0]:
            best = (option[0], ram["name"], option[1])
    return best[1], best[2]


def block_rams(hw: HardwareParams, family: str, writable: bool = False) -> float:
    """Block RAMs of ``hw`` on ``family`` (in its ``bram_unit``): the sum of
    :func:`memory_mapping`'s over :func:`memory_shapes` (``writable``: the AXI shell's
    writable core's)."""
    return _blocks(memory_shapes(hw, writable), family)


def _blocks(shapes: list[MemoryShape], family: str) -> float:
    # The shapes are computed once for every family: packing the ROM images is the slow part.
    return float(sum(memory_mapping(m, family)[1] for m in shapes))


def shell_features(hw: HardwareParams) -> dict[str, float]:
    """Quantities of the AXI shell of ``hw`` (:class:`spinal_hw.shell.axi.AxiShell`) that the
    model's ``shell`` block scales with: what ``--shell axi`` adds over the bare core.

    ``read_bit``: 32 per register that reads a signal (a counter of the core, a control or
    status word, a staged row word), the read multiplexer's data inputs; ``const_register``:
    one per constant register (identification, parameters: a decoded constant); the memory
    window (on-chip weights): ``window_rom_bit``, the core's constant-ROM bits
    (:func:`const_rom_bits`), which the bare core builds of logic and the
    writable core holds in RAM with a write port (its coefficient is signed,
    :data:`SIGNED_SHELL`: the logic saved or the RAM added), ``window_block``, the 4 Kb
    (256 x 16) blocks those memories take where they become block RAM (iCE40, which has no
    LUT RAM), ``window_row_rom_bit``, the row-parallel core's weight-ROM bits times its read
    ports (``features()["control"]["row_rom_bit"]``), which the bare core may build of logic
    and the writable core builds as a RAM per read port (signed too), ``bram@<family>``, the
    block RAMs the writable core's memories take beyond the bare core's (:func:`block_rams`,
    the only quantity of that family's BRAM fit, :data:`FAMILY_QUANTITY`); the AXI4 read
    master (external weights): ``master``.

    Not quantities of their own, because no calibration design tells them apart from the
    fixed parts (``docs/estimates.md``): the streams' TDATA widths (every shell calibration
    design has the default numerics, 1 token and 3 action bytes: :func:`predict` says so
    for others), the staged row's words (2 or 3, nearly one per window), the read master's
    data width (its data path is wires; its cost is its address and counters).
    """
    from . import memimage
    from .shell.regmap import register_map

    regs = register_map(hw, "0" * 64)
    const = sum(1 for r in regs.registers if r.value is not None)
    read = len(regs.registers) - const
    window = "MEM_CTRL" in regs
    blocks = sum(-(-m.width // 16) * -(-m.depth // 256)
                 for m in memimage.memories(hw, rows=False) if m.name != "weights")
    control = features(hw)["control"]
    bare, writable = (memory_shapes(hw, w) if window else [] for w in (False, True))
    return {"base": 1.0, "read_bit": 32.0 * read, "const_register": float(const),
            "window_rom_bit": float(const_rom_bits(hw)) if window else 0.0,
            "window_block": float(blocks) if window else 0.0,
            "window_row_rom_bit": float(control["row_rom_bit"]) if window else 0.0,
            **{f"bram{FAMILY_QUANTITY}{family}":
               _blocks(writable, family) - _blocks(bare, family) if window
               else 0.0 for family in MEMORY_LIBRARY},
            "master": 1.0 if hw.external_weights else 0.0}


#: Shell quantities whose coefficients may be negative: the writable core holds the constant
#: ROMs (and a row-parallel core its multi-port weight ROM) in RAM, which on one family saves
#: the logic the bare core built them of, on another costs more (ECP5: LUT RAM with write
#: ports).
SIGNED_SHELL = ("window_rom_bit", "window_row_rom_bit")


#: The shell sources whose code shapes the shell's Verilog (``spinal_hw/shell/``).
SHELL_SOURCES = ("axi.py", "axi_master.py", "regmap.py", "weights.py")


def shell_digest() -> str:
    """SHA-256 of the generator's digest and the :data:`SHELL_SOURCES`: what the ``shell``
    section of the calibration was fitted on (the core's ``generator_sha256`` is not
    changed by a change of the shell)."""
    h = hashlib.sha256(generator_digest().encode())
    here = Path(__file__).resolve().parent / "shell"
    for name in SHELL_SOURCES:
        h.update(name.encode() + b"\0" + (here / name).read_bytes())
    return h.hexdigest()


def _nnls(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares with non-negative coefficients (drop negative ones and refit)."""
    keep = list(range(a.shape[1]))
    x = np.zeros(a.shape[1])
    while keep:
        sol, *_ = np.linalg.lstsq(a[:, keep], b, rcond=None)
        if (sol >= 0).all():
            x[keep] = sol
            return x
        keep.pop(int(np.argmin(sol)))
    return x


def _fitted_quantities(names: list[str], resource: str, family: str) -> list[str]:
    """The quantities of a block (``names``) that the fit of ``resource`` on ``family`` takes.

    A family's quantity (``name@family``, :data:`FAMILY_QUANTITY`) enters that family's fits
    only. One named after the resource itself (``bram@ecp5``) is the only quantity of that
    resource's fit on that family and of no other resource's fit."""
    own = f"{resource}{FAMILY_QUANTITY}{family}"
    if own in names:
        return [own]
    return [n for n in names if FAMILY_QUANTITY not in n
            or (n.split(FAMILY_QUANTITY)[1] == family
                and n.split(FAMILY_QUANTITY)[0] not in FITTED)]


#: The quantities of bit-serial PEs (:func:`features`; zero in every multiplying design).
#: :func:`fit` takes them second: the others on the designs where these are all zero, then
#: these on the rest of the designs' residuals, so that a multiplying design's model is the
#: one its own kind's syntheses give, whatever the bit-serial designs add (their neuron
#: units, spike detector, gain unit and memories are a multiplying design's).
SERIAL_QUANTITIES = ("add_pe", "add_pe_acc_bit", "plane_base", "plane_pe", "plane_row_bit",
                     "plane_shift_bit", "plane_lane_bit")


def fit(points: list[dict[str, Any]]) -> dict[str, Any]:
    """Coefficients per family, block and resource from calibration ``points``.

    Each point is ``{"features": features(hw), "synthesis": {family: tally}}`` where a
    tally is :func:`spinal_hw.estimate.synthesise`'s ``blocks`` mapping. A resource's fit on a
    family takes the block's quantities :func:`_fitted_quantities` names; the others'
    coefficients are 0. The quantities but :data:`SERIAL_QUANTITIES` are fitted on the
    points where those are all zero (the multiplying designs), and those then on the other
    points' residuals.
    """
    families = sorted({f for p in points for f in p["synthesis"]})
    out: dict[str, Any] = {}
    for fam in families:
        rows = [p for p in points if fam in p["synthesis"]]
        # The multiplying designs: no bit-serial quantity in any block. Where there are none
        # (a fit of other quantities), every design is.
        plain = [p for p in rows if not any(v for q in p["features"].values()
                                            for n, v in q.items() if n in SERIAL_QUANTITIES)]
        others = [p for p in rows if p not in plain] if plain else []
        blocks: dict[str, Any] = {}
        for block, feats in rows[0]["features"].items():
            names = list(feats)
            coefs = {}
            for resource in FITTED:
                used = _fitted_quantities(names, resource, fam)
                second = [n for n in used if n in SERIAL_QUANTITIES]
                first = [n for n in used if n not in SERIAL_QUANTITIES]
                fitted = _fit_rows(plain or rows, block, fam, resource, first)
                if second:
                    fitted.update(_fit_rows(others, block, fam, resource, second, fitted))
                coefs[resource] = {n: float(fitted.get(n, 0.0)) for n in names}
            blocks[block] = coefs
        out[fam] = blocks
    return out


def _fit_rows(rows: list[dict[str, Any]], block: str, fam: str, resource: str,
              used: list[str], fixed: dict[str, float] | None = None) -> dict[str, float]:
    """Non-negative least squares of ``block``'s ``resource`` on ``fam`` over ``rows`` in the
    quantities ``used``, less what the ``fixed`` coefficients already account for."""
    if not rows or not used:
        return dict.fromkeys(used, 0.0)
    fixed = fixed or {}
    a = np.array([[p["features"][block][n] for n in used] for p in rows], float)
    b = np.array([p["synthesis"][fam]["blocks"][block][resource]
                  - sum(c * p["features"][block][n] for n, c in fixed.items())
                  for p in rows], float)
    # Relative errors count: each design's rows are weighted by 1 / its total.
    w = 1.0 / np.array([max(p["synthesis"][fam]["total"][resource], 1) for p in rows], float)
    x = _nnls(a * w[:, None], b * w) if b.any() else np.zeros(len(used))
    return dict(zip(used, (float(v) for v in x), strict=True))


def shell_overhead(point: dict[str, Any], family: str) -> dict[str, float]:
    """What a shell calibration point's shell design adds over its bare core on ``family``
    (total minus total, per :data:`FITTED` resource): the quantity the ``shell`` block
    models."""
    shell, bare = point["synthesis"][family]["total"], point["bare"][family]
    return {r: float(shell[r]) - float(bare[r]) for r in FITTED}


def fit_shell(points: list[dict[str, Any]]) -> dict[str, Any]:
    """Coefficients of the ``shell`` block per family and resource from shell calibration
    ``points``: each ``{"shell_features": shell_features(hw), "synthesis": {family:
    {"total": ...}} (the shell design), "bare": {family: total}}``; least squares with
    non-negative coefficients (but those of :data:`SIGNED_SHELL`) on :func:`shell_overhead`,
    each design's row weighted by 1 / its shell design's total (relative errors of the whole
    count, as in :func:`fit`; the quantities :func:`_fitted_quantities` names)."""
    families = sorted({f for p in points for f in p["synthesis"]})
    out: dict[str, Any] = {}
    for fam in families:
        rows = [p for p in points if fam in p["synthesis"] and fam in p["bare"]]
        names = list(rows[0]["shell_features"])
        coefs = {}
        for resource in FITTED:
            used = _fitted_quantities(names, resource, fam)
            signed = [n for n in used if n in SIGNED_SHELL]
            # A signed coefficient is the difference of two non-negative ones (+x and -x).
            a = np.array([[p["shell_features"][n] for n in used]
                          + [-p["shell_features"][n] for n in signed] for p in rows], float)
            b = np.array([shell_overhead(p, fam)[resource] for p in rows], float)
            w = 1.0 / np.array([max(p["synthesis"][fam]["total"][resource], 1) for p in rows],
                               float)
            x = _nnls(a * w[:, None], b * w) if b.any() else np.zeros(a.shape[1])
            c = dict(zip(used, x[:len(used)], strict=True))
            for k, n in enumerate(signed):
                c[n] -= x[len(used) + k]
            coefs[resource] = {n: float(c.get(n, 0.0)) for n in names}
        out[fam] = {"shell": coefs}
    return out


def evaluate(coefficients: dict[str, Any], feats: dict[str, dict[str, float]]
             ) -> dict[str, dict[str, float]]:
    """Resources per block of a family's ``coefficients`` (one family of :func:`fit`) at the
    quantities ``feats`` (:func:`features`), unrounded."""
    return {block: {r: sum(c * feats[block][n] for n, c in per_resource[r].items())
                    for r in FITTED}
            for block, per_resource in coefficients.items()}


def load_calibration(path: str | Path | None = None) -> dict[str, Any]:
    """The calibration file (default :data:`CALIBRATION_FILE`): ``tool``, ``points`` and
    ``coefficients``."""
    path = Path(path) if path is not None else CALIBRATION_FILE
    try:
        data = json.loads(path.read_text())
    except OSError as err:
        raise CalibrationError(f"{path}: cannot read the resource calibration "
                               f"({err.strerror}); run `bench/estimate.py --calibrate`") from None
    except ValueError:
        raise CalibrationError(f"{path}: not valid JSON") from None
    for key in ("tool", "coefficients", "points"):
        if key not in data:
            raise CalibrationError(f"{path}: missing key {key!r}")
    return data


def predict(hw: HardwareParams, family: str, calibration: dict[str, Any] | None = None,
            shell: str = "none") -> dict[str, Any]:
    """Predicted ``total`` and ``blocks`` (LUT, FF, carry, DSP, BRAM) of ``hw`` on ``family``.

    Returns a dict shaped like the synthesis tally, plus ``model`` (the calibration's tool
    and point count) so that a report can say where the numbers come from. With
    ``shell="axi"`` the blocks are the bare core's and ``shell``, what the AXI shell design
    adds over it (:func:`shell_features`; the calibration's ``shell`` section), and the total
    their sum; ``model`` then also has ``shell`` (the section's points and whether it was
    fitted on this generator and shell).
    """
    if shell not in SHELLS:
        raise CalibrationError(f"no resource model of shell {shell!r} "
                               f"({', '.join(SHELLS)})")
    cal = calibration or load_calibration()
    coefs = cal["coefficients"].get(family)
    if coefs is None:
        raise CalibrationError(f"{CALIBRATION_FILE.name}: no coefficients for family "
                               f"{family!r} (calibrated: {', '.join(cal['coefficients'])})")
    feats = features(hw)
    for block, per_resource in coefs.items():
        if set(per_resource["lut"]) != set(feats.get(block, ())):
            raise CalibrationError(f"{CALIBRATION_FILE.name}: block {block!r} is fitted on "
                                   f"{sorted(per_resource['lut'])}, not on the model's "
                                   f"{sorted(feats.get(block, ()))}; run "
                                   "`bench/estimate.py --calibrate`")
    blocks = evaluate(coefs, feats)
    model = {"tool": cal["tool"], "points": len(cal["points"]),
             "calibrated_on_this_generator": cal.get("generator_sha256") == generator_digest(),
             "caveats": _caveats(hw, feats, cal, family)}
    if shell == "axi":
        section = cal.get("shell", {}).get("axi")
        if section is None or family not in section["coefficients"]:
            raise CalibrationError(f"{CALIBRATION_FILE.name}: no shell coefficients for "
                                   f"family {family!r}; run `bench/estimate.py "
                                   "--calibrate-shell`")
        sfeats = shell_features(hw)
        fitted = section["coefficients"][family]["shell"]
        if set(fitted["lut"]) != set(sfeats):
            raise CalibrationError(f"{CALIBRATION_FILE.name}: the shell block is fitted on "
                                   f"{sorted(fitted['lut'])}, not on the model's "
                                   f"{sorted(sfeats)}; run `bench/estimate.py "
                                   "--calibrate-shell`")
        blocks["shell"] = evaluate({"shell": fitted}, {"shell": sfeats})["shell"]
        model["shell"] = {"points": len(section["points"]),
                          "calibrated_on_this_shell": section.get("shell_sha256")
                          == shell_digest()}
        model["caveats"] = [*model["caveats"], *_shell_caveats(hw, sfeats, section)]
    total = {r: round(sum(b[r] for b in blocks.values()), 1) for r in FITTED}
    blocks = {k: {r: round(v, 1) for r, v in b.items()} for k, b in blocks.items()}
    return {"total": total, "blocks": blocks, "model": model}


def _shell_caveats(hw: HardwareParams, sfeats: dict[str, float], section: dict[str, Any]
                   ) -> list[str]:
    from .shell.regmap import stream_bytes

    out = []
    # The streams' TDATA bytes (tokens, actions) each shell calibration design had: the
    # widths are no quantity of the model (shell_features), so others are not calibrated.
    calibrated = sorted({tuple(p["stream_bytes"]) for p in section["points"]
                         if "stream_bytes" in p})
    if tuple(stream_bytes(hw)) not in calibrated:
        widths = " or ".join(str(w) for w in calibrated) or "no record of them"
        out.append(f"shell: stream widths {tuple(stream_bytes(hw))} bytes, the shell "
                   f"calibration has {widths}")
    if hw.array.dataflow == "row_parallel":
        # bench/estimate.py --calibrate-shell: shell.axi.errors.holdout, docs/estimates.md.
        out.append("shell: the writable row-parallel weight memory (a RAM per read port) "
                   "is fitted on two designs; each predicted from the others missed by up "
                   "to 53 % of the total LUTs on iCE40, 11 % on ECP5, 5 % on 7-series")
    beyond = [n for n, v in sfeats.items()
              if v > EXTRAPOLATION * max(p["shell_features"][n] for p in section["points"])
              and max(p["shell_features"][n] for p in section["points"]) > 0]
    if beyond:
        out.append(f"shell: extrapolated beyond {EXTRAPOLATION:g}x the shell calibration's "
                   f"largest design ({', '.join(beyond)})")
    return out


#: A quantity beyond this multiple of its largest calibrated value is flagged.
EXTRAPOLATION = 1.5
#: How far the model is from a row-parallel design's synthesis (on-chip weights, one read
#: port per row), measured on the calibration (tests/test_resources.py holds the fit to it):
#: how Yosys builds a weight ROM of several read ports (block RAM copies or logic) depends on
#: its width and depth in ways no quantity separates, and the row-parallel feed takes whole
#: buffer words across its port, so Yosys keeps read-register bits the model has no quantity
#: for. The worst, on the calibration of the select shift: 13.8 % LUT on iCE40 (4 columns),
#: 9.5 % on ECP5, 6.6 % on xilinx7. Broadcast and external designs are held at 10 %.
ROW_PARALLEL_TOLERANCE = 0.14


def caveats(hw: HardwareParams, calibration: dict[str, Any] | None = None,
            family: str | None = None) -> list[str]:
    """Where the model is known to miss: quantities far beyond the calibration designs'
    (extrapolation; those synthesised for ``family``, or for any family), and designs whose
    structure it cannot tell apart."""
    return _caveats(hw, features(hw), calibration or load_calibration(), family)


def _caveats(hw: HardwareParams, feats: dict[str, dict[str, float]],
             cal: dict[str, Any], family: str | None = None) -> list[str]:
    # The upstream-scale points are synthesised for some families only: the others'
    # coefficients were fitted on the small designs alone.
    points = [p for p in cal["points"] if family is None or family in p["synthesis"]]
    beyond = []
    for block, quantities in feats.items():
        for name, value in quantities.items():
            if family is not None and FAMILY_QUANTITY in name and \
                    name.split(FAMILY_QUANTITY)[1] != family:
                continue  # another family's quantity: not in this family's model
            top = max((p["features"].get(block, {}).get(name, 0.0) for p in points),
                      default=0.0)
            if top > 0 and value > EXTRAPOLATION * top:
                beyond.append((value / top, f"{block}.{name}"))
    out = []
    if beyond:
        worst = ", ".join(f"{name} {ratio:.3g}x" for ratio, name in sorted(beyond)[::-1][:3])
        out.append(f"extrapolated: {len(beyond)} quantities beyond {EXTRAPOLATION:g}x the "
                   f"largest calibration design's ({worst})")
    if hw.array.dataflow == "row_parallel":
        out.append("row-parallel: how Yosys builds the weight ROM's read ports is not "
                   f"modelled; LUTs within about +-{ROW_PARALLEL_TOLERANCE * 100:.0f} % on "
                   "the calibration designs")
    if hw.array.dataflow == "row_parallel" and hw.array.neuron_share > 1:
        # bench/estimate.py: the one such design synthesised missed by 19 % on ECP5.
        out.append("row-parallel with shared neuron units: outside the calibration designs "
                   "(one synthesised 19 % above the model on ECP5)")
    if hw.array.dataflow == "row_parallel" and hw.rows == 2:
        # Measured (docs/estimates.md): Yosys builds a two-port weight ROM of block RAM or
        # of logic depending on its width and depth, which no quantity here separates.
        out.append("a two-row row-parallel weight ROM may be block RAM or logic: LUTs "
                   "within about +-55 % (synthesise it with `spinal-hw estimate`)")
    return out


#: The resources a co-simulation or ``verify`` summary carries per family.
REPORTED = ("lut", "ff", "bram", "dsp")
#: The families a summary covers (those of :data:`spinal_hw.estimate.FAMILIES`).
SUMMARY_FAMILIES = ("xilinx7", "ecp5", "ice40")


def design_resources(hw: HardwareParams, families=SUMMARY_FAMILIES, synthesize: bool = False,
                     cache_dir: str | Path | None = None,
                     calibration: dict[str, Any] | None = None) -> dict[str, Any]:
    """LUT, FF, BRAM and DSP of ``hw`` per family, for a run's summary (plain data).

    From the analytic model (:func:`predict`) by default; with ``synthesize`` from Yosys
    (:func:`spinal_hw.estimate.synthesise_design`, cached under ``cache_dir``, the cache of
    ``spinal-hw estimate``), the model's figures kept beside them.

    Returns
    -------
    dict
        ``resources_source`` (``"model"`` or ``"synthesis"``) and ``resources``: per family
        ``lut``, ``ff``, ``bram``, ``dsp``, ``carry``, ``bram_unit``, ``source`` and
        ``model`` (its totals, ``tool``, ``points``, ``calibrated_on_this_generator``,
        ``caveats``); with synthesis also ``synthesis`` (``tool``, ``cached``, ``seconds``,
        ``key``, ``lutram``).
    """
    from .estimate import DEFAULT_CACHE, FAMILIES, synthesise_design

    cal = calibration or load_calibration()
    synth = {}
    if synthesize:
        cache = Path(cache_dir) if cache_dir is not None else DEFAULT_CACHE
        synth = synthesise_design(hw, tuple(families), cache)
    out: dict[str, Any] = {}
    for name in families:
        model = predict(hw, name, cal)
        totals = synth[name]["total"] if synthesize else model["total"]
        entry: dict[str, Any] = {r: totals[r] for r in (*REPORTED, "carry")}
        entry.update({"bram_unit": FAMILIES[name].bram_unit,
                      "source": "synthesis" if synthesize else "model",
                      "model": {**{r: model["total"][r] for r in (*REPORTED, "carry")},
                                **model["model"]}})
        if synthesize:
            res = synth[name]
            entry["synthesis"] = {"tool": res["tool"], "cached": bool(res.get("cached")),
                                  "seconds": res.get("seconds"), "key": res.get("key"),
                                  "lutram": res["total"].get("lutram", 0)}
        out[name] = entry
    return {"resources_source": "synthesis" if synthesize else "model", "resources": out}
