"""Every accelerator backend behind the one interface against a result it does not compute
itself: the integer backends against the naive reference of ``docs/numerics.md``, the float
backend against the in-memory float model, the golden backend's counters against the RTL's in
an Amaranth simulation; an unknown name is refused."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from neurovla_host.accelerators import make_accelerator
from quantize.latents import synthetic_latents
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.errors import InputError

from .conftest import quantised
from .naive_reference import naive_infer
from .test_runtime import setup  # noqa: F401  (the module fixture: config, policy, artifact)


@pytest.mark.parametrize("name", ["emulation", "golden"])
def test_integer_accelerators_equal_the_naive_reference(setup, name):  # noqa: F811
    _, _, artifact = setup
    x = synthetic_latents(3, artifact.config.network.timesteps, artifact.layers[0].n_in, 11)
    actions_int, spike_counts = naive_infer(artifact, x)
    with make_accelerator(name, artifact) as accel:
        got = accel.infer(x)
    assert np.array_equal(got.actions_int, actions_int)
    assert np.array_equal(got.spike_counts, spike_counts)
    assert spike_counts.sum() > 0
    # Dequantised by li_out's per-action LSB (docs/numerics.md section 3).
    np.testing.assert_array_equal(got.actions, actions_int * artifact.integrator.scale)


def test_float_accelerator_is_the_float_model_the_artifact_was_quantised_from(setup):  # noqa: F811
    _, policy, artifact = setup
    x = synthetic_latents(4, artifact.config.network.timesteps, artifact.layers[0].n_in, 11)
    # The in-memory module, not the artifact's saved copy the accelerator loads.
    model = copy.deepcopy(policy.spinal).double().eval()
    with torch.no_grad():
        trace = model.trace(torch.from_numpy(x.astype(np.float64)))
    actions = trace.actions.numpy()
    with make_accelerator("float", artifact) as accel:
        got = accel.infer(x)
    np.testing.assert_allclose(got.actions, actions, rtol=0, atol=1e-12)
    spikes = np.stack([s.numpy().sum(-1) for s in trace.spk], axis=1)
    assert np.array_equal(got.spike_counts, spikes)
    # actions_int: the float actions in the integrator format, halves up (section 4.2).
    assert np.array_equal(got.actions_int,
                          np.floor(actions / artifact.integrator.scale + 0.5).astype(np.int64))


COUNTER_CASES = [
    # (residual, layer_norm, array): counts layers and their gain unit, spikes-only
    # LayerNorm, no LayerNorm; both dataflows.
    (True, True, None),
    (False, True, ArrayConfig(columns=3, dataflow="row_parallel")),
    (False, False, ArrayConfig(columns=2)),
]


@pytest.mark.parametrize("case", range(len(COUNTER_CASES)))
def test_golden_counters_equal_the_rtl_counters_of_a_simulation(case):
    residual, layer_norm, array = COUNTER_CASES[case]
    net = NetworkConfig(d_in=5, hidden=7, blocks=2, integrator=4, d_out=2, timesteps=4,
                        residual=residual, layer_norm=layer_norm)
    _, artifact = quantised(net, 21 + case)
    x = synthetic_latents(3, net.timesteps, net.d_in, 2 + case)
    with make_accelerator("golden", artifact, array=array) as golden, \
            make_accelerator("amaranth", artifact, array=array) as rtl:
        expect, got = rtl.infer(x), golden.infer(x)
    assert np.array_equal(got.actions_int, expect.actions_int)
    assert np.array_equal(got.spike_counts, expect.spike_counts)
    assert set(got.counters) == {"cycles", "weight_reads", "accumulates", "skipped_inputs"}
    for key in got.counters:
        assert np.array_equal(got.counters[key], expect.counters[key]), key
    assert expect.spike_counts.sum() > 0


def test_unknown_backend(setup):  # noqa: F811
    with pytest.raises(InputError, match="unknown backend 'fpga'"):
        make_accelerator("fpga", setup[2])
