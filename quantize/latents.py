"""Synthetic latent token sequences, for calibration and tests when no recording is given."""

from __future__ import annotations

import numpy as np

__all__ = ["synthetic_latents"]


def synthetic_latents(n: int, steps: int, d_in: int, seed: int) -> np.ndarray:
    """``[n, steps, d_in]`` float32 latents.

    The input LayerNorm makes the datapath blind to each token's mean and scale, so tokens
    are drawn with unit-variance features that share a per-sequence component (tokens of
    one window are correlated, as the Q-Former tokens of one frame are).
    """
    rng = np.random.default_rng(seed)
    shared = rng.standard_normal((n, 1, d_in))
    own = rng.standard_normal((n, steps, d_in))
    return (0.6 * shared + 0.8 * own).astype(np.float32)
