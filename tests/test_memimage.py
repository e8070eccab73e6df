"""Memory images: packing round trips against the artifact's own arrays, the external
port's beats against the rows they split, and no Amaranth below the images."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from spinal_hw import memimage
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.params import HardwareParams

from .conftest import quantised


@pytest.fixture(scope="module")
def artifact():
    # Residual LayerNorm layers on counts and on spikes: gain tables and rowsums both used;
    # 7 neurons over 3 (or 6) columns leave a partial last tile.
    net = NetworkConfig(d_in=5, hidden=7, blocks=1, integrator=4, d_out=2, timesteps=2,
                        residual=True, layer_norm=True)
    return quantised(net, 11)[1]


@pytest.fixture(scope="module")
def hw(artifact):
    return HardwareParams.from_artifact(artifact, ArrayConfig(columns=3, external_bus_bits=5))


@pytest.mark.parametrize("bits", [1, 3, 8, 24])
def test_pack_and_unpack_are_inverse(bits):
    rng = np.random.default_rng(bits)
    lo, hi = -(1 << (bits - 1)), 1 << (bits - 1)
    values = [int(v) for v in rng.integers(lo, hi, 9)]
    word = memimage.pack(values, bits)
    assert 0 <= word < 1 << (9 * bits)
    assert memimage.unpack(word, bits, 9) == values
    assert memimage.unpack(memimage.pack([hi - 1, 0], bits), bits, 2, signed=False) == [hi - 1, 0]
    assert memimage.pack([-1], bits) == (1 << bits) - 1


def test_weight_rows_hold_every_weight_at_its_mapped_row_and_lane(hw):
    rows = memimage.weight_rows(hw)
    c, wb = hw.array.columns, hw.num.weight_bits
    assert len(rows) == hw.weight_rows
    for layer in hw.layers:
        w = layer.q.weight
        for tile in range(layer.tiles):
            for j in range(layer.n_in):
                lanes = memimage.unpack(rows[layer.weight_base + tile * layer.n_in + j], wb, c)
                neurons = range(tile * c, min((tile + 1) * c, layer.n_out))
                assert lanes[:len(neurons)] == [int(w[n, j]) for n in neurons]
                assert not any(lanes[len(neurons):])


def test_weight_beats_reassemble_the_rows_low_bits_first(hw):
    beats = memimage.weight_beats(hw)
    B, bus = hw.beats_per_row, hw.array.external_bus_bits
    assert B > 1 and len(beats) == hw.weight_rows * B
    assert all(0 <= b < 1 << bus for b in beats)
    rows = [sum(beats[r * B + k] << (k * bus) for k in range(B)) for r in range(hw.weight_rows)]
    assert rows == memimage.weight_rows(hw)


@pytest.mark.parametrize("share", [1, 2, 3])
def test_const_rows_hold_each_neuron_at_its_units_lane_and_columns_row(artifact, share):
    """A unit's constants sit in its own lane, one row per column it serves; the
    write-back's ``out_bias``, a row per tile."""
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=6, neuron_share=share))
    fields = memimage.const_fields(hw)
    assert fields["rowsum"] == hw.acc_bits and fields["beta"] == hw.num.beta_frac_bits + 1
    c = hw.array.columns
    for name, bits in fields.items():
        unit = name in memimage.UNIT_FIELDS
        lanes, per_tile = (c // share, share) if unit else (c, 1)
        rows = memimage.const_rows(hw, name, bits)
        assert len(rows) == memimage.const_depth(hw, name) == hw.const_rows * per_tile
        assert memimage.const_lanes(hw, name) == lanes
        for layer in hw.layers:
            values = getattr(layer.q, name)
            values = values if values.size else np.zeros(layer.n_out, dtype=np.int64)
            got = {}
            for tile in range(layer.tiles):
                for k in range(per_tile):
                    row = rows[(layer.const_base + tile) * per_tile + k]
                    for u, v in enumerate(memimage.unpack(row, bits, lanes,
                                                          signed=name != "beta")):
                        got[tile * c + u * per_tile + k] = v
            assert sorted(got) == list(range(layer.tiles * c))
            assert [got[n] for n in range(layer.n_out)] == [int(v) for v in values], name
            assert not any(got[n] for n in range(layer.n_out, layer.tiles * c))


def test_gain_rows_follow_the_layers_gain_bases(hw):
    rows = memimage.gain_rows(hw)
    tabled = [layer for layer in hw.layers if layer.q.gain_table.size]
    assert tabled
    for layer in tabled:
        table = layer.q.gain_table
        assert rows[layer.gain_base:layer.gain_base + table.size] == [int(g) for g in table]
    assert len(rows) == sum(layer.q.gain_table.size for layer in hw.layers)


def test_images_import_no_amaranth():
    code = ("import sys, spinal_hw.memimage; "
            "print(any(m.startswith('amaranth') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_memories_list_every_image_in_select_order_with_its_shape(hw):
    mems = memimage.memories(hw)
    assert [m.name for m in mems] == ["weights", *(f"c_{n}" for n in memimage.const_fields(hw)),
                                      "gains"]
    assert [m.file for m in mems] == [f"mem/{m.name}.hex" for m in mems]
    assert list(mems[0].rows) == memimage.weight_rows(hw)
    assert list(mems[-1].rows) == memimage.gain_rows(hw)
    for m in mems:
        assert len(m.rows) == m.depth and all(0 <= r < 1 << m.width for r in m.rows)
    shapes = memimage.memories(hw, rows=False)
    assert [(m.name, m.width, m.depth) for m in shapes] == [(m.name, m.width, m.depth)
                                                             for m in mems]
    assert all(m.rows == () for m in shapes)


def test_hex_text_and_parse_hex_are_inverse_and_parse_names_a_bad_line(hw):
    for m in memimage.memories(hw):
        text = memimage.hex_text(m.rows, m.width)
        assert len(text.splitlines()) == m.depth
        assert all(len(line) == -(-m.width // 4) for line in text.splitlines())
        assert memimage.parse_hex(text, m.width, m.file) == list(m.rows)
    with pytest.raises(ValueError, match=r"mem/x.hex: line 2 is not a hex row: 'zz'"):
        memimage.parse_hex("0f\nzz\n", 8, "mem/x.hex")
    with pytest.raises(ValueError, match=r"line 1 is wider than the memory's 4 bits"):
        memimage.parse_hex("1f\n", 4, "mem/x.hex")
