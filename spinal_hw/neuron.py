"""Neuron unit: one column's LIF / leaky-integrator update, ``docs/numerics.md`` section 6."""

from __future__ import annotations

from collections.abc import Iterable

from amaranth import Module, Mux, Signal, signed, unsigned
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

__all__ = ["NeuronUnit", "rshift_round", "saturate"]


def rshift_round(m: Module, x, k, shifts: Iterable[int], name: str):
    """``floor(x / 2^k + 1/2)`` for a run-time shift ``k`` that takes one of the constants
    ``shifts`` (a ``k`` outside them is taken for the largest).

    The layers' shifts are known when the design is generated, and there are as many as
    layers at most: a select of the rounding constant, one adder and a select of the shifted
    sum cost a fraction of a barrel shifter over every shift up to the largest (ECP5: 147
    LUTs against 1,001 for a 47-bit product and the upstream shifts 0, 13, 15 and 16).
    """
    choices = sorted(set(shifts))
    half = Signal(unsigned(max(1, choices[-1])), name=f"{name}_half")
    rounded = x + half
    total = Signal(rounded.shape(), name=f"{name}_rounded")
    out = Signal(rounded.shape(), name=f"{name}_shifted")
    m.d.comb += total.eq(rounded)
    with m.Switch(k):
        for i, shift in enumerate(choices):
            with m.Default() if i == len(choices) - 1 else m.Case(shift):
                m.d.comb += [half.eq((1 << shift) >> 1), out.eq(total >> shift)]
    return out


def saturate(m: Module, value, bits: int, name: str):
    """Clamp ``value`` to a signed ``bits`` register; returns ``(clamped, hit)`` signals."""
    lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    out = Signal(signed(bits), name=f"{name}_sat")
    hit = Signal(name=f"{name}_hit")
    m.d.comb += [
        hit.eq((value > hi) | (value < lo)),
        out.eq(Mux(value > hi, hi, Mux(value < lo, lo, value))),
    ]
    return out, hit


class NeuronUnit(wiring.Component):
    """The per-neuron datapath of one column, fed one time step per cycle.

    Stages (one register each): ``D = N*A - S1*R`` (or ``A``) and the gain select;
    ``P = D * G``; ``z = sat(rshift_round(P, prod_shift) + bias)``, ``prod_shift`` one of the
    constants ``shifts`` (the layers'); then the recurrent
    update ``mem = sat(rshift_round(beta * mem, beta_frac_bits) + z - reset)``, ``spk = mem >
    threshold`` with ``reset = threshold`` when the previous membrane was above threshold
    (LIF) and 0 for the integrator.

    Ports
    -----
    valid, first : In(1)
        A time step enters; ``first`` marks ``t = 0`` (the membrane starts from zero).
    a : In(signed(acc_bits))
        The accumulator of this row and column.
    s1 : In(unsigned), g : In(unsigned(gain_bits))
        Spike count and gain of this time step (LayerNorm layers).
    n, rowsum, bias, beta, threshold, norm, lif, prod_shift : In
        Constants of the layer and neuron, stable while the layer's time steps flow.
    out_valid, mem, spk, sat_z, sat_mem : Out
        The updated membrane of the step that entered ``LATENCY`` cycles earlier.

    Latency ``LATENCY`` = 4 cycles; throughput one time step per cycle. ``rowsum`` and
    ``n`` are read in the cycle a step enters, ``bias`` :data:`BIAS_STAGE` cycles later,
    ``beta`` and ``threshold`` :data:`LEAK_STAGE` cycles later (what a unit shared by
    several columns must follow when its column changes).
    """

    LATENCY = 4
    #: Cycles after its entry that a step's stage 3 reads ``bias``.
    BIAS_STAGE = 2
    #: Cycles after its entry that a step's stage 4 reads ``beta`` and ``threshold``.
    LEAK_STAGE = 3

    def __init__(self, *, acc_bits: int, d_bits: int, p_bits: int, s1_bits: int,
                 n_bits: int, gain_bits: int, membrane_bits: int, beta_frac_bits: int,
                 shifts: Iterable[int]):
        self._acc, self._d, self._p = acc_bits, d_bits, p_bits
        self._mb, self._bf = membrane_bits, beta_frac_bits
        self._shifts = tuple(sorted(set(shifts)))
        max_shift = self._shifts[-1]
        super().__init__({
            "valid": In(1), "first": In(1),
            "a": In(signed(acc_bits)), "s1": In(unsigned(s1_bits)),
            "g": In(unsigned(gain_bits)),
            "n": In(unsigned(n_bits)), "rowsum": In(signed(acc_bits)),
            "bias": In(signed(membrane_bits)), "beta": In(unsigned(beta_frac_bits + 1)),
            "threshold": In(signed(membrane_bits)),
            "norm": In(1), "lif": In(1),
            "prod_shift": In(unsigned(max(1, max_shift.bit_length()))),
            "out_valid": Out(1), "mem": Out(signed(membrane_bits)), "spk": Out(1),
            "sat_z": Out(1), "sat_mem": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        mb = self._mb
        # Stage 1: LayerNorm numerator and gain select.
        v1, f1 = Signal(), Signal()
        d = Signal(signed(self._d))
        g1 = Signal(self.g.shape())
        m.d.sync += [
            v1.eq(self.valid), f1.eq(self.first),
            d.eq(Mux(self.norm, self.n * self.a - self.s1 * self.rowsum, self.a)),
            g1.eq(Mux(self.norm, self.g, 1)),
        ]
        # Stage 2: product.
        v2, f2 = Signal(), Signal()
        p = Signal(signed(self._p))
        m.d.sync += [v2.eq(v1), f2.eq(f1), p.eq(d * g1)]
        # Stage 3: product shift, bias, saturate.
        v3, f3 = Signal(), Signal()
        z = Signal(signed(mb))
        sat_z3 = Signal()
        z_sat, z_hit = saturate(m, rshift_round(m, p, self.prod_shift, self._shifts, "p")
                                + self.bias, mb, "z")
        m.d.sync += [v3.eq(v2), f3.eq(f2), z.eq(z_sat), sat_z3.eq(z_hit & v2)]
        # Stage 4: the recurrent membrane update (the only loop-carried stage).
        mem = Signal(signed(mb))
        prev = Mux(f3, 0, mem)
        leak = (self.beta * prev + (1 << (self._bf - 1))) >> self._bf
        reset = Mux(self.lif & (prev > self.threshold), self.threshold, 0)
        mem_sat, mem_hit = saturate(m, leak + z - reset, mb, "mem")
        with m.If(v3):
            m.d.sync += mem.eq(mem_sat)
        m.d.sync += [
            self.out_valid.eq(v3),
            self.sat_z.eq(sat_z3),
            self.sat_mem.eq(mem_hit & v3),
            self.spk.eq(self.lif & (mem_sat > self.threshold)),
        ]
        m.d.comb += self.mem.eq(mem)
        return m
