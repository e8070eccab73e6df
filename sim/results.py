"""What a simulator reads back from the RTL: the output words and counters of each inference.

This is the simulators' raw readout (input words in, output words out), below the common
:class:`quantize.backends.Result` that :mod:`sim.backends` makes of it (dequantised
actions, saturations summed over the batch, the input quantiser's clip count).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quantize.backends import SCALAR_COUNTERS

__all__ = ["COUNTERS", "RTLRun"]

#: The one-word counters of the accelerator, read after each inference (from the one
#: counter table, :data:`quantize.backends.COUNTER_TABLE`).
COUNTERS = SCALAR_COUNTERS


@dataclass
class RTLRun:
    """Per-inference outputs of the RTL.

    ``actions_int`` is ``[N, T, d_out]``; ``counters`` maps each name of :data:`COUNTERS` to
    ``[N]``, ``spike_counts`` to ``[N, spiking layers, T]`` and ``sat_current``,
    ``sat_membrane`` to ``[N, layers]``.
    """

    actions_int: np.ndarray
    counters: dict[str, np.ndarray] = field(default_factory=dict)
