"""Every accelerator backend behind the one interface gives what its underlying runner gives;
an unknown name is refused."""

from __future__ import annotations

import numpy as np
import pytest

from neurovla_host.accelerators import make_accelerator
from neurovla_host.latents import synthetic_latents
from quantize.backends import run_backend
from quantize.golden import GoldenModel
from spinal_hw.cycle_model import expected_counters
from spinal_hw.errors import InputError
from spinal_hw.params import HardwareParams

from .test_runtime import setup  # noqa: F401  (the module fixture: config, policy, artifact)


@pytest.mark.parametrize("name", ["float", "emulation", "golden"])
def test_numerical_backends_equal_run_backend(setup, name):  # noqa: F811
    _, _, artifact = setup
    x = synthetic_latents(6, artifact.config.network.timesteps, artifact.layers[0].n_in, 11)
    ref = run_backend(name, artifact, x)
    with make_accelerator(name, artifact) as accel:
        got = accel.infer(x)
    assert np.array_equal(got.actions_int, ref["actions_int"])
    assert np.array_equal(got.spike_counts, ref["spike_counts"])
    np.testing.assert_allclose(got.actions, ref["actions"], rtol=0, atol=1e-12)


def test_golden_counters_are_the_cycle_models(setup):  # noqa: F811
    _, _, artifact = setup
    x = synthetic_latents(4, artifact.config.network.timesteps, artifact.layers[0].n_in, 12)
    golden = GoldenModel(artifact)
    expect = expected_counters(HardwareParams.from_artifact(artifact),
                               golden(golden.quantize_input(x)[0]))
    with make_accelerator("golden", artifact) as accel:
        got = accel.infer(x)
    for key in ("cycles", "weight_reads", "accumulates", "skipped_inputs"):
        assert np.array_equal(got.counters[key], expect[key]), key


def test_unknown_backend(setup):  # noqa: F811
    with pytest.raises(InputError, match="unknown backend 'fpga'"):
        make_accelerator("fpga", setup[2])
