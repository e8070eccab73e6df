"""A persistent RTL session: one simulator process serves many batches, each bit-exact with
the golden model; a simulator that dies or a bad request is reported, never a hang."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from quantize.golden import GoldenModel
from quantize.latents import synthetic_latents
from sim.link import SimulatorLink
from sim.session import RTLSession
from spinal_hw.config import ArrayConfig
from spinal_hw.cycle_model import expected_counters
from spinal_hw.errors import SimulatorError
from spinal_hw.params import HardwareParams

from .test_verilog_backend import random_artifact


@pytest.mark.parametrize("simulator", ["icarus", "verilator"])
def test_one_process_serves_batches_bit_exact(simulator, tmp_path):
    artifact, array = random_artifact(1)
    golden = GoldenModel(artifact)
    hw = HardwareParams.from_artifact(artifact, array)
    steps, d_in = artifact.config.network.timesteps, artifact.layers[0].n_in
    with RTLSession(artifact, simulator, capacity=8, array=array, work_dir=tmp_path,
                    optimize=False) as rtl:
        pids = set()
        # Batch sizes vary, so a batch that leaves stale vectors would show.
        for k, n in enumerate([8, 1, 3, 8, 2, 5]):
            xq, _ = golden.quantize_input(synthetic_latents(n, steps, d_in, 900 + k))
            run, ref = rtl.run(xq), golden(xq)
            assert np.array_equal(run.actions_int, ref.actions_int), k
            for name, values in expected_counters(hw, ref).items():
                assert np.array_equal(run.counters[name], values), (k, name)
            pids.add(rtl.link.process._proc.pid)
            assert rtl.link.process.alive()
        assert rtl.requests == 6 and len(pids) == 1
        if simulator == "verilator":
            # The compiled harness: no VPI, nothing public, no --timing, the optimiser free.
            stamp = json.loads((rtl._prep.built.build_dir / "spinal_build.json").read_text())
            args = stamp["spec"]["build_args"]
            assert "--x-initial" in args and "-O3" in args and "--vpi" not in args
            assert "--public-flat-rw" not in args and "--timing" not in args
            assert rtl.sim_cycles > 0 and rtl.sim_seconds > 0


def test_the_simulator_reads_its_time_0_inputs_before_it_connects(tmp_path, monkeypatch):
    # The host writes a request's files as soon as the simulator has connected: a harness
    # that read its time-0 placeholders after connecting could find them being replaced.
    # Here they are gone for the first half second after the connection. Icarus under
    # cocotb lost that race 4 runs in 5 when it connected first; the compiled Verilator
    # bench (the same order, sim/bench_model.h) reads them too soon after connecting to
    # lose it here, so it is not run.
    def connect_then_take_the_inputs_away(link, process):
        run_dir = Path(process.log).parent
        saved = {name: (run_dir / name).read_text() for name in ("vectors.hex", "knobs.hex")}
        connect(link, process)
        for name in saved:
            (run_dir / name).unlink()
        time.sleep(0.5)
        for name, text in saved.items():
            (run_dir / name).write_text(text)

    connect = SimulatorLink.connect
    monkeypatch.setattr(SimulatorLink, "connect", connect_then_take_the_inputs_away)
    artifact, array = random_artifact(0)
    golden = GoldenModel(artifact)
    steps, d_in = artifact.config.network.timesteps, artifact.layers[0].n_in
    xq, _ = golden.quantize_input(synthetic_latents(2, steps, d_in, 5))
    with RTLSession(artifact, "icarus", capacity=4, array=array, work_dir=tmp_path) as rtl:
        np.testing.assert_array_equal(rtl.run(xq).actions_int, golden(xq).actions_int)
        log = Path(rtl.link.process.log).read_text()
    assert "Unable to open" not in log


def test_a_dead_simulator_names_the_request(tmp_path):
    artifact, array = random_artifact(0)
    golden = GoldenModel(artifact)
    steps, d_in = artifact.config.network.timesteps, artifact.layers[0].n_in
    xq, _ = golden.quantize_input(synthetic_latents(2, steps, d_in, 3))
    rtl = RTLSession(artifact, "icarus", capacity=4, array=array, work_dir=tmp_path)
    try:
        rtl.run(xq)
        rtl.link.process.kill()
        with pytest.raises(SimulatorError, match=r"request 2 \(killed by SIG[A-Z]+; log: ") as err:
            rtl.run(xq)
        # How it ended, not a warning or the docstring cocotb printed last.
        assert "WARNING" not in str(err.value) and "readmemh" not in str(err.value)
    finally:
        rtl.close()
    with pytest.raises(SimulatorError, match="closed"):
        rtl.run(xq)


def test_a_batch_over_capacity_is_refused(tmp_path):
    artifact, _ = random_artifact(0)
    steps, d_in = artifact.config.network.timesteps, artifact.layers[0].n_in
    with RTLSession(artifact, "icarus", capacity=2, array=ArrayConfig(columns=4),
                    work_dir=tmp_path) as rtl:
        with pytest.raises(SimulatorError, match="1 to 2 vectors, not 3"):
            rtl.run(np.zeros((3, steps, d_in), dtype=np.int64))
