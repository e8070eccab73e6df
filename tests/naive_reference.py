"""A second, deliberately naive integer reference of the datapath, for tests only.

Written straight from ``docs/numerics.md`` (section 6, "Order of operations", with the rules of
sections 4 and 5), not from ``quantize/golden.py``: plain Python integers, one batch element,
one step and one neuron at a time, no numpy arithmetic, no helper from ``quantize/fixed.py``.
It is slow on purpose and only meant for small networks. Where it and the golden model
disagree, one of them departs from the contract.

The artifact is read only for its stored words (``weight``, ``bias``, ``beta``, ``threshold``,
``gain_table``, ``out_bias``) and the per-layer constants of the manifest (``kind``,
``source``, ``norm``, ``n_in``, ``n_out``, ``gain_shift``, ``prod_shift``, ``eps_int``).
The rowsum ``R_i`` is recomputed from its definition (section 2.2) instead of read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["NaiveLayer", "NaiveResult", "naive_gain", "naive_infer", "naive_run",
           "rshift_round", "sat"]


def sat(x: int, bits: int) -> tuple[int, bool]:
    """``sat_b(x)`` of section 1: clamp to ``[-2^(b-1), 2^(b-1) - 1]``; and whether it
    clamped."""
    lo, hi = -(2 ** (bits - 1)), 2 ** (bits - 1) - 1
    if x < lo:
        return lo, True
    if x > hi:
        return hi, True
    return x, False


def rshift_round(x: int, k: int) -> int:
    """Section 4.1: ``floor(x / 2^k + 1/2)`` for ``k >= 1``, ``x`` for ``k == 0``."""
    if k == 0:
        return x
    return (x + 2 ** (k - 1)) // 2 ** k


def naive_gain(v: int, *, gain_shift: int, frac_bits: int, eps_int: int, gain_bits: int) -> int:
    """Section 4.3: ``q = isqrt(V 4^F + E)``; ``G = 2^gb - 1`` when ``q == 0``, else
    ``min(2^gb - 1, (2^(gain_shift + F) + (q >> 1)) // q)``."""
    g_max = 2 ** gain_bits - 1
    q = math.isqrt(v * 4 ** frac_bits + eps_int)
    if q == 0:
        return g_max
    return min(g_max, (2 ** (gain_shift + frac_bits) + q // 2) // q)


@dataclass
class NaiveLayer:
    """One layer's trace, nested Python lists ``[batch][step][neuron]``."""

    name: str
    mem: list = field(default_factory=list)
    spk: list | None = None
    sat_z: int = 0
    sat_mem: int = 0


@dataclass
class NaiveResult:
    """``actions_int[batch][step][action]``, the layers in network order, ``sat_out``."""

    actions_int: list
    layers: list[NaiveLayer]
    sat_out: int


def _ints(array) -> list:
    """A stored word array as nested Python ints."""
    return [int(v) for v in array.reshape(-1).tolist()] if array.ndim == 1 else \
        [_ints(row) for row in array]


def naive_run(artifact, xq) -> NaiveResult:
    """Run input words ``xq[B][T][d_in]`` through ``artifact`` by section 6, line by line.

    Every membrane starts at 0 for each batch element, unless the network has
    ``persistent_state``: then the batch elements are consecutive inferences and each starts
    from the previous one's last membranes (section 6, line 0 and notes).
    """
    num = artifact.config.numerics
    net = artifact.config.network
    mb, bf, gb, frac = (num.membrane_bits, num.beta_frac_bits, num.gain_bits,
                        num.rsqrt_frac_bits)
    layers = artifact.layers
    words = []
    for layer in layers:
        w = _ints(layer.weight)
        words.append({
            "W": w,
            "R": [sum(row) for row in w],                       # R_i = sum_j Wq_ij
            "C": _ints(layer.bias),
            "beta": _ints(layer.beta),
            "thr": _ints(layer.threshold) if layer.kind == "lif" else None,
            "table": _ints(layer.gain_table) if layer.norm and layer.source == "spikes"
            else None,
        })
    out_bias = _ints(layers[-1].out_bias)
    traces = [NaiveLayer(layer.name, spk=[] if layer.kind == "lif" else None)
              for layer in layers]
    actions_all, sat_out = [], 0
    state = [[0] * layer.n_out for layer in layers]
    for sample in xq.tolist() if hasattr(xq, "tolist") else xq:
        steps = len(sample)
        if not net.persistent_state:
            state = [[0] * layer.n_out for layer in layers]
        y = [[int(v) for v in row] for row in sample]                # line 1
        stream = None
        for k, layer in enumerate(layers):                           # line 2
            p = words[k]
            n = layer.n_in                                           # line 3
            z = [[0] * layer.n_out for _ in range(steps)]
            for t in range(steps):                                   # line 4
                if layer.norm:
                    s1 = 0
                    for j in range(n):
                        s1 += y[t][j]                                # line 7
                    if layer.source == "spikes":
                        g = p["table"][s1]                           # line 8
                    else:
                        s2 = 0
                        for j in range(n):
                            s2 += y[t][j] * y[t][j]                  # line 9
                        g = naive_gain(n * s2 - s1 * s1, gain_shift=layer.gain_shift,
                                       frac_bits=frac, eps_int=layer.eps_int,
                                       gain_bits=gb)                 # line 10
                for i in range(layer.n_out):
                    a = 0
                    for j in range(n):
                        a += p["W"][i][j] * y[t][j]                  # line 5
                    if layer.norm:
                        d = n * a - s1 * p["R"][i]                   # line 11
                        prod = d * g                                 # line 12
                    else:
                        prod = a                                     # line 13
                    z[t][i], clamped = sat(rshift_round(prod, layer.prod_shift) + p["C"][i],
                                           mb)                       # line 14
                    traces[k].sat_z += clamped
            mem = state[k]
            mems, spks = [], []
            for t in range(steps):                                   # line 15
                row_mem, row_spk = [], []
                for i in range(layer.n_out):
                    m = mem[i]                                       # line 16
                    leak = rshift_round(p["beta"][i] * m, bf)        # line 17
                    reset = 0
                    if layer.kind == "lif" and m > p["thr"][i]:
                        reset = p["thr"][i]                          # line 18
                    mem[i], clamped = sat(leak + z[t][i] - reset, mb)  # line 19
                    traces[k].sat_mem += clamped
                    row_mem.append(mem[i])                           # line 20
                    if layer.kind == "lif":
                        row_spk.append(1 if mem[i] > p["thr"][i] else 0)  # line 21
                mems.append(row_mem)
                spks.append(row_spk)
            traces[k].mem.append(mems)
            if layer.kind == "lif":                                  # line 22
                traces[k].spk.append(spks)
                if net.residual and k > 0:
                    stream = [[stream[t][j] + spks[t][j] for j in range(layer.n_out)]
                              for t in range(steps)]                 # line 23
                else:
                    stream = spks
                y = stream                                           # line 24
        actions = []
        for t in range(steps):                                       # line 25
            row = []
            for i in range(layers[-1].n_out):
                value, clamped = sat(traces[-1].mem[-1][t][i] + out_bias[i], mb)
                sat_out += clamped
                row.append(value)
            actions.append(row)
        actions_all.append(actions)
    return NaiveResult(actions_all, traces, sat_out)


def naive_infer(artifact, latents):
    """``(actions_int [n, T, d_out], spike_counts [n, spiking layers, T])`` as numpy arrays for
    float ``latents``, quantised by the one host-side rule every backend shares
    (``GoldenModel.quantize_input``, docs/numerics.md section 1) and run by
    :func:`naive_run`."""
    import numpy as np

    from quantize.golden import GoldenModel

    xq, _ = GoldenModel(artifact).quantize_input(latents)
    ref = naive_run(artifact, xq)
    counts = [[[sum(row) for row in sample] for sample in layer.spk]
              for layer in ref.layers if layer.spk is not None]
    return np.array(ref.actions_int, dtype=np.int64), \
        np.array(counts, dtype=np.int64).transpose(1, 0, 2)
