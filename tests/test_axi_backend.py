"""The ``verilator-axi`` backend (sim/axi_backend.py): the AXI shell on Verilator through the
host driver gives the bare core's co-simulation steps on the shipped sample, bit-exact
`verify` on a few dozen vectors, the same words under stream pauses, and refuses the designs
it cannot run in one line; designs with external weights read them over the shell's AXI4
read master from the bench's memory."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest

from quantize.artifact import load_artifact
from quantize.backends import backend_names, get_backend
from sim.axi_backend import AxiVerilatorBackend, shell_design
from sim.backends import run_rtl
from sim.verify import golden_vs_rtl, synthetic_words
from spinal_hw.errors import InputError, SimulatorError

from .test_cli import cli
from .test_verilog_backend import CONFIGS as RANDOM_CASES
from .test_verilog_backend import random_artifact

# Control steps of the shipped sample's episode 0 co-simulated on both backends (two
# refinement passes each: 400 inferences per backend).
STEPS = 200


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def cosims(tmp_path_factory):
    """The shipped sample (cosim's default dataset), episode 0, on the bare core and then on
    the shell with the first run's artifact: both summaries and step tables."""
    d = tmp_path_factory.mktemp("cosim-axi")
    runs = {}
    for backend, extra in (("verilator", []),
                           ("verilator-axi", ["--artifact", d / "verilator" / "artifact"])):
        out = d / backend
        code = cli("cosim", "--episodes", 0, "--max-steps", STEPS, "--backend", backend,
                   *extra, "--scheduler", "local", "--out", out)
        assert code == 0, backend
        runs[backend] = (json.loads((out / "summary.json").read_text()),
                         _rows(out / "steps.csv"))
    return d, runs


def test_the_backend_is_registered_as_rtl():
    assert "verilator-axi" in backend_names(rtl=True)
    assert get_backend("verilator-axi") is AxiVerilatorBackend


def test_cosim_on_the_shell_gives_the_bare_cores_steps(cosims):
    _, runs = cosims
    bare, bare_rows = runs["verilator"]
    axi, axi_rows = runs["verilator-axi"]
    assert axi["backend"] == "verilator-axi"
    assert bare["steps"] == axi["steps"] == STEPS
    assert axi["bit_exact_steps"] == STEPS and bare["bit_exact_steps"] == STEPS
    # The whole steps table but the wall times: actions, cycles per pass, spikes per layer,
    # clipped inputs, bit-exact flags.
    columns = [k for k in bare_rows[0] if not k.startswith("time_")]
    assert [k for k in axi_rows[0] if not k.startswith("time_")] == columns
    assert any(k.startswith("rtl.") for k in columns) and "cycles_pass1" in columns
    for b, a in zip(bare_rows, axi_rows, strict=True):
        assert {k: a[k] for k in columns} == {k: b[k] for k in columns}, b["step"]
    # The counters read over AXI4-Lite give the bare core's energy.
    assert axi["energy_per_family"] == bare["energy_per_family"]
    assert axi["cycles_mean"] == bare["cycles_mean"]


def test_verify_on_the_shell_is_bit_exact_with_every_counter(cosims, capsys):
    d, _ = cosims
    capsys.readouterr()
    assert cli("verify", "--artifact", d / "verilator" / "artifact", "--sim", "verilator-axi",
               "--vectors", 48, "--seed", 3, "--json") == 0
    out = json.loads(capsys.readouterr().out)
    assert out["sim"] == "verilator-axi" and out["vectors"] == 48
    assert out["bit_exact"] and out["counters_exact"] and out["cycle_model_exact"]
    assert out["mismatches"] == 0


def test_stream_pauses_change_no_word(cosims):
    d, _ = cosims
    artifact = load_artifact(d / "verilator" / "artifact")
    xq = synthetic_words(artifact, 12, 5)
    steady = run_rtl("verilator-axi", artifact, xq)
    check = golden_vs_rtl(artifact, "verilator-axi", xq, idle=0.4, backpressure=0.5, seed=9)
    agree = check.agreement()
    assert agree["bit_exact"] and agree["counters_exact"]
    # Every counter, the saturations included, as without pauses.
    assert np.array_equal(check.rtl.actions_int, steady.actions_int)
    for name, values in steady.counters.items():
        assert np.array_equal(check.rtl.counters[name], values), name


def test_a_session_serves_many_calls_and_counts_its_cycles(cosims):
    d, _ = cosims
    artifact = load_artifact(d / "verilator" / "artifact")
    latents = np.random.default_rng(0).normal(size=(3, 4, 64)).astype(np.float32)
    golden = get_backend("golden")(artifact)
    with AxiVerilatorBackend(artifact) as accel:
        for k in range(3):
            got, ref = accel.infer(latents[k:k + 1]), golden.infer(latents[k:k + 1])
            assert np.array_equal(got.actions_int, ref.actions_int)
            assert np.array_equal(got.spike_counts, ref.spike_counts)
        cycles, seconds = accel.session.stats()
        # The identification reads and the three inferences, each a few thousand cycles.
        assert cycles > 3 * 1000 and seconds > 0
    assert accel.session is None


@pytest.mark.parametrize("bus_bits", [64, 256])
def test_external_weights_stream_from_the_benchs_axi_memory(cosims, bus_bits):
    """The shell's AXI4 read master reads the weights from the bench's memory at a base above
    4 GiB (RDATA a scalar port at 64 bits, a wide one at 256): bit-exact on 200 vectors of
    the compact config, and every counter, the cycles included, the bare core's cycle
    model's."""
    d, _ = cosims
    artifact = load_artifact(d / "verilator" / "artifact")
    external = dataclasses.replace(artifact.config.array, weight_budget_kbit=1.0,
                                   external_bus_bits=bus_bits)
    xq = synthetic_words(artifact, 200, 2)
    agree = golden_vs_rtl(artifact, "verilator-axi", xq, external).agreement()
    assert agree["bit_exact"] and agree["counters_exact"] and agree["cycle_model_exact"]


def test_a_bus_width_the_shell_refuses_is_one_line(cosims, tmp_path, capsys):
    d, _ = cosims
    cfg = tmp_path / "ext.yaml"
    cfg.write_text("array:\n  weight_budget_kbit: 1\n  external_bus_bits: 48\n")
    capsys.readouterr()
    assert cli("verify", "--artifact", d / "verilator" / "artifact", "--sim",
               "verilator-axi", "--config", cfg, "--vectors", 2) == 2
    err = capsys.readouterr().err
    assert "array.external_bus_bits: 48" in err and err.count("\n") == 1
    artifact = load_artifact(d / "verilator" / "artifact")
    with pytest.raises(InputError, match="external_bus_bits"):
        shell_design(artifact, dataclasses.replace(artifact.config.array,
                                                   weight_budget_kbit=1.0,
                                                   external_bus_bits=48))


def test_options_out_of_range_are_refused(cosims):
    d, _ = cosims
    artifact = load_artifact(d / "verilator" / "artifact")
    with pytest.raises(InputError, match=r"backpressure must be in \[0, 1\), not 1.5"):
        AxiVerilatorBackend(artifact, backpressure=1.5)
    with pytest.raises(InputError, match=r"must end in \.vcd or \.fst"):
        AxiVerilatorBackend(artifact, waves="w.txt")


def test_a_refused_request_and_a_dead_simulator_are_one_error_each(cosims, tmp_path):
    d, _ = cosims
    artifact = load_artifact(d / "verilator" / "artifact")
    latents = np.zeros((1, 4, 64), dtype=np.float32)
    with AxiVerilatorBackend(artifact, work_dir=tmp_path) as accel:
        with pytest.raises(SimulatorError, match=r"\(bogus\): unknown request 'bogus 1'"):
            accel.session.request("bogus 1")
        # The bench still serves the driver after a refused request.
        assert accel.infer(latents).actions_int.shape == (1, 4, 7)
        accel.session.link.process.kill()
        with pytest.raises(SimulatorError, match=r"verilator-axi session: the simulator "
                                                 r"(died|closed|was gone)"):
            accel.infer(latents)


def test_run_on_the_shell_compares_bit_exact_with_the_golden_model(cosims, tmp_path, capsys):
    d, _ = cosims
    art = d / "verilator" / "artifact"
    latents = np.random.default_rng(4).normal(size=(10, 4, 64)).astype(np.float32)
    np.save(tmp_path / "x.npy", latents)
    for backend in ("golden", "verilator-axi"):
        assert cli("run", "--artifact", art, "--backend", backend, "--latents",
                   tmp_path / "x.npy", "-o", tmp_path / f"{backend}.npz") == 0
    with np.load(tmp_path / "verilator-axi.npz") as out:
        # The counters read over AXI4-Lite, one per inference.
        assert out["cycles"].shape == (10,) and out["cycles"].min() > 0
    capsys.readouterr()
    assert cli("compare", tmp_path / "golden.npz", tmp_path / "verilator-axi.npz",
               "--json") == 0
    assert json.loads(capsys.readouterr().out)["bit_exact"] is True


@pytest.mark.parametrize("case", range(len(RANDOM_CASES)))
def test_random_cores_through_the_shell_agree_with_the_golden_model(case):
    """The random designs of tests/test_verilog_backend.py (both dataflows, residual LayerNorm,
    shared neuron units, 1 to 8 steps, memories 32 bits wide among others) behind the shell:
    every action word and counter, under stream pauses."""
    artifact, array = random_artifact(case)
    xq = synthetic_words(artifact, 16, 40 + case)
    check = golden_vs_rtl(artifact, "verilator-axi", xq, array, idle=0.3, backpressure=0.3,
                          seed=case, optimize=False)
    agree = check.agreement()
    assert agree["bit_exact"] and agree["counters_exact"] and agree["cycle_model_exact"], agree


@pytest.mark.parametrize("external", [False, True])
def test_bit_serial_cores_through_the_shell_agree_with_the_golden_model(external):
    """Bit-serial PEs (``array.pe``) behind the shell: a residual row-parallel core on chip,
    and one reading its weights over the AXI4 read master, one row per beat, so that the
    input layer's eight planes, not the bus, pace the requests and the core holds the read
    data back while a row's planes run."""
    artifact, array = random_artifact(1 if not external else 0)
    array = dataclasses.replace(array, pe="bit_serial", **(
        {"dataflow": "broadcast", "weight_budget_kbit": 0, "external_bus_bits": 64}
        if external else {}))
    xq = synthetic_words(artifact, 16, 41)
    check = golden_vs_rtl(artifact, "verilator-axi", xq, array, idle=0.3, backpressure=0.3,
                          seed=1, optimize=False)
    agree = check.agreement()
    assert agree["bit_exact"] and agree["counters_exact"] and agree["cycle_model_exact"], agree
