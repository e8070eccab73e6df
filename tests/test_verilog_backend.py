"""The generated Verilog on Icarus (cocotb harness) and Verilator (compiled harness):
bit-exact with the golden model on random configs, cycle model and event counters exact, idle
cycles and back-pressure, a reset in the middle of an inference, waveforms on request."""

from __future__ import annotations

import numpy as np
import pytest

from quantize.golden import GoldenModel
from quantize.latents import synthetic_latents
from sim.verilog_backend import run_verilog
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.cycle_model import expected_counters
from spinal_hw.params import HardwareParams

from .conftest import quantised, random_network
from .test_core import max_count_operand

SIMULATORS = ["icarus", "verilator"]

# (timesteps, residual, layer_norm, columns, dataflow, neuron_share): T varied, residual and
# LayerNorm on and off, both dataflows, neuron units of their own and shared.
CONFIGS = [(1, False, True, 4, "broadcast", 2), (2, True, True, 3, "row_parallel", 1),
           (4, False, False, 8, "broadcast", 4), (8, True, False, 2, "row_parallel", 1),
           (3, True, True, 5, "row_parallel", 5)]


def random_artifact(case: int):
    steps, residual, layer_norm, columns, dataflow, share = CONFIGS[case]
    rng = np.random.default_rng(500 + case)
    net = random_network(rng, timesteps=steps, residual=residual, layer_norm=layer_norm,
                         d_in=int(rng.integers(3, 10)), hidden=int(rng.integers(4, 16)),
                         integrator=int(rng.integers(2, 10)), d_out=int(rng.integers(1, 5)),
                         blocks=int(rng.integers(1, 3)))
    _, artifact = quantised(net, 600 + case)
    return artifact, ArrayConfig(columns=columns, dataflow=dataflow, neuron_share=share)


def check(artifact, array, latents, simulator, tmp_path, **knobs):
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(latents)
    ref = golden(xq)
    run = run_verilog(artifact, xq, simulator, array=array, work_dir=tmp_path, optimize=False,
                      **knobs)
    assert np.array_equal(run.actions_int, ref.actions_int)
    hw = HardwareParams.from_artifact(artifact, array)
    for name, values in expected_counters(hw, ref).items():
        assert np.array_equal(run.counters[name], values), name
    assert np.array_equal(run.counters["sat_current"].sum(0), [r.sat_z for r in ref.layers])
    assert np.array_equal(run.counters["sat_membrane"].sum(0),
                          [r.sat_mem for r in ref.layers])
    return run, ref


@pytest.mark.parametrize("simulator", SIMULATORS)
@pytest.mark.parametrize("case", range(len(CONFIGS)))
def test_rtl_equals_golden_on_200_random_vectors(simulator, case, tmp_path):
    artifact, array = random_artifact(case)
    steps = artifact.config.network.timesteps
    latents = synthetic_latents(200, steps, artifact.layers[0].n_in, 700 + case)
    _, ref = check(artifact, array, latents, simulator, tmp_path, idle=0.2, backpressure=0.2,
                   seed=case + 1)
    assert ref.spike_counts.sum() > 0


@pytest.mark.parametrize("simulator", SIMULATORS)
def test_external_weight_port_on_200_vectors(simulator, tmp_path):
    artifact, _ = random_artifact(2)
    array = ArrayConfig(columns=5, weight_budget_kbit=0, external_bus_bits=16,
                        external_latency=6, neuron_share=5)
    steps = artifact.config.network.timesteps
    latents = synthetic_latents(200, steps, artifact.layers[0].n_in, 77)
    run, _ = check(artifact, array, latents, simulator, tmp_path, idle=0.2, backpressure=0.2,
                   seed=4)
    # Each weight row costs its beats on the port: far more cycles than on chip.
    on_chip, _ = check(artifact, ArrayConfig(columns=5), latents[:20], simulator,
                       tmp_path / "onchip")
    assert (run.counters["cycles"][:20] > on_chip.counters["cycles"]).all()


@pytest.mark.parametrize("simulator", SIMULATORS)
def test_heavy_idle_and_back_pressure(simulator, tmp_path):
    artifact, array = random_artifact(1)
    latents = synthetic_latents(20, 2, artifact.layers[0].n_in, 1)
    calm, _ = check(artifact, array, latents, simulator, tmp_path / "calm")
    busy, _ = check(artifact, array, latents, simulator, tmp_path / "busy", idle=0.7,
                    backpressure=0.8, seed=9)
    assert np.array_equal(calm.counters["cycles"], busy.counters["cycles"])


@pytest.mark.parametrize("simulator", SIMULATORS)
def test_reset_in_the_middle_of_an_inference(simulator, tmp_path):
    artifact, array = random_artifact(0)
    latents = synthetic_latents(10, 1, artifact.layers[0].n_in, 2)
    # Cycle 60 lies inside the first inference (its token load alone takes d_in cycles).
    check(artifact, array, latents, simulator, tmp_path, reset_at=60)


@pytest.mark.parametrize("simulator", SIMULATORS)
def test_waveforms_on_request(simulator, tmp_path):
    # On Verilator a waveform run is a build of its own, with tracing compiled in.
    net = NetworkConfig(d_in=3, hidden=4, blocks=1, integrator=3, d_out=2, timesteps=2)
    _, artifact = quantised(net, 0)
    waves = tmp_path / "one.vcd"
    check(artifact, ArrayConfig(columns=2), synthetic_latents(1, 2, 3, 0), simulator,
          tmp_path, waves=waves)
    assert waves.stat().st_size > 1000
    assert "tokens__valid" in waves.read_text(errors="replace")


def test_compact_config_1000_vectors_on_verilator(tmp_path):
    """The committed design point (`make rtl`'s network) on 1000 random vectors."""
    from quantize.quantizer import quantize_model
    from quantize.spinal import build_model
    from spinal_hw.config import load_config

    from .conftest import CONFIGS

    config = load_config(CONFIGS / "compact.yaml")
    net = config.network
    model = build_model(net, 0)
    artifact = quantize_model(model, config, synthetic_latents(256, net.timesteps, net.d_in, 0))
    latents = synthetic_latents(1000, net.timesteps, net.d_in, 42)
    run, ref = check(artifact, config.array, latents, "verilator", tmp_path, idle=0.1,
                     backpressure=0.1, seed=5)
    assert ref.spike_counts.sum() > 0 and run.counters["cycles"].min() > 0


@pytest.mark.parametrize("simulator, external", [("icarus", False), ("verilator", False),
                                                 ("verilator", True)])
def test_bit_serial_pes_on_a_few_vectors(simulator, external, tmp_path):
    # The smallest residual design with adding PEs: the input words take input_bits planes
    # (the top one subtracting), the residual counts two, the spikes one; through the
    # external port a row of one beat (the planes pace the requests) or two (16-bit bus:
    # the counts' planes fit in the beats, the input words' do not).
    net = NetworkConfig(d_in=3, hidden=4, blocks=2, integrator=3, d_out=2, timesteps=2,
                        residual=True)
    _, artifact = quantised(net, 0)
    ports = {"weight_budget_kbit": 0, "external_bus_bits": 8, "external_latency": 3}
    array = ArrayConfig(columns=2, pe="bit_serial", **(ports if external else {}))
    hw = HardwareParams.from_artifact(artifact, array)
    assert {hw.planes(layer) for layer in hw.layers} == {8, 2, 1}
    assert hw.external_weights == external and hw.beats_per_row == (2 if external else 1)
    latents = synthetic_latents(6, 2, 3, 3)
    run, ref = check(artifact, array, latents, simulator, tmp_path, idle=0.2,
                     backpressure=0.2, seed=2)
    assert ref.spike_counts.sum() > 0
    # A count of 2 or more reached a counts layer: its upper plane mattered.
    assert max_count_operand(artifact, latents) > 1
    # Each input word takes its planes in the array: more cycles than multiplying PEs take.
    mult = HardwareParams.from_artifact(artifact, ArrayConfig(columns=2, **(ports if external
                                                                           else {})))
    assert (run.counters["cycles"] > expected_counters(mult, ref)["cycles"]).all()
