"""The PE array: ``rows`` time steps x ``columns`` neurons of accumulate PEs, multiplying
(:class:`PEArray`) or adding only (:class:`AddPEArray`, ``array.pe: bit_serial``)."""

from __future__ import annotations

from amaranth import Module, signed
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

__all__ = ["AddPEArray", "PEArray", "pe_array"]


class PEArray(wiring.Component):
    """Rows of accumulate PEs: one operand per row serves every column of the row
    (``docs/architecture.md``).

    PE ``(t, c)`` computes ``acc[t][c] += weight[t][c] * operand[t]`` when ``en[t]``: the
    operand is an input word (input layer), a spike (0/1) or a residual spike count, so one
    signed multiplier per PE covers every layer kind; for spikes it degenerates to an
    enable. In the broadcast dataflow every row gets the same weight row (one read serves
    all time steps); in the row-parallel one each row gets its own.

    Parameters
    ----------
    rows, columns : int
        Array shape.
    weight_bits, operand_bits, acc_bits : int
        Signed widths; ``acc_bits`` is lossless for the artifact (the quantiser's bound).

    Ports
    -----
    weight : In(ArrayLayout(ArrayLayout(signed(weight_bits), columns), rows))
    operand : In(ArrayLayout(signed(operand_bits), rows))
    en : In(rows)
        Row ``t`` accumulates this cycle's ``weight[t]`` x ``operand[t]``.
    clear : In(1)
        Zero every accumulator (takes precedence over ``en``).
    acc : Out(ArrayLayout(signed(acc_bits), rows * columns))
        Accumulator of row ``t``, column ``c`` at index ``t * columns + c``.

    Latency 1 cycle (``acc`` shows an ``en`` cycle's product on the next cycle); throughput
    one input per cycle.
    """

    LATENCY = 1

    def __init__(self, rows: int, columns: int, weight_bits: int, operand_bits: int,
                 acc_bits: int):
        self.rows, self.columns = rows, columns
        super().__init__({
            "weight": In(data.ArrayLayout(data.ArrayLayout(signed(weight_bits), columns),
                                          rows)),
            "operand": In(data.ArrayLayout(signed(operand_bits), rows)),
            "en": In(rows),
            "clear": In(1),
            "acc": Out(data.ArrayLayout(signed(acc_bits), rows * columns)),
        })

    def elaborate(self, platform):
        m = Module()
        _accumulate(m, self, lambda t, c: self.weight[t][c] * self.operand[t])
        return m


def _accumulate(m: Module, array, term) -> None:
    """PE ``(t, c)`` of ``array`` adds ``term(t, c)`` where its row is enabled, the clear
    first."""
    for t in range(array.rows):
        for c in range(array.columns):
            acc = array.acc[t * array.columns + c]
            with m.If(array.clear):
                m.d.sync += acc.eq(0)
            with m.Elif(array.en[t]):
                m.d.sync += acc.eq(acc + term(t, c))


class AddPEArray(wiring.Component):
    """Rows of PEs that only add: PE ``(t, c)`` computes ``acc[t][c] += weight[t][c]`` when
    ``en[t]`` (``array.pe: bit_serial``, ``docs/architecture.md``).

    The feed (:mod:`spinal_hw.feed`) turns a multi-bit operand into bit-planes, one per
    cycle: the weight comes shifted by the plane (and negated on the input words' sign
    plane), and ``en[t]`` is row ``t``'s bit of it, so a product takes as many cycles as its
    operand has bits and no PE multiplies.

    Parameters
    ----------
    rows, columns : int
        Array shape.
    weight_bits, acc_bits : int
        Signed widths of the shifted weights (``HardwareParams.array_weight_bits``) and of
        the accumulators (lossless for the artifact: a bit-plane's partial sum is bounded
        by the whole product).

    Ports
    -----
    weight : In(ArrayLayout(ArrayLayout(signed(weight_bits), columns), rows))
    en : In(rows)
        Row ``t`` adds this cycle's ``weight[t]``.
    clear : In(1)
        Zero every accumulator (takes precedence over ``en``).
    acc : Out(ArrayLayout(signed(acc_bits), rows * columns))
        Accumulator of row ``t``, column ``c`` at index ``t * columns + c``.

    Latency 1 cycle (``acc`` shows an ``en`` cycle's weight on the next cycle); throughput
    one bit-plane per cycle.
    """

    LATENCY = PEArray.LATENCY

    def __init__(self, rows: int, columns: int, weight_bits: int, acc_bits: int):
        self.rows, self.columns = rows, columns
        super().__init__({
            "weight": In(data.ArrayLayout(data.ArrayLayout(signed(weight_bits), columns),
                                          rows)),
            "en": In(rows),
            "clear": In(1),
            "acc": Out(data.ArrayLayout(signed(acc_bits), rows * columns)),
        })

    def elaborate(self, platform):
        m = Module()
        _accumulate(m, self, lambda t, c: self.weight[t][c])
        return m


def pe_array(hw) -> PEArray | AddPEArray:
    """The PE array of ``hw`` (a :class:`~spinal_hw.params.HardwareParams`): multiplying,
    or adding only with ``array.pe: bit_serial``."""
    if hw.bit_serial:
        return AddPEArray(hw.rows, hw.array.columns, hw.array_weight_bits, hw.acc_bits)
    return PEArray(hw.rows, hw.array.columns, hw.num.weight_bits, hw.num.input_bits,
                   hw.acc_bits)
