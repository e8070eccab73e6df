"""The AXI shell (spinal_hw/shell/axi.py) on Verilator and Icarus through cocotbext-axi and
the host driver: bit-exact against the golden model, every counter read over AXI4-Lite equal
to the cycle model, random TVALID/TREADY pauses, aresetn and soft reset mid-inference,
early/late TLAST; the generated files (register map, constraints, FuseSoC core and its
bench), `--shell`/`--name` and their refusals."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quantize.flow import untrained_artifact
from quantize.golden import GoldenModel
from sim import tools
from sim.axi_backend import run_axi
from sim.runner import run
from sim.verify import synthetic_words
from spinal_hw import memimage
from spinal_hw.cli import main
from spinal_hw.config import ArrayConfig, NetworkConfig, load_config
from spinal_hw.cycle_model import expected_counters
from spinal_hw.generate import generate
from spinal_hw.params import HardwareParams
from spinal_hw.shell.driver import directory_hash, load_regmap

from .conftest import CONFIGS, ROOT, quantised
from .test_generate import LINT_WAIVERS
from .test_verilog_backend import random_artifact

COMMITTED = ROOT / "rtl" / "compact_axi"
# The compact design runs ~300 cycles/s on Icarus (under cocotb or not): the long runs are
# Verilator's; Icarus gets a few compact vectors and more of two small designs'.
COMPACT_VECTORS = {"verilator": 200, "icarus": 2}
OTHER_VECTORS = {"small": {"verilator": 200, "icarus": 60},
                 "residual_row_parallel": {"verilator": 200, "icarus": 120}}
# FuseSoC is installed beside this interpreter (requirements.txt).
FUSESOC = Path(sys.executable).parent / "fusesoc"


@pytest.fixture(scope="module")
def compact(tmp_path_factory):
    artifact = untrained_artifact(load_config(CONFIGS / "compact.yaml"))
    out = tmp_path_factory.mktemp("shell") / "p0"
    generate(artifact, out, shell="axi", name="p0")
    return artifact, out


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A small LayerNorm network, prefix s1: about 130 cycles an inference, which Icarus
    runs 200 times in seconds (a residual one spends ~490 in the gain unit)."""
    net = NetworkConfig(d_in=6, hidden=10, blocks=2, integrator=5, d_out=3, timesteps=4,
                        residual=False, layer_norm=True)
    _, artifact = quantised(net, 31)
    out = tmp_path_factory.mktemp("shell") / "s1"
    generate(artifact, out, shell="axi", name="s1")
    return artifact, out


@pytest.fixture(scope="module")
def residual_row_parallel(tmp_path_factory):
    """Another shape of core behind the same shell, prefix r2: residual LayerNorm (the gain
    unit), the row-parallel dataflow, T = 2, 3 columns sharing one neuron unit."""
    net = NetworkConfig(d_in=7, hidden=9, blocks=1, integrator=6, d_out=2, timesteps=2,
                        residual=True, layer_norm=True)
    _, artifact = quantised(net, 5)
    artifact = dataclasses.replace(artifact, config=dataclasses.replace(
        artifact.config, array=ArrayConfig(columns=3, dataflow="row_parallel",
                                           neuron_share=3)))
    out = tmp_path_factory.mktemp("shell") / "r2"
    generate(artifact, out, shell="axi", name="r2")
    return artifact, out


def simulate(artifact, design: Path, simulator: str, vectors: int, tmp_path: Path,
             tests=None, **knobs):
    """Run the cocotb tests on ``vectors`` synthetic vectors; their readouts by test."""
    xq = synthetic_words(artifact, vectors, 11)
    np.save(tmp_path / "vectors.npy", xq)
    info = json.loads((design / f"{design.name}_axi.json").read_text())
    assert info["parameters"]["dataflow"] == artifact.config.array.dataflow
    # The simulation runs where the design's relative mem/ (its $readmemh images) resolves.
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "mem").symlink_to(design / "mem")
    result = run([design / f"{info['top']}.v"], info["top"], "sim.tests_cocotb.axi_shell",
                 simulator=simulator, testcase=tests,
                 # The generator's time-0 "initial #1" is for Icarus; Verilator's clock
                 # comes from cocotb.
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


def assert_exact(artifact, xq: np.ndarray, got: dict) -> None:
    """Actions against the golden model; every counter against the cycle model (and the
    saturations against the golden model), per inference."""
    hw = HardwareParams.from_artifact(artifact)
    golden = GoldenModel(artifact)
    ref = golden(xq)
    assert np.array_equal(got["actions"], ref.actions_int)
    for name, values in expected_counters(hw, ref).items():
        assert np.array_equal(got[f"counter_{name}"], values), name
    per = [golden(xq[i:i + 1]) for i in range(len(xq))]
    assert np.array_equal(got["counter_sat_current"], [[r.sat_z for r in p.layers] for p in per])
    assert np.array_equal(got["counter_sat_membrane"],
                          [[r.sat_mem for r in p.layers] for p in per])
    assert np.array_equal(got["counter_sat_output"], [p.sat_out for p in per])


@pytest.mark.parametrize("simulator", ["verilator", "icarus"])
def test_compact_shell_is_bit_exact_with_pauses_on_both_streams(compact, simulator, tmp_path):
    artifact, design = compact
    n = COMPACT_VECTORS[simulator]
    xq, out = simulate(artifact, design, simulator, n, tmp_path,
                       tests=None if simulator == "verilator" else "streams_vectors",
                       idle=0.3, backpressure=0.3, seed=3)
    assert_exact(artifact, xq, out["streams_vectors"])
    assert out["streams_vectors"]["counter_spike_counts"].sum() > 0
    if simulator == "verilator":
        # After aresetn and a soft reset mid-inference, vectors 1 and 2; after malformed
        # packets, vectors 0 and 1.
        assert_exact(artifact, xq[[1, 2, 1]], out["resets_mid_inference"])
        assert_exact(artifact, xq[:2], out["malformed_token_packets"])


@pytest.mark.parametrize("simulator", ["verilator", "icarus"])
@pytest.mark.parametrize("design", ["small", "residual_row_parallel"])
def test_other_cores_on_many_vectors_resets_and_malformed_packets(design, simulator, tmp_path,
                                                                  request):
    artifact, path = request.getfixturevalue(design)
    xq, out = simulate(artifact, path, simulator, OTHER_VECTORS[design][simulator], tmp_path,
                       idle=0.5, backpressure=0.5, seed=7, reset_after=5)
    assert_exact(artifact, xq, out["streams_vectors"])
    assert_exact(artifact, xq[[1, 2, 1]], out["resets_mid_inference"])
    assert_exact(artifact, xq[:2], out["malformed_token_packets"])
    assert out["streams_vectors"]["counter_spike_counts"].sum() > 0
    assert load_regmap(path)["NEURON_SHARE"].value == artifact.config.array.neuron_share


def test_generate_writes_every_shell_file_with_the_prefix(compact):
    _, design = compact
    names = sorted(p.relative_to(design).as_posix() for p in design.rglob("*") if p.is_file())
    for rel in ("p0_axi.v", "p0_axi.json", "p0_regs.md", "p0_regs.h", "p0_regs.json",
                "p0_axi.xdc", "p0_axi.lpf", "p0_axi.pcf", "p0_axi.core", "tb/p0_axi_tb.v",
                "mem/weights.hex"):
        assert rel in names, rel
    text = (design / "p0_axi.v").read_text()
    modules = re.findall(r"^module\s+(\\?\S+?)\s*\(", text, re.M)
    assert len(modules) > 10 and all(m.lstrip("\\").startswith("p0_axi") for m in modules)
    xdc = (design / "p0_axi.xdc").read_text()
    assert "create_clock -period 50.000 -name aclk [get_ports aclk]" in xdc    # 20 MHz
    assert "set_false_path -from [get_ports aresetn]" in xdc
    assert 'FREQUENCY PORT "aclk" 20 MHZ;' in (design / "p0_axi.lpf").read_text()
    # The content hash in the registers is the one a driver recomputes from the files.
    regmap = load_regmap(design)
    assert regmap.content_hash == directory_hash(design)
    assert regmap["HASH_0"].value == int(regmap.content_hash[:8], 16)


def test_shell_verilog_passes_verilator_lint(compact):
    _, design = compact
    out = subprocess.run(["verilator", "--lint-only", "--no-timing", *LINT_WAIVERS,
                          str(design / "p0_axi.v")], capture_output=True, text=True,
                         env=tools.verilator_env())
    assert out.returncode == 0, out.stderr[-2000:]


def test_two_prefixed_designs_link_into_one_verilator_build(compact, small, tmp_path):
    (_, a), (_, b) = compact, small
    top = tmp_path / "both.v"
    top.write_text("module both(input aclk);\nendmodule\n")
    out = subprocess.run(["verilator", "--lint-only", "--no-timing", *LINT_WAIVERS,
                          "-Wno-UNUSEDSIGNAL", "--top-module", "both", str(a / "p0_axi.v"),
                          str(b / "s1_axi.v"), str(top)], capture_output=True, text=True,
                         env=tools.verilator_env())
    assert out.returncode == 0, out.stderr[-2000:]


def fusesoc_sim(design: Path, tmp_path: Path) -> str:
    """Run the FuseSoC core's ``sim`` target (the generated Icarus bench) of ``design``;
    its output, the run asserted to have passed."""
    out = subprocess.run([str(FUSESOC), "--cores-root", str(design), "run", "--build-root",
                          str(tmp_path / "build"), "--target", "sim",
                          f"spinal-hw:accel:{design.name}_axi"], capture_output=True,
                         text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, (out.stdout + out.stderr)[-3000:]
    return out.stdout


def test_fusesoc_runs_the_generated_bench_on_icarus(compact, tmp_path):
    _, design = compact
    out = fusesoc_sim(design, tmp_path)
    assert "PASS: 56 action words exact" in out, out[-3000:]


def test_fusesoc_sets_up_the_synthesis_targets(compact, tmp_path):
    _, design = compact
    for target in ("synth_xilinx7", "synth_ecp5", "synth_ice40"):
        out = subprocess.run([str(FUSESOC), "--cores-root", str(design), "run", "--setup",
                              "--build-root", str(tmp_path / target), "--target", target,
                              "spinal-hw:accel:p0_axi"], capture_output=True, text=True,
                             cwd=tmp_path, timeout=120)
        assert out.returncode == 0, (target, (out.stdout + out.stderr)[-2000:])


def _cli(argv, capsys):
    code = main(argv)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    (["--shell", "pcie"], "--shell: 'pcie' is not a shell; expected one of none, axi"),
    (["--shell", "axi", "--name", "9lives"], "--name: '9lives' is not a Verilog identifier"),
    (["--name", "a-b"], "--name: 'a-b' is not a Verilog identifier"),
])
def test_bad_shell_or_name_is_one_line_exit_2_nothing_written(compact, tmp_path, capsys,
                                                             extra, message):
    artifact, _ = compact
    from quantize.artifact import save_artifact

    save_artifact(artifact, tmp_path / "a")
    code, err = _cli(["generate", "--artifact", str(tmp_path / "a"), *extra, "-o",
                      str(tmp_path / "rtl")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert not (tmp_path / "rtl").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]


@pytest.mark.parametrize("bus", [32, 96])
def test_shell_axi_refuses_an_external_bus_width_the_master_cannot_take(compact, tmp_path,
                                                                       capsys, bus):
    artifact, _ = compact
    from quantize.artifact import save_artifact

    save_artifact(artifact, tmp_path / "a")
    cfg = tmp_path / "ext.yaml"
    cfg.write_text(f"array:\n  columns: 16\n  weight_budget_kbit: 1\n"
                   f"  external_bus_bits: {bus}\n")
    code, err = _cli(["generate", "--artifact", str(tmp_path / "a"), "--config", str(cfg),
                      "--shell", "axi", "-o", str(tmp_path / "rtl")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert (f"array.external_bus_bits: {bus} is not a data width the AXI4 read master takes; "
            f"expected one of 64, 128, 256, 512, 1024") in err
    assert not (tmp_path / "rtl").exists()
    # The bare core takes any width: its port is not AXI.
    assert _cli(["generate", "--artifact", str(tmp_path / "a"), "--config", str(cfg),
                 "--shell", "none", "-o", str(tmp_path / "rtl")], capsys)[0] == 0


def test_name_prefixes_the_bare_core_and_shell_none_is_the_default(compact, tmp_path):
    artifact, _ = compact
    generate(artifact, tmp_path / "bare", shell="none", name="q7")
    text = (tmp_path / "bare" / "q7_accel.v").read_text()
    modules = re.findall(r"^module\s+(\\?\S+?)\s*\(", text, re.M)
    assert modules and all(m.lstrip("\\").startswith("q7_accel") for m in modules)
    assert json.loads((tmp_path / "bare" / "q7_accel.json").read_text())["top"] == "q7_accel"
    # A directory generate wrote under another name is still its own to replace.
    generate(artifact, tmp_path / "bare", shell="axi", name="q8")
    assert (tmp_path / "bare" / "q8_axi.v").is_file()
    assert not (tmp_path / "bare" / "q7_accel.v").exists()


def test_shell_none_is_the_bare_core_byte_for_byte(compact, tmp_path, capsys):
    artifact, _ = compact
    from quantize.artifact import save_artifact

    save_artifact(artifact, tmp_path / "a")
    assert _cli(["generate", "--artifact", str(tmp_path / "a"), "--shell", "none", "-o",
                 str(tmp_path / "rtl")], capsys)[0] == 0
    bare = ROOT / "rtl" / "compact"
    files = sorted(p.relative_to(bare) for p in bare.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(tmp_path / "rtl")
                           for p in (tmp_path / "rtl").rglob("*") if p.is_file())
    for rel in files:
        assert (bare / rel).read_bytes() == (tmp_path / "rtl" / rel).read_bytes(), rel


def test_committed_shell_regenerates_byte_for_byte(tmp_path):
    """`make rtl` writes the compact config's shell (default prefix) to rtl/compact_axi."""
    committed = sorted(p.relative_to(COMMITTED) for p in COMMITTED.rglob("*") if p.is_file())
    assert committed, "rtl/compact_axi is missing: run make rtl"
    artifact = untrained_artifact(load_config(CONFIGS / "compact.yaml"))
    generate(artifact, tmp_path / "rtl", shell="axi")
    fresh = sorted(p.relative_to(tmp_path / "rtl") for p in (tmp_path / "rtl").rglob("*")
                   if p.is_file())
    assert committed == fresh
    for rel in committed:
        assert (COMMITTED / rel).read_bytes() == (tmp_path / "rtl" / rel).read_bytes(), rel


def test_a_core_memory_32_bits_wide_loads_from_its_image(tmp_path):
    # Yosys writes a 32-bit constant in decimal and any other width in hex; the shell's
    # $readmemh rewrite of the core's initial blocks must read both.
    artifact, array = random_artifact(0)
    hw = HardwareParams.from_artifact(artifact, array)
    wide = [m for m in memimage.memories(hw) if m.width == 32]
    assert wide, "the case no longer has a 32-bit memory: pick another"
    out = tmp_path / "w32"
    generate(artifact, out, array, shell="axi", name="w32")
    text = (out / "w32_axi.v").read_text()
    for mem in wide:
        assert f'"{mem.name}.hex"}}, {mem.name}, 0, {mem.depth - 1});' in text
        rows = [int(line, 16) for line in (out / mem.file).read_text().split()]
        assert rows == list(mem.rows)
    xq = synthetic_words(artifact, 12, 5)
    run = run_axi(artifact, xq, array)
    assert np.array_equal(run.actions_int, GoldenModel(artifact)(xq).actions_int)


@pytest.mark.parametrize("d_in", [1, 2])
def test_fusesoc_bench_of_an_inference_of_one_or_two_token_words_passes(d_in, tmp_path):
    # The bench's early-TLAST packet was three words whatever T x d_in: with one word it
    # cannot end early, with two or three it was a late-TLAST or a whole packet, and the
    # bench failed a correct design on EARLY_TLAST_COUNT.
    net = NetworkConfig(d_in=d_in, hidden=2, blocks=0, integrator=2, d_out=1, timesteps=1,
                        layer_norm=False)
    _, artifact = quantised(net, 3)
    design = tmp_path / "t1"
    generate(artifact, design, ArrayConfig(columns=2), shell="axi", name="t1")
    out = fusesoc_sim(design, tmp_path)
    assert "PASS: 2 action words exact" in out, out[-3000:]
