"""The AXI4 read master (spinal_hw/shell/axi_master.py) alone, on Amaranth's simulator,
against a Python AXI4 memory: rows split into bursts at the configured length and at 4 KiB
boundaries, the outstanding-burst limit, random AR and R stalls, RRESP errors flagged, a
flush that discards every beat still owed; the data-width refusal."""

from __future__ import annotations

import dataclasses
import json
import random
from pathlib import Path

import numpy as np
import pytest
from amaranth.sim import Simulator

from quantize.golden import GoldenModel
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.cycle_model import expected_counters
from spinal_hw.errors import InputError
from spinal_hw.generate import generate
from spinal_hw.params import HardwareParams
from spinal_hw.shell.axi_master import AxiReadMaster, ReadMasterParams, master_params

ROW_BITS = 8


def _word(addr: int, lane_bytes: int) -> int:
    # Each beat's data names its byte address: a misplaced beat cannot pass.
    return (addr // lane_bytes) * 7 + 3


def run_master(p: ReadMasterParams, rows: list[int], *, base: int, latency: int = 3,
               ar_stall: float = 0.0, r_stall: float = 0.0, seed: int = 0,
               error_at: set[int] = frozenset(), flush_at: int | None = None,
               rows_after_flush: list[int] = (), max_cycles: int = 20_000) -> dict:
    """Rows requested back to back through ``wreq`` against a memory that takes an address
    unless stalled, answers ``latency`` cycles after it, in order, beats paused at random;
    what the master issued and returned."""
    dut = AxiReadMaster(ROW_BITS, p)
    rng = random.Random(seed)
    lane = p.data_bits // 8
    seen = {"bursts": [], "beats": [], "max_pending": 0, "errors": 0, "cycles": 0}

    async def bench(ctx):
        ctx.set(dut.base, base)
        ctx.set(dut.wrsp.ready, 1)
        todo = list(rows)
        queue = []           # (due cycle, beat addresses) per accepted burst
        beats_out = []       # the burst being returned
        in_flight = 0
        beat_no = 0
        for cycle in range(max_cycles):
            if flush_at is not None and cycle == flush_at:
                ctx.set(dut.flush, 1)
                todo = list(rows_after_flush)
            else:
                ctx.set(dut.flush, 0)
            ctx.set(dut.wreq.valid, bool(todo) and cycle != flush_at)
            ctx.set(dut.wreq.payload, todo[0] if todo else 0)
            ctx.set(dut.m_axi_arready, rng.random() >= ar_stall)
            if not beats_out and queue and queue[0][0] <= cycle:
                beats_out = list(queue.pop(0)[1])
            r_valid = bool(beats_out) and rng.random() >= r_stall
            ctx.set(dut.m_axi_rvalid, r_valid)
            if beats_out:
                ctx.set(dut.m_axi_rdata, _word(beats_out[0], lane))
                ctx.set(dut.m_axi_rlast, len(beats_out) == 1)
                ctx.set(dut.m_axi_rresp, 0b10 if beat_no in error_at else 0)
            if ctx.get(dut.wreq.valid) and ctx.get(dut.wreq.ready):
                todo.pop(0)
            if ctx.get(dut.m_axi_arvalid) and ctx.get(dut.m_axi_arready):
                addr, n = ctx.get(dut.m_axi_araddr), ctx.get(dut.m_axi_arlen) + 1
                assert ctx.get(dut.m_axi_arsize) == lane.bit_length() - 1
                assert ctx.get(dut.m_axi_arburst) == 0b01
                assert addr // 4096 == (addr + n * lane - 1) // 4096, "crosses 4 KiB"
                seen["bursts"].append((addr, n))
                queue.append((cycle + latency, [addr + k * lane for k in range(n)]))
                in_flight += 1
            if r_valid and ctx.get(dut.m_axi_rready):
                seen["errors"] += ctx.get(dut.read_error)
                beat_no += 1
                if ctx.get(dut.wrsp.valid):
                    seen["beats"].append(ctx.get(dut.wrsp.payload))
                if len(beats_out) == 1:
                    in_flight -= 1
                beats_out.pop(0)
            if cycle == flush_at:
                # A beat in the flush cycle reaches a core that is being reset with it.
                seen["flushed_at_beat"] = len(seen["beats"])
            seen["max_pending"] = max(seen["max_pending"], in_flight)
            await ctx.tick()
            if cycle > 2 and not todo and not queue and not beats_out and ctx.get(dut.idle):
                seen["cycles"] = cycle
                return
        raise AssertionError("the master did not finish")

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    return seen


def _expected(p: ReadMasterParams, rows, base: int) -> list[int]:
    lane = p.data_bits // 8
    return [_word(base + r * p.row_bytes + k * lane, lane)
            for r in rows for k in range(p.beats_per_row)]


@pytest.mark.parametrize("beats, max_burst", [(1, 256), (5, 2), (7, 256), (16, 4)])
def test_rows_split_into_bursts_at_the_configured_length(beats, max_burst):
    p = ReadMasterParams(data_bits=64, beats_per_row=beats, row_bytes=8 * beats,
                         max_burst=max_burst, outstanding=8)
    rows = [0, 3, 4, 9, 1, 30]
    got = run_master(p, rows, base=0x1000_0000, ar_stall=0.3, r_stall=0.3, seed=beats)
    assert got["beats"] == _expected(p, rows, 0x1000_0000)
    # Every burst is max_burst beats except a row's last (no page is crossed from 0).
    lengths = [n for _, n in got["bursts"]]
    per_row = [max_burst] * (beats // max_burst) + ([beats % max_burst] if beats % max_burst
                                                     else [])
    assert lengths == per_row * len(rows)
    assert got["errors"] == 0


def test_a_row_across_a_4k_boundary_is_cut_there():
    # 3 beats of 128 bytes per row: row 10 starts at 0xF00 + 10 * 384 - 4096 ... from a base
    # just below a page, so rows straddle pages.
    p = ReadMasterParams(data_bits=1024, beats_per_row=3, row_bytes=384, max_burst=256,
                         outstanding=4)
    base = 0x2000_0F00
    rows = list(range(12))
    got = run_master(p, rows, base=base, r_stall=0.2, seed=5)
    assert got["beats"] == _expected(p, rows, base)
    assert any(n < 3 for _, n in got["bursts"])        # some row was cut
    assert sum(n for _, n in got["bursts"]) == 3 * len(rows)


@pytest.mark.parametrize("limit", [1, 2, 5])
def test_outstanding_bursts_never_exceed_the_limit(limit):
    p = ReadMasterParams(data_bits=128, beats_per_row=2, row_bytes=32, max_burst=1,
                         outstanding=limit)
    rows = list(range(20))
    got = run_master(p, rows, base=0, latency=12, seed=limit)
    assert got["beats"] == _expected(p, rows, 0)
    assert got["max_pending"] == limit


def test_back_to_back_rows_stream_one_beat_per_cycle():
    """With no stall the master takes a row per cycle and the memory returns a beat per
    cycle: N one-beat rows take N + latency + a few cycles."""
    p = ReadMasterParams(data_bits=512, beats_per_row=1, row_bytes=64, max_burst=256,
                         outstanding=16)
    rows = list(range(40))
    got = run_master(p, rows, base=0, latency=4)
    assert got["beats"] == _expected(p, rows, 0)
    assert got["cycles"] <= len(rows) + 4 + AxiReadMaster.LATENCY + 2


def test_rresp_error_is_flagged_and_its_data_still_passed_on():
    p = ReadMasterParams(data_bits=64, beats_per_row=2, row_bytes=16, max_burst=256,
                         outstanding=4)
    got = run_master(p, [1, 2, 3], base=0, error_at={1, 4})
    assert got["errors"] == 2 and len(got["beats"]) == 6


def test_flush_discards_every_beat_still_owed():
    p = ReadMasterParams(data_bits=64, beats_per_row=4, row_bytes=32, max_burst=2,
                         outstanding=6)
    for seed in range(6):
        got = run_master(p, list(range(8)), base=0, latency=9, ar_stall=0.4, r_stall=0.3,
                         seed=seed, flush_at=6 + seed, rows_after_flush=[20, 21])
        before = got["beats"][:got["flushed_at_beat"]]
        assert before == _expected(p, range(8), 0)[:len(before)]
        # After the flush only the new rows' beats reach the core.
        assert got["beats"][got["flushed_at_beat"]:] == _expected(p, [20, 21], 0)


@pytest.mark.parametrize("bus", [32, 96, 2048])
def test_a_bus_width_the_port_cannot_take_is_one_line(bus):
    from quantize.flow import untrained_artifact
    from spinal_hw.config import load_config

    from .conftest import CONFIGS

    art = untrained_artifact(load_config(CONFIGS / "compact.yaml"))
    hw = HardwareParams.from_artifact(art, ArrayConfig(columns=16, weight_budget_kbit=1,
                                                       external_bus_bits=bus))
    with pytest.raises(InputError, match=rf"array.external_bus_bits: {bus} is not a data "
                                         r"width the AXI4 read master takes; expected one of "
                                         r"64, 128, 256, 512, 1024"):
        master_params(hw)


# -- the shell with external weights, on Verilator and Icarus through cocotbext-axi ------

# A small network whose weights are all external (budget 0): about 250 cycles an inference
# (Icarus runs it in well under a second).
EXTERNAL = {
    # 64-bit bus, 5 columns of 8-bit weights: one beat a row; rows not 4 KiB-aligned.
    "e1": (NetworkConfig(d_in=6, hidden=10, blocks=1, integrator=5, d_out=3, timesteps=4,
                         residual=False, layer_norm=True), 31,
           ArrayConfig(columns=5, weight_budget_kbit=0, external_bus_bits=64,
                       external_latency=6)),
    # 128-bit bus, 24 columns: two beats a row, rows of 32 bytes straddling a page from the
    # base below; residual LayerNorm (the gain unit), T = 2, 4 columns per neuron unit.
    "e2": (NetworkConfig(d_in=7, hidden=9, blocks=1, integrator=6, d_out=2, timesteps=2,
                         residual=True, layer_norm=True), 5,
           ArrayConfig(columns=24, weight_budget_kbit=0, external_bus_bits=128,
                       external_latency=10, neuron_share=4)),
}
# Weight bases: high bits set (WEIGHT_BASE_HI used), and a base 16 bytes below a 4 KiB
# boundary so rows are cut into two bursts there.
BASES = {"e1": 0x1_2345_6780, "e2": 0x8000_0FF0}
# Verilator's cost here is mostly its build; the vectors are cheap on it, not on Icarus.
VECTORS = {"verilator": 200, "icarus": 6}


@pytest.fixture(scope="module", params=sorted(EXTERNAL))
def external(request, tmp_path_factory):
    from .conftest import quantised

    name = request.param
    net, seed, array = EXTERNAL[name]
    _, artifact = quantised(net, seed)
    artifact = dataclasses.replace(artifact, config=dataclasses.replace(artifact.config,
                                                                        array=array))
    out = tmp_path_factory.mktemp("axim") / name
    generate(artifact, out, shell="axi", name=name)
    return name, artifact, out


def simulate(artifact, design: Path, simulator: str, vectors: int, tmp_path: Path,
             tests=None, **knobs) -> tuple[np.ndarray, dict]:
    from sim.runner import run
    from sim.verify import synthetic_words

    xq = synthetic_words(artifact, vectors, 13)
    np.save(tmp_path / "vectors.npy", xq)
    # The simulation runs where the design's relative mem/ (its $readmemh images) resolves.
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "mem").symlink_to(design / "mem")
    info = json.loads((design / f"{design.name}_axi.json").read_text())
    result = run([design / f"{info['top']}.v"], info["top"], "sim.tests_cocotb.axi_master",
                 simulator=simulator, testcase=tests,
                 build_args=["--no-timing"] if simulator == "verilator" else [],
                 test_params={"design": str(design), "vectors": str(tmp_path / "vectors.npy"),
                              "out": str(tmp_path / "out"), **knobs},
                 test_dir=run_dir, timeout_s=600)
    result.check()
    readouts = {}
    for path in (tmp_path / "out").glob("*.npz"):
        with np.load(path) as npz:
            readouts[path.stem] = dict(npz)
    return xq, readouts


def assert_exact(artifact, xq, got, fixed_latency: bool) -> None:
    """Actions against the golden model, every counter against the cycle model with the DRAM
    model's fixed latency (``cycles`` only at least the model's when the memory stalled)."""
    from sim.axi_bench import AXI_RAM_LATENCY

    hw = HardwareParams.from_artifact(artifact)
    ref = GoldenModel(artifact)(xq)
    assert np.array_equal(got["actions"], ref.actions_int)
    for name, values in expected_counters(hw, ref, axi_read_latency=AXI_RAM_LATENCY).items():
        if name == "cycles" and not fixed_latency:
            assert np.all(got["counter_cycles"] >= values)
        else:
            assert np.array_equal(got[f"counter_{name}"], values), name
    golden = GoldenModel(artifact)
    per = [golden(xq[i:i + 1]) for i in range(len(xq))]
    assert np.array_equal(got["counter_sat_current"], [[r.sat_z for r in p.layers] for p in per])
    assert np.array_equal(got["counter_sat_output"], [p.sat_out for p in per])


@pytest.mark.parametrize("simulator", ["verilator", "icarus"])
def test_external_weights_stream_over_axi4_bit_exact(external, simulator, tmp_path):
    name, artifact, design = external
    hw = HardwareParams.from_artifact(artifact)
    assert hw.external_weights
    n = VECTORS[simulator]
    stalled = max(3, n // 8)
    # Fixed latency, random pauses on the token and action streams: cycles = the model;
    # then random read latency and R-channel pauses; resets mid weight reads; RRESP errors.
    xq, out = simulate(artifact, design, simulator, n, tmp_path, weight_base=BASES[name],
                       idle=0.3, backpressure=0.3, ar_pause=0.4, r_pause=0.4, seed=11,
                       stalled_vectors=stalled)
    assert_exact(artifact, xq, out["weights_over_axi"], fixed_latency=True)
    assert out["weights_over_axi"]["counter_spike_counts"].sum() > 0
    assert_exact(artifact, xq[:stalled], out["weights_over_axi_stalled"], fixed_latency=False)
    assert_exact(artifact, xq[[1, 2]], out["resets_mid_weight_reads"], fixed_latency=False)
    assert_exact(artifact, xq[[1]], out["read_errors_are_flagged_not_hung"],
                 fixed_latency=False)
    # A cut action packet: the words out or on offer at the reset, then a 0 with TLAST;
    # nothing of it reaches the next inference.
    cut = out["soft_reset_closes_an_open_action_packet"]
    golden = GoldenModel(artifact)(xq[:1]).actions_int.reshape(-1)
    words, at = cut["cut_words"], 0
    assert cut["cut_lengths"][0] == 2          # none taken: the first word on offer, kept
    for n in cut["cut_lengths"]:
        assert 1 < n <= len(golden)
        assert np.array_equal(words[at:at + n - 1], golden[:n - 1]) and words[at + n - 1] == 0
        at += n
    assert_exact(artifact, xq[[1, 1, 1]], cut, fixed_latency=True)


# -- the generated FuseSoC bench of an external-weights design ---------------------------

@pytest.fixture(scope="module")
def compact_external(tmp_path_factory):
    from quantize.flow import untrained_artifact
    from spinal_hw.config import load_config

    from .conftest import CONFIGS

    art = untrained_artifact(load_config(CONFIGS / "compact.yaml"))
    art = dataclasses.replace(art, config=dataclasses.replace(
        art.config, array=ArrayConfig(columns=16, weight_budget_kbit=1)))
    out = tmp_path_factory.mktemp("axim") / "x0"
    generate(art, out, shell="axi", name="x0")
    return art, out


def test_fusesoc_runs_the_external_designs_bench_with_its_dram_model(compact_external,
                                                                     tmp_path):
    import subprocess
    import sys

    _, design = compact_external
    fusesoc = Path(sys.executable).parent / "fusesoc"
    out = subprocess.run([str(fusesoc), "--cores-root", str(design), "run", "--build-root",
                          str(tmp_path / "build"), "--target", "sim", "spinal-hw:accel:x0_axi"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, (out.stdout + out.stderr)[-3000:]
    assert "PASS: 56 action words exact" in out.stdout, out.stdout[-3000:]


def _bench_cycles(design: Path, tmp_path: Path, latency: int, expect: int) -> tuple[bool, int]:
    """The generated bench on Icarus with the DRAM model's latency and the expected CYCLES
    overridden: (passed, the CYCLES it read)."""
    import re
    import shutil
    import subprocess

    for f in [*(design / "tb").glob("*.hex"), design / "mem" / "weights_ext.hex"]:
        shutil.copy(f, tmp_path)
    shutil.copytree(design / "mem", tmp_path / "mem", dirs_exist_ok=True)
    top = "x0_axi_tb"
    subprocess.run(["iverilog", "-g2005-sv", "-o", str(tmp_path / "tb.vvp"),
                    f"-P{top}.READ_LATENCY={latency}", f"-P{top}.EXPECT_CYCLES={expect}",
                    str(design / "x0_axi.v"), str(design / "tb" / f"{top}.v")], check=True)
    out = subprocess.run(["vvp", "-n", str(tmp_path / "tb.vvp")], capture_output=True,
                         text=True, cwd=tmp_path, timeout=300).stdout
    wrong = re.search(r"CYCLES: (\d+) \(", out)
    return "PASS" in out, int(wrong.group(1)) if wrong else expect


def test_the_axi_latency_limit_is_where_the_core_starts_to_throttle(compact_external,
                                                                    tmp_path):
    """Up to :func:`axi_latency_limit` the shell's CYCLES is the model's; one cycle more and
    the core's row tags throttle: the RTL is slower than the model's formula."""
    from quantize.latents import synthetic_latents
    from spinal_hw.cycle_model import axi_latency_limit, predict_cycles
    from spinal_hw.shell.axi_master import AxiReadMaster

    art, design = compact_external
    hw = HardwareParams.from_artifact(art)
    golden = GoldenModel(art)
    xq, _ = golden.quantize_input(synthetic_latents(1, hw.rows, hw.layers[0].n_in, 0))
    act = golden(xq).activity
    limit = axi_latency_limit(hw)
    # (The FuseSoC test runs the bench at its default latency.)
    want = int(predict_cycles(hw, act.active_inputs, act.nonzero_inputs, limit)[0])
    passed, _ = _bench_cycles(design, tmp_path, limit, want)
    assert passed
    # The formula past the limit (the model refuses it): the bare model at that latency.
    past = dataclasses.replace(hw, array=dataclasses.replace(
        hw.array, external_latency=AxiReadMaster.LATENCY + limit + 1))
    formula = int(predict_cycles(past, act.active_inputs, act.nonzero_inputs)[0])
    passed, got = _bench_cycles(design, tmp_path, limit + 1, formula)
    assert not passed and got > formula


def test_the_external_shell_passes_verilator_lint(compact_external):
    import subprocess

    from sim import tools

    from .test_generate import LINT_WAIVERS

    _, design = compact_external
    out = subprocess.run(["verilator", "--lint-only", "--no-timing", *LINT_WAIVERS,
                          str(design / "x0_axi.v")], capture_output=True, text=True,
                         env=tools.verilator_env())
    assert out.returncode == 0, out.stderr[-2000:]
    # The master's AMBA ports are the top's, as IP packagers infer them.
    ports = {p["name"] for p in json.loads((design / "x0_axi.json").read_text())["ports"]}
    assert {"m_axi_araddr", "m_axi_arlen", "m_axi_arsize", "m_axi_arburst", "m_axi_arvalid",
            "m_axi_arready", "m_axi_rdata", "m_axi_rresp", "m_axi_rlast", "m_axi_rvalid",
            "m_axi_rready", "m_axi_arid", "m_axi_arcache", "m_axi_arprot"} <= ports
