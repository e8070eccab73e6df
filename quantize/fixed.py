"""Fixed-point primitives of the numerics contract (``docs/numerics.md``), in numpy int64.

Each function here is one rule of the contract; the golden model is built only from them,
and the RTL implements the same rules. All values are ``np.int64``. No intermediate exceeds
53 bits (so that the float64 emulation is exact too): the config bounds the leak product
``beta * mem`` and the quantiser checks ``D * G`` and the gain's square-root argument.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "gain",
    "gain_shift_for",
    "out_of_range",
    "round_half_up",
    "rshift_round",
    "rsqrt_eps",
    "saturate",
    "signed_range",
    "symmetric_scale",
]


def signed_range(bits: int) -> tuple[int, int]:
    """Two's-complement range of a ``bits``-wide register."""
    return -(1 << (bits - 1)), (1 << (bits - 1)) - 1


def symmetric_scale(max_abs: np.ndarray | float, bits: int) -> np.ndarray:
    """Scale of a symmetric signed ``bits``-wide format: ``max_abs`` maps to the largest
    word ``2^(bits-1) - 1`` (docs/numerics.md section 7); 1.0 where ``max_abs`` is 0."""
    m = np.asarray(max_abs, dtype=np.float64)
    return np.where(m > 0, m / signed_range(bits)[1], 1.0)


def rshift_round(x: np.ndarray, k: int) -> np.ndarray:
    """Arithmetic right shift by ``k`` rounding half up: ``floor(x / 2^k + 1/2)``.

    ``k == 0`` is the identity. This is the only rounding rule in the datapath.
    """
    x = np.asarray(x, dtype=np.int64)
    if k == 0:
        return x
    return (x + np.int64(1 << (k - 1))) >> np.int64(k)


def out_of_range(x: np.ndarray, bits: int) -> np.ndarray:
    """Where ``x`` does not fit a signed ``bits``-wide register (what :func:`saturate`
    clamps)."""
    lo, hi = signed_range(bits)
    x = np.asarray(x, dtype=np.int64)
    return (x < lo) | (x > hi)


def saturate(x: np.ndarray, bits: int) -> tuple[np.ndarray, int]:
    """Clamp to a signed ``bits``-wide register; returns ``(value, number clamped)``."""
    lo, hi = signed_range(bits)
    x = np.asarray(x, dtype=np.int64)
    return np.clip(x, lo, hi), int(np.count_nonzero(out_of_range(x, bits)))


def round_half_up(x: np.ndarray) -> np.ndarray:
    """Float to nearest integer, halves up (the host-side rule for quantising values)."""
    return np.floor(np.asarray(x, dtype=np.float64) + 0.5).astype(np.int64)


def rsqrt_eps(n: int, eps: float, frac_bits: int) -> int:
    """The integer ``E = round_half_up(eps * N^2 * 4^F)`` added under the square root."""
    return int(round_half_up(eps * n * n * 4.0 ** frac_bits))


def gain(v: np.ndarray, *, shift: int, frac_bits: int, eps_int: int, bits: int) -> np.ndarray:
    """LayerNorm gain ``G(V) ~= 2^shift / sqrt(V + eps N^2)`` in integers.

    ``V = N * S2 - S1^2 = N^2 var`` is exact for integer inputs. With ``F = frac_bits``::

        q = isqrt(V * 4^F + E)
        G = min(2^bits - 1, (2^(shift + F) + q // 2) // q)      (G = 2^bits - 1 when q = 0)

    ``isqrt`` is the exact integer floor square root. Only ``V == 0`` can make ``q`` zero or
    ``G`` saturate, and then the LayerNorm numerator ``D`` is exactly zero.
    """
    v = np.asarray(v, dtype=np.int64)
    g_max = (1 << bits) - 1
    num = 1 << (shift + frac_bits)
    out = np.empty(v.shape, dtype=np.int64)
    flat_v, flat_o = v.reshape(-1), out.reshape(-1)
    values, inverse = np.unique(flat_v, return_inverse=True)
    table = np.empty(values.shape, dtype=np.int64)
    for i, val in enumerate(values.tolist()):
        q = math.isqrt((val << (2 * frac_bits)) + eps_int)
        table[i] = g_max if q == 0 else min(g_max, (num + (q >> 1)) // q)
    flat_o[:] = table[inverse]
    return out


def gain_shift_for(n: int, *, frac_bits: int, eps_int: int, bits: int) -> int:
    """Largest ``shift`` whose gain at the smallest non-zero ``V`` (``N - 1``) fits ``bits``.

    For ``N == 1`` every ``V`` is zero (a LayerNorm over one element outputs its bias), so
    the gain is never used and the shift is 0.
    """
    if n == 1:
        return 0
    q = math.isqrt(((n - 1) << (2 * frac_bits)) + eps_int)
    g_max = (1 << bits) - 1
    shift = 0
    while ((1 << (shift + 1 + frac_bits)) + (q >> 1)) // q <= g_max:
        shift += 1
    return shift
