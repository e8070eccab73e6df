"""The proof design: a stream accumulator, the smallest design that exercises the flow.

An Amaranth 0.5 :class:`~amaranth.lib.wiring.Component` with an
:mod:`amaranth.lib.stream` valid/ready input, converted to Verilog the way the accelerator's
RTL will be, so that the benches and the runner are proven on the same kind of Verilog
(Amaranth's, which trips Verilator's WIDTH lint and has no ``timescale``).
"""

from __future__ import annotations

from pathlib import Path

from amaranth import Module, Signal, signed
from amaranth.back import verilog
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

TOPLEVEL = "accumulator"


class Accumulator(wiring.Component):
    """Sum ``count`` signed beats of the ``data`` stream, then raise ``done``.

    Ports (Verilog names in brackets): ``data`` (``data__payload``, ``data__valid``,
    ``data__ready``), ``count``, ``sum``, ``done``, plus ``clk`` and ``rst``. ``ready`` is low
    once ``done``, so beats past ``count`` are refused, not summed. ``sum`` wraps at
    ``acc_width`` bits.

    Parameters
    ----------
    width : int
        Bits of a signed input beat.
    acc_width : int
        Bits of the signed sum.
    count_width : int
        Bits of ``count``.
    """

    def __init__(self, width: int = 8, acc_width: int = 16, count_width: int = 8) -> None:
        super().__init__({
            "data": In(stream.Signature(signed(width))),
            "count": In(count_width),
            "sum": Out(signed(acc_width)),
            "done": Out(1),
        })

    def elaborate(self, platform) -> Module:
        m = Module()
        seen = Signal.like(self.count)
        m.d.comb += [
            self.done.eq(seen == self.count),
            self.data.ready.eq(~self.done),
        ]
        with m.If(self.data.valid & self.data.ready):
            m.d.sync += [
                self.sum.eq(self.sum + self.data.payload),
                seen.eq(seen + 1),
            ]
        return m


def write_verilog(path: Path, **kwargs: int) -> Path:
    """Convert an :class:`Accumulator` to Verilog at ``path`` (module ``accumulator``).

    Parameters
    ----------
    path : Path
    **kwargs
        :class:`Accumulator` parameters.

    Returns
    -------
    Path
        ``path``.
    """
    path.write_text(verilog.convert(Accumulator(**kwargs), name=TOPLEVEL))
    return path
