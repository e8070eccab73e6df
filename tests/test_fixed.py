"""Fixed-point primitives: the rounding, saturation and gain rules of the contract."""

from __future__ import annotations

import math

import numpy as np

from quantize.fixed import gain, gain_shift_for, round_half_up, rshift_round, rsqrt_eps, saturate


def test_rshift_round_is_floor_of_half_up():
    x = np.arange(-40, 41, dtype=np.int64)
    for k in range(0, 5):
        expected = np.floor(x / 2.0 ** k + 0.5).astype(np.int64)
        assert np.array_equal(rshift_round(x, k), expected)
    assert rshift_round(np.array([-3, -2, -1, 1, 2, 3]), 1).tolist() == [-1, -1, 0, 1, 1, 2]


def test_saturate_counts_every_clamped_value():
    values, clamped = saturate(np.array([-200, -128, 0, 127, 128, 999]), 8)
    assert values.tolist() == [-128, -128, 0, 127, 127, 127]
    assert clamped == 3


def test_round_half_up_on_ties():
    assert round_half_up(np.array([-1.5, -0.5, 0.5, 1.5, 2.49])).tolist() == [-1, 0, 1, 2, 2]


def test_gain_matches_inverse_sqrt_and_fits_its_width():
    n, frac, bits, eps = 128, 8, 16, 1e-5
    e = rsqrt_eps(n, eps, frac)
    shift = gain_shift_for(n, frac_bits=frac, eps_int=e, bits=bits)
    c = np.arange(1, n)
    v = c * (n - c)
    g = gain(v, shift=shift, frac_bits=frac, eps_int=e, bits=bits)
    ideal = 2.0 ** shift / np.sqrt(v + eps * n * n)
    assert np.all(np.abs(g - ideal) <= 1.0 + ideal * 2.0 ** -frac)
    assert g.max() <= 2 ** bits - 1
    # The shift is the largest that fits: one more would overflow at the smallest V.
    g_next = gain(np.array([n - 1]), shift=shift + 1, frac_bits=frac, eps_int=e, bits=bits + 4)
    assert g_next[0] > 2 ** bits - 1
    assert np.array_equal(g, g[::-1]), "V = c (N - c) is symmetric around N / 2"


def test_gain_is_exact_integer_function():
    for v in [0, 1, 2, 7, 1535, 589_824, 10 ** 9]:
        q = math.isqrt((v << 16) + 24)
        expected = 65535 if q == 0 else min(65535, ((1 << 20) + q // 2) // q)
        assert gain(np.array([v]), shift=12, frac_bits=8, eps_int=24, bits=16)[0] == expected


def test_gain_at_zero_variance_saturates():
    assert gain(np.array([0]), shift=4, frac_bits=0, eps_int=0, bits=8)[0] == 255
