"""The one backend registry and result type: every backend registered once, the counters
named once and equal to the core's signature, an unknown name refused naming the others,
and every backend's result the same arrays for the same run (golden and Amaranth RTL)."""

from __future__ import annotations

import numpy as np
import pytest

import sim.backends  # noqa: F401  (registers the RTL backends)
from quantize.backends import (
    COUNTERS,
    ENERGY_COUNTERS,
    EVENT_COUNTERS,
    SCALAR_COUNTERS,
    Backend,
    backend_names,
    get_backend,
    register_backend,
    run_backend,
)
from quantize.latents import synthetic_latents
from sim.harness import COUNTER_PORTS
from spinal_hw.config import NetworkConfig
from spinal_hw.core import SpinalAccelerator
from spinal_hw.energy import COUNTERS as ENERGY_READS
from spinal_hw.errors import InputError
from spinal_hw.params import HardwareParams

from .conftest import quantised

NET = NetworkConfig(d_in=5, hidden=6, blocks=1, integrator=3, d_out=2, timesteps=4)


def test_every_backend_is_registered_once_numerical_first():
    assert backend_names() == ("float", "emulation", "golden", "amaranth", "icarus",
                               "verilator", "verilator-axi")
    assert backend_names(rtl=True) == ("amaranth", "icarus", "verilator", "verilator-axi")
    assert backend_names(rtl=False) == ("float", "emulation", "golden")
    assert all(get_backend(n).name == n for n in backend_names())


def test_a_second_class_under_a_taken_name_is_refused():
    class Impostor(Backend):
        name = "golden"

    with pytest.raises(ValueError, match="'golden' is already registered by quantize"):
        register_backend(Impostor)
    assert get_backend("golden").__name__ == "GoldenBackend"


def test_an_unknown_backend_names_the_registered_ones():
    with pytest.raises(InputError, match=r"unknown backend 'fpga' \(expected one of float, "
                                         r"emulation, golden, amaranth, icarus, verilator, "
                                         r"verilator-axi\)"):
        get_backend("fpga")


def test_the_counter_table_is_the_core_signature():
    _, artifact = quantised(NET, 3)
    members = SpinalAccelerator(HardwareParams.from_artifact(artifact)).signature.members
    ports = [name for name in members
             if name not in ("tokens", "actions", "busy", "done", "wreq", "wrsp")]
    assert tuple(ports) == COUNTERS == COUNTER_PORTS
    assert SCALAR_COUNTERS == ("cycles", "weight_reads", "accumulates", "skipped_inputs",
                               "sat_output")
    assert EVENT_COUNTERS == ("cycles", "weight_reads", "accumulates", "skipped_inputs")
    assert ENERGY_COUNTERS == ENERGY_READS == ("cycles", "weight_reads", "accumulates",
                                               "spike_counts")


def test_golden_and_rtl_results_hold_the_same_arrays():
    _, artifact = quantised(NET, 5)
    x = synthetic_latents(3, NET.timesteps, NET.d_in, 4)
    golden = run_backend("golden", artifact, x)
    rtl = run_backend("amaranth", artifact, x)
    for key in ("actions", "actions_int", "spike_counts", "sat_current", "sat_membrane"):
        assert np.array_equal(getattr(golden, key), getattr(rtl, key)), key
    assert golden.sat_output == rtl.sat_output and golden.input_clipped == rtl.input_clipped
    assert golden.counters == {} and set(rtl.counters) == set(EVENT_COUNTERS)
    # The run file's arrays: the activity where the backend computes it, counters where it
    # counts them, and the saturations and clip count always.
    assert list(golden.arrays()) == ["actions", "actions_int", "spike_counts",
                                     "nonzero_inputs", "active_inputs", "sat_current",
                                     "sat_membrane", "sat_output", "input_clipped"]
    assert list(rtl.arrays()) == ["actions", "actions_int", "spike_counts", *EVENT_COUNTERS,
                                  "sat_current", "sat_membrane", "sat_output",
                                  "input_clipped"]
