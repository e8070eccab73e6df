"""The quantiser's scales and range checks against oracles of their own, at their edges.

The input scale is recomputed here with numpy straight from ``docs/numerics.md`` section 7,
step 1 (not read back from the artifact), so a scale that maps the clip value to 126 instead of
127 shows; the membrane-word range check is pinned one LSB either side of each rail.

(These live apart from ``tests/test_quantizer.py`` only because that file had uncommitted
work of another engineer when they were written.)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quantize.golden import GoldenModel
from quantize.latents import synthetic_latents
from quantize.quantizer import _to_membrane, quantize_model
from quantize.spinal import build_model
from spinal_hw.config import Config, NetworkConfig
from spinal_hw.errors import QuantizationError


def _artifact(layer_norm: bool, percentile: float | None = None, input_bits: int = 8):
    net = NetworkConfig(d_in=7, hidden=9, blocks=1, integrator=5, d_out=2, timesteps=4,
                        layer_norm=layer_norm)
    config = Config(network=net)
    changes = {"input_bits": input_bits}
    if percentile is not None:
        changes["input_clip_percentile"] = percentile
    config = dataclasses.replace(config, numerics=dataclasses.replace(config.numerics,
                                                                      **changes))
    calib = synthetic_latents(50, net.timesteps, net.d_in, 3)
    return quantize_model(build_model(net, 1), config, calib), calib


def _clip_by_definition(calib: np.ndarray, layer_norm: bool, percentile: float) -> float:
    """Section 7 step 1: ``percentile(|x_hat|)`` over every calibration element, with
    ``x_hat = (x - mean) / sqrt(var + eps)`` over the ``d_in`` features of each token
    (population variance, ``eps = 1e-5``), or ``x`` itself without LayerNorm."""
    x = np.asarray(calib, dtype=np.float64)
    if layer_norm:
        centred = x - x.mean(axis=-1, keepdims=True)
        x = centred / np.sqrt((centred ** 2).mean(axis=-1, keepdims=True) + 1e-5)
    return float(np.percentile(np.abs(x).reshape(-1), percentile))


@pytest.mark.parametrize("layer_norm", [False, True])
@pytest.mark.parametrize("input_bits", [8, 5])
def test_input_scale_maps_the_calibration_percentile_to_the_largest_word(layer_norm,
                                                                         input_bits):
    artifact, calib = _artifact(layer_norm, input_bits=input_bits)
    clip = _clip_by_definition(calib, layer_norm, 99.99)
    largest = 2 ** (input_bits - 1) - 1
    assert artifact.input_scale == pytest.approx(clip / largest, rel=1e-12)
    assert artifact.provenance["input_clip_value"] == pytest.approx(clip, rel=1e-12)


def test_the_clip_value_is_word_127_and_only_values_beyond_the_rails_are_counted():
    # Without LayerNorm x_hat is the latent itself, so words can be placed exactly.
    artifact, calib = _artifact(False)
    lsb = _clip_by_definition(calib, False, 99.99) / 127
    golden = GoldenModel(artifact)
    # In LSBs: the clip value itself, just under half an LSB above it, just past half an
    # LSB (rounds to 128: clipped), the bottom word -128, just above half an LSB below it
    # (rounds to -128), and just past that (rounds to -129: clipped).
    multiples = np.array([127.0, 127.4, 127.6, -128.0, -128.4, -128.6, 0.0])
    latents = np.zeros((1, 4, 7))
    latents[0, 0] = multiples * lsb
    xq, clipped = golden.quantize_input(latents)
    assert xq[0, 0].tolist() == [127, 127, 127, -128, -128, -128, 0]
    assert clipped == 2


def test_with_the_hundredth_percentile_the_largest_calibration_element_is_word_127():
    artifact, calib = _artifact(True, percentile=100.0)
    xq, clipped = GoldenModel(artifact).quantize_input(calib)
    assert clipped == 0
    assert int(np.abs(xq).max()) == 127


@pytest.mark.parametrize("bits", [24, 16])
@pytest.mark.parametrize("name", ["bias", "threshold", "out_bias"])
def test_membrane_words_are_accepted_up_to_each_rail_and_refused_one_lsb_beyond(bits, name):
    lo, hi = -(2 ** (bits - 1)), 2 ** (bits - 1) - 1
    # Exactly the rails, and values that round (half up) onto them, are accepted.
    for value, word in [(hi, hi), (hi + 0.49, hi), (lo, lo), (lo - 0.5, lo)]:
        assert _to_membrane(np.array([1.0, value]), bits, "lif_in", name).tolist() == \
            [1, word]
    # One LSB beyond either rail, directly or by rounding, is refused and named.
    for value, word in [(hi + 1, hi + 1), (hi + 0.5, hi + 1), (lo - 1, lo - 1),
                        (lo - 0.51, lo - 1)]:
        with pytest.raises(QuantizationError, match=rf"neuron 1\) needs {word} membrane LSBs, "
                                                    rf"outside the {bits}-bit range"):
            _to_membrane(np.array([1.0, value]), bits, "lif_in", name)
