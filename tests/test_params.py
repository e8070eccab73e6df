"""The hardware parameters' own checks and memory layout, pinned at their edges.

``HardwareParams._check`` refuses what the generator cannot build; the counts check is
pinned one bit either side: a residual spike count of ``count_bits`` bits is a signed PE
operand of ``input_bits`` bits when ``count_bits <= input_bits - 1``.
"""

from __future__ import annotations

import dataclasses

import pytest

from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.errors import ConfigError
from spinal_hw.params import HardwareParams

from .conftest import quantised


@pytest.fixture(scope="module")
def residual():
    """Three blocks of residual LayerNorm: counts of up to 4 spikes, ``count_bits`` 3."""
    net = NetworkConfig(d_in=6, hidden=8, blocks=3, integrator=5, d_out=2, timesteps=2,
                        residual=True, layer_norm=True)
    return quantised(net, 5)[1]


def _with(artifact, section, **fields):
    config = artifact.config
    config = dataclasses.replace(config, **{section: dataclasses.replace(
        getattr(config, section), **fields)})
    return dataclasses.replace(artifact, config=config)


def test_the_residual_network_has_counts_layers(residual):
    hw = HardwareParams.from_artifact(residual, ArrayConfig(columns=4))
    assert hw.counts_norm_layers and hw.count_bits == 3


def test_a_count_fits_an_operand_one_bit_wider_and_not_an_operand_as_wide(residual):
    HardwareParams.from_artifact(_with(residual, "numerics", input_bits=4), ArrayConfig())
    with pytest.raises(ConfigError) as info:
        HardwareParams.from_artifact(_with(residual, "numerics", input_bits=3), ArrayConfig())
    assert str(info.value) == ("numerics.input_bits (3) must hold a residual spike count of 3 "
                               "bits as a signed PE operand")


def test_without_counts_layers_the_operand_width_is_not_limited_by_counts():
    net = NetworkConfig(d_in=6, hidden=8, blocks=3, integrator=5, d_out=2, timesteps=2,
                        residual=False, layer_norm=True)
    artifact = quantised(net, 5)[1]
    hw = HardwareParams.from_artifact(_with(artifact, "numerics", input_bits=3), ArrayConfig())
    assert not hw.counts_norm_layers and hw.count_bits == 3


def test_persistent_state_is_refused_with_its_remedy(residual):
    with pytest.raises(ConfigError) as info:
        HardwareParams.from_artifact(_with(residual, "network", persistent_state=True))
    assert str(info.value) == ("network.persistent_state: the generator keeps no membrane "
                               "memory between inferences yet; set it to false")


def test_each_layers_memories_start_after_the_previous_layers(residual):
    hw = HardwareParams.from_artifact(residual, ArrayConfig(columns=3))
    w = c = g = 0
    assert len(hw.layers) > 3
    for layer in hw.layers:
        assert (layer.weight_base, layer.const_base, layer.gain_base) == (w, c, g)
        assert layer.tiles == -(-layer.n_out // 3)
        w += layer.tiles * layer.n_in
        c += layer.tiles
        g += layer.q.gain_table.size
    assert hw.weight_rows == w and hw.const_rows == c and g > 0
