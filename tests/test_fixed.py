"""Fixed-point primitives: the rounding, saturation and gain rules of the contract."""

from __future__ import annotations

import math

import numpy as np

from quantize.fixed import (
    gain,
    gain_shift_for,
    round_half_up,
    rshift_round,
    rsqrt_eps,
    saturate,
    symmetric_scale,
)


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


def test_gain_shift_keeps_a_quotient_that_rounds_down_onto_the_largest_gain():
    # N = 21, F = 1, E = 1, 3 bits (G <= 7): q = isqrt(20 x 4 + 1) = 9. At shift 5 the gain of
    # V = N - 1 is (2^6 + 4) // 9 = 68 // 9 = 7 (68 / 9 = 7.56 before the floor): it fits,
    # so 5 is taken; at 6 it is 132 // 9 = 14, which does not.
    assert gain_shift_for(21, frac_bits=1, eps_int=1, bits=3) == 5
    assert gain(np.array([20]), shift=5, frac_bits=1, eps_int=1, bits=3).tolist() == [7]
    assert gain(np.array([20]), shift=6, frac_bits=1, eps_int=1, bits=8).tolist() == [14]


def test_gain_shift_of_a_single_input_is_zero():
    # N = 1: every V is 0, the gain is never used (its docstring), whatever the format.
    for frac, e, bits in [(8, 0, 16), (0, 0, 4), (3, 5, 9)]:
        assert gain_shift_for(1, frac_bits=frac, eps_int=e, bits=bits) == 0


def test_symmetric_scale_maps_the_largest_magnitude_to_the_top_word():
    # section 7: scale = max_abs / (2^(b-1) - 1), 1.0 for an all-zero row
    assert symmetric_scale(np.array([0.0, 127.0, 254.0, 1.0]), 8).tolist() == \
        [1.0, 1.0, 2.0, 1 / 127]
    assert symmetric_scale(7.0, 4) == 1.0 and symmetric_scale(0.0, 4) == 1.0
    # float32 magnitudes (torch weights) are divided in float64
    m = np.array([0.1, 3.3], dtype=np.float32)
    got = symmetric_scale(m, 8)
    assert got.dtype == np.float64
    assert got.tolist() == [float(m[0]) / 127, float(m[1]) / 127]


def test_the_integer_helpers_give_int64_whatever_integers_they_are_given():
    # The contract's words are np.int64 (module docstring): narrower integer inputs are
    # widened, so that no later sum wraps at 32 bits.
    x = np.array([2 ** 30, -(2 ** 30), 5], dtype=np.int32)
    for k in (0, 1, 3):
        out = rshift_round(x, k)
        assert out.dtype == np.int64, k
    assert (rshift_round(x, 0) + rshift_round(x, 0)).tolist() == [2 ** 31, -(2 ** 31), 10]
    assert saturate(x, 40)[0].dtype == np.int64
    g = gain(np.array([0, 9], dtype=np.int32), shift=4, frac_bits=0, eps_int=0, bits=8)
    # V = 9: q = 3, G = (2^4 + 1) // 3 = 5; V = 0: q = 0, G = 2^8 - 1
    assert g.dtype == np.int64 and g.tolist() == [255, 5]


def test_gain_shift_is_taken_at_v_of_n_minus_one_rounding_half_up():
    # N = 3, F = 0, E = 1, 3 bits: q = isqrt(2 + 1) = 1, G = 2^shift: 4 fits 7, 8 does not.
    assert gain_shift_for(3, frac_bits=0, eps_int=1, bits=3) == 2
    # N = 5, F = 0, E = 0, 3 bits: q = isqrt(4) = 2; (2^3 + 1) // 2 = 4 fits, (2^4 + 1) // 2
    # = 8 does not.
    assert gain_shift_for(5, frac_bits=0, eps_int=0, bits=3) == 3
    # N = 82, F = 0, E = 0, 2 bits: q = isqrt(81) = 9; (2^4 + 4) // 9 = 2 fits 3, and at
    # shift 5 2^5 / 9 = 3.56 rounds half up to (32 + 4) // 9 = 4, which does not.
    assert gain_shift_for(82, frac_bits=0, eps_int=0, bits=2) == 4
    assert gain(np.array([81]), shift=4, frac_bits=0, eps_int=0, bits=2).tolist() == [2]


def test_round_half_up_works_in_float64_for_float32_input():
    # The float32 just below 1/2 plus 1/2 rounds to 1.0 in float32 (a tie, to even); in
    # float64 it stays below 1 and floors to 0.
    below_half = np.nextafter(np.float32(0.5), np.float32(0))
    assert np.float32(below_half + np.float32(0.5)) == 1.0
    assert round_half_up(np.array([below_half, -below_half])).tolist() == [0, 0]
    assert round_half_up(np.array([below_half])).dtype == np.int64
