"""Gain unit: the LayerNorm gain ``G(V)`` of a residual (spike-count) layer, bit-serially."""

from __future__ import annotations

from amaranth import Module, Mux, Signal, unsigned
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

__all__ = ["GainUnit"]


class GainUnit(wiring.Component):
    """Exact integer ``G = min(2^gain_bits - 1, (2^(shift + F) + q // 2) // q)`` with
    ``q = isqrt((N * S2 - S1^2) * 4^F + E)`` (``quantize.fixed.gain``).

    Binary-input layers read ``G`` from a table indexed by the spike count; a residual layer's
    input is a spike count per neuron, so its variance needs ``S2`` and ``G`` is computed
    here, once per time step, before the layer's tiles run.

    Parameters
    ----------
    root_bits : int
        Even width of the square-root argument (the quantiser's bound, rounded up).
    num_bits : int
        Width of the dividend ``2^(shift + F) + q // 2``.

    Ports
    -----
    start : In(1)
        Latch ``n``, ``s1``, ``s2``, ``eps_int``, ``shift`` and begin.
    done : Out(1)
        One-cycle pulse with ``g`` valid; ``g`` holds until the next ``start``.

    Latency: ``done`` rises exactly :meth:`cycles` cycles after ``start`` (the cycle of
    ``start`` counted as the first). One computation at a time.
    """

    def __init__(self, *, root_bits: int, num_bits: int, n_bits: int, s1_bits: int,
                 s2_bits: int, eps_bits: int, shift_bits: int, frac_bits: int, gain_bits: int):
        self.root_bits = root_bits + (root_bits & 1)
        self.num_bits = num_bits
        self.frac_bits = frac_bits
        self.gain_bits = gain_bits
        super().__init__({
            "start": In(1), "n": In(unsigned(n_bits)), "s1": In(unsigned(s1_bits)),
            "s2": In(unsigned(s2_bits)), "eps_int": In(unsigned(eps_bits)),
            "shift": In(unsigned(shift_bits)),
            "done": Out(1), "g": Out(unsigned(gain_bits)),
        })

    @staticmethod
    def cycles(root_bits: int, num_bits: int) -> int:
        """Cycles from ``start`` to ``done``, inclusive of both."""
        return (root_bits + (root_bits & 1)) // 2 + num_bits + 3

    def elaborate(self, platform):
        m = Module()
        r, nb = self.root_bits, self.num_bits
        g_max = (1 << self.gain_bits) - 1
        x = Signal(unsigned(r))
        rem = Signal(unsigned(r // 2 + 2))
        root = Signal(unsigned(r // 2 + 1))
        num = Signal(unsigned(nb))
        drem = Signal(unsigned(r // 2 + 2))
        quo = Signal(unsigned(nb))
        count = Signal(range(max(r // 2, nb) + 1))
        shift = Signal.like(self.shift)
        m.d.sync += self.done.eq(0)
        with m.FSM():
            with m.State("IDLE"):
                with m.If(self.start):
                    v = self.n * self.s2 - self.s1 * self.s1
                    m.d.sync += [
                        x.eq((v << (2 * self.frac_bits)) + self.eps_int),
                        rem.eq(0), root.eq(0), count.eq(0), shift.eq(self.shift),
                    ]
                    m.next = "ROOT"
            with m.State("ROOT"):
                # Digit-by-digit square root: one result bit per cycle.
                cand = (rem << 2) | x[r - 2:r]
                trial = (root << 2) | 1
                with m.If(cand >= trial):
                    m.d.sync += [rem.eq(cand - trial), root.eq((root << 1) | 1)]
                with m.Else():
                    m.d.sync += [rem.eq(cand), root.eq(root << 1)]
                m.d.sync += [x.eq(x << 2), count.eq(count + 1)]
                with m.If(count == r // 2 - 1):
                    m.next = "DIVIDEND"
            with m.State("DIVIDEND"):
                m.d.sync += [
                    num.eq((1 << (shift + self.frac_bits)) + (root >> 1)),
                    drem.eq(0), quo.eq(0), count.eq(0),
                ]
                m.next = "DIVIDE"
            with m.State("DIVIDE"):
                # Restoring division, most significant quotient bit first.
                cand = (drem << 1) | num[nb - 1]
                with m.If(cand >= root):
                    m.d.sync += [drem.eq(cand - root), quo.eq((quo << 1) | 1)]
                with m.Else():
                    m.d.sync += [drem.eq(cand), quo.eq(quo << 1)]
                m.d.sync += [num.eq(num << 1), count.eq(count + 1)]
                with m.If(count == nb - 1):
                    m.next = "RESULT"
            with m.State("RESULT"):
                wide = Mux(root == 0, g_max, quo)
                m.d.sync += [self.g.eq(Mux(wide > g_max, g_max, wide)), self.done.eq(1)]
                m.next = "IDLE"
        return m
