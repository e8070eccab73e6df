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


def test_planes_follow_each_layers_source_only_with_bit_serial_pes(residual):
    # input_bits 8 for the input words, count_bits 3 for counts of up to 4, one per spike.
    mult = HardwareParams.from_artifact(residual, ArrayConfig(columns=4))
    bs = HardwareParams.from_artifact(residual, ArrayConfig(columns=4, pe="bit_serial"))
    assert not mult.bit_serial and bs.bit_serial
    by_source = {"input": 8, "counts": 3, "spikes": 1}
    assert {layer.q.source for layer in bs.layers} == set(by_source)
    for layer in bs.layers:
        assert bs.planes(layer) == by_source[layer.q.source], layer.q.name
        assert mult.planes(layer) == 1, layer.q.name
    assert (bs.max_planes, mult.max_planes) == (8, 1)
    # Weights of weight_bits, shifted by up to max_planes - 1 and negated: one more bit.
    assert bs.num.weight_bits == 8
    assert (bs.array_weight_bits, mult.array_weight_bits) == (16, 8)
    # A narrower input word: the counts' planes bound the shift (4 input planes, 3 count).
    narrow = HardwareParams.from_artifact(_with(residual, "numerics", input_bits=4),
                                          ArrayConfig(pe="bit_serial"))
    assert narrow.planes(narrow.layers[0]) == 4 and narrow.max_planes == 4
    assert narrow.array_weight_bits == 12


def test_without_residual_counts_the_bit_serial_planes_are_the_input_words_and_spikes():
    net = NetworkConfig(d_in=6, hidden=8, blocks=3, integrator=5, d_out=2, timesteps=2,
                        residual=False, layer_norm=True)
    artifact = _with(quantised(net, 5)[1], "numerics", input_bits=3, weight_bits=5)
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(pe="bit_serial"))
    assert {hw.planes(layer) for layer in hw.layers[1:]} == {1}
    assert hw.planes(hw.layers[0]) == hw.max_planes == 3
    assert hw.array_weight_bits == 5 + 3
