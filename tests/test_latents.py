"""Synthetic latents: deterministic per seed, unit-variance features with a shared
per-sequence component (the correlation of one window's tokens)."""

from __future__ import annotations

import numpy as np

from quantize.latents import synthetic_latents


def test_synthetic_latents_are_float32_of_the_asked_shape_and_fixed_by_the_seed():
    x = synthetic_latents(3, 4, 5, seed=7)
    assert x.shape == (3, 4, 5) and x.dtype == np.float32
    np.testing.assert_array_equal(x, synthetic_latents(3, 4, 5, seed=7))
    assert not np.array_equal(x, synthetic_latents(3, 4, 5, seed=8))


def test_tokens_of_one_sequence_share_a_component_and_features_have_unit_variance():
    x = synthetic_latents(400, 8, 16, seed=0).astype(np.float64)
    # 0.6 shared + 0.8 own: variance 0.36 + 0.64 = 1, and two tokens of one sequence
    # correlate by 0.36 while tokens of different sequences do not.
    assert abs(x.var() - 1.0) < 0.03
    within = np.mean(x[:, 0] * x[:, 1])
    across = np.mean(x[:-1, 0] * x[1:, 1])
    assert abs(within - 0.36) < 0.04 and abs(across) < 0.04
