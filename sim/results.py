"""What every RTL backend returns: the actions and event counters of each inference."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["COUNTERS", "RTLRun"]

#: Scalar event counters of the accelerator, read after each inference.
COUNTERS = ("cycles", "weight_reads", "accumulates", "skipped_inputs", "sat_output")


@dataclass
class RTLRun:
    """Per-inference outputs of the RTL.

    ``actions_int`` is ``[N, T, d_out]``; ``counters`` maps each name of :data:`COUNTERS` to
    ``[N]``, ``spike_counts`` to ``[N, spiking layers, T]`` and ``sat_current``,
    ``sat_membrane`` to ``[N, layers]``.
    """

    actions_int: np.ndarray
    counters: dict[str, np.ndarray] = field(default_factory=dict)
