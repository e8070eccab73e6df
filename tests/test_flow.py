"""The quantise flow's untrained design (:func:`quantize.flow.untrained_artifact`): the
network ``make rtl``, ``spinal-hw estimate`` and ``size`` measure without ``--artifact``."""

from __future__ import annotations

import numpy as np
import pytest

from quantize.flow import untrained_artifact
from spinal_hw.config import Config, NetworkConfig
from spinal_hw.errors import ConfigError

NET = NetworkConfig(d_in=5, hidden=6, blocks=1, integrator=3, d_out=2, timesteps=4)


def test_the_untrained_artifact_is_the_seeded_network_of_the_config():
    first = untrained_artifact(Config(network=NET))
    again = untrained_artifact(Config(network=NET))
    other = untrained_artifact(Config(network=NET), seed=1)
    assert [(layer.n_in, layer.n_out) for layer in first.layers] == [(5, 6), (6, 6), (6, 2)]
    assert all(np.array_equal(a.weight, b.weight) for a, b in zip(first.layers, again.layers,
                                                                  strict=True))
    assert not all(np.array_equal(a.weight, b.weight)
                   for a, b in zip(first.layers, other.layers, strict=True))


def test_a_network_left_to_the_checkpoint_is_one_line_naming_the_section():
    with pytest.raises(ConfigError, match=r"^section 'network' must give d_in, hidden, blocks, "
                                          r"integrator and d_out to estimate without --artifact$"):
        untrained_artifact(Config(network=NetworkConfig(d_in=5, timesteps=4)))
