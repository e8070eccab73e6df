"""The torch emulation (``quantize/emulate.py``) on its own: what the golden comparison of
tests/test_golden.py does not reach."""

from __future__ import annotations

import pytest
import torch

from quantize.emulate import EmulatedSpinalSNN
from quantize.golden import GoldenModel
from quantize.latents import synthetic_latents
from spinal_hw.config import NetworkConfig

from .conftest import quantised


def test_a_state_of_another_number_of_layers_is_refused():
    # One membrane per layer: a state list one short (or one long) is a caller's slip, not
    # a network to run with a layer left at zero.
    net = NetworkConfig(d_in=5, hidden=7, blocks=1, integrator=4, d_out=2, timesteps=2,
                        persistent_state=True)
    _, artifact = quantised(net, 4)
    xq, _ = GoldenModel(artifact).quantize_input(synthetic_latents(1, 2, 5, 0))
    emu = EmulatedSpinalSNN(artifact)
    state = emu(torch.from_numpy(xq))["state"]
    assert len(state) == len(artifact.layers) == 3
    for bad in (state[:-1], [*state, state[-1]]):
        with pytest.raises(ValueError, match="zip"):
            emu(torch.from_numpy(xq), bad)
