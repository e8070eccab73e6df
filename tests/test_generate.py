"""Verilog generation: the committed RTL regenerates byte for byte, lints clean on
Verilator, and refuses designs it cannot build before writing anything."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from sim import tools
from spinal_hw.cli import main
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.errors import ConfigError, OutputError
from spinal_hw.generate import GENERATOR_SOURCES, TOP, generate

from .conftest import CONFIGS, ROOT, quantised

COMMITTED = ROOT / "rtl" / "compact"

# Amaranth's Verilog widens operands implicitly (WIDTH), puts each process's defaults before
# an incomplete casez (CASEINCOMPLETE), and the generator adds one "initial #1" time-0
# trigger per module (STMTDLY); every other Verilator warning is an error.
LINT_WAIVERS = ("-Wno-WIDTH", "-Wno-CASEINCOMPLETE", "-Wno-STMTDLY")


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    """The `make rtl` recipe, run in a temporary directory."""
    d = tmp_path_factory.mktemp("rtl")
    cfg = CONFIGS / "compact.yaml"
    assert main(["init", "--config", str(cfg), "--seed", "0", "-o", str(d / "c.pt")]) == 0
    assert main(["quantize", str(d / "c.pt"), "--config", str(cfg), "-o", str(d / "a")]) == 0
    assert main(["generate", "--artifact", str(d / "a"), "-o", str(d / "rtl")]) == 0
    return d / "rtl"


def test_committed_rtl_regenerates_byte_for_byte(regenerated):
    committed = sorted(p.relative_to(COMMITTED) for p in COMMITTED.rglob("*") if p.is_file())
    fresh = sorted(p.relative_to(regenerated) for p in regenerated.rglob("*") if p.is_file())
    assert committed == fresh
    for rel in committed:
        assert (COMMITTED / rel).read_bytes() == (regenerated / rel).read_bytes(), rel


def test_committed_rtl_passes_verilator_lint():
    out = subprocess.run(["verilator", "--lint-only", "--no-timing", *LINT_WAIVERS,
                          str(COMMITTED / f"{TOP}.v")], capture_output=True, text=True,
                         env=tools.verilator_env())
    assert out.returncode == 0, out.stderr[-2000:]


def test_json_describes_ports_and_memories():
    info = json.loads((COMMITTED / f"{TOP}.json").read_text())
    names = [p["name"] for p in info["ports"]]
    assert names[:2] == ["clk", "rst"]
    assert {"tokens__payload", "actions__payload", "cycles", "spike_counts"} <= set(names)
    weights = info["memories"]["weights"]
    lines = (COMMITTED / weights["file"]).read_text().split()
    assert len(lines) == weights["depth"]
    assert all(len(line) == (weights["width"] + 3) // 4 for line in lines)


def test_unbuildable_designs_fail_before_writing(tmp_path):
    net = NetworkConfig(d_in=3, hidden=4, blocks=1, integrator=3, d_out=2, residual=True,
                        persistent_state=True)
    _, artifact = quantised(net, 0)
    with pytest.raises(ConfigError, match=r"network\.persistent_state"):
        generate(artifact, tmp_path / "out")
    assert not (tmp_path / "out").exists()
    _, artifact = quantised(NetworkConfig(d_in=3, hidden=4, blocks=3, integrator=3, d_out=2,
                                          residual=True), 0, {"input_bits": 2})
    with pytest.raises(ConfigError, match=r"numerics.input_bits \(2\) must hold a residual"):
        generate(artifact, tmp_path / "out", ArrayConfig(columns=2))
    assert not (tmp_path / "out").exists()


def test_generation_cache_is_keyed_by_the_design(tmp_path, monkeypatch):
    from spinal_hw.generate import design_key, generated

    monkeypatch.setenv("SPINAL_GEN_CACHE", str(tmp_path / "cache"))
    net = NetworkConfig(d_in=4, hidden=5, blocks=1, integrator=4, d_out=2, timesteps=2)
    _, artifact = quantised(net, 1)
    _, other = quantised(net, 2)
    wide = ArrayConfig(columns=4)
    first, info = generated(artifact)
    again, _ = generated(artifact)
    assert first == again and info["parameters"]["columns"] == artifact.config.array.columns
    # The cached design is what generate() writes.
    generate(artifact, tmp_path / "direct")
    assert (first / f"{TOP}.v").read_bytes() == (tmp_path / "direct" / f"{TOP}.v").read_bytes()
    keys = {design_key(artifact), design_key(other), design_key(artifact, wide),
            design_key(artifact, ArrayConfig(columns=4, dataflow="row_parallel"))}
    assert len(keys) == 4
    assert generated(artifact, wide)[0] != first
    assert len(list((tmp_path / "cache").iterdir())) == 2


def test_external_weights_leave_the_chip_as_a_beat_image(tmp_path):
    net = NetworkConfig(d_in=4, hidden=5, blocks=1, integrator=4, d_out=2, timesteps=2)
    _, artifact = quantised(net, 1)
    array = ArrayConfig(columns=4, weight_budget_kbit=0, external_bus_bits=12)
    info = generate(artifact, tmp_path / "g", array)
    weights = info["memories"]["weights"]
    assert weights["external"] and weights["width"] == 12
    beats = (tmp_path / "g" / weights["file"]).read_text().split()
    assert len(beats) == weights["depth"] == info["parameters"]["weight_rows"] * 3
    assert not (tmp_path / "g" / "mem" / "weights.hex").exists()
    assert "wreq__payload" in (tmp_path / "g" / f"{TOP}.v").read_text()


def test_generate_replaces_only_a_design_unless_forced(tmp_path):
    _, artifact = quantised(NetworkConfig(d_in=3, hidden=4, blocks=1, integrator=3, d_out=2,
                                          timesteps=2), 0)
    out = tmp_path / "notes"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    with pytest.raises(OutputError, match=r"notes: exists and is not a directory spinal-hw "
                                          r"generate wrote; refusing to replace it \(pass "
                                          r"--force"):
        generate(artifact, out)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    generate(artifact, out, force=True)
    assert (out / f"{TOP}.v").is_file() and not (out / "notes.txt").exists()
    (out / "extra.txt").write_text("a previous design's stray file")
    generate(artifact, out)
    assert not (out / "extra.txt").exists()
    (tmp_path / "file.v").write_text("module m; endmodule\n")
    with pytest.raises(OutputError, match=r"file\.v: exists and is not a directory"):
        generate(artifact, tmp_path / "file.v", force=True)
    assert (tmp_path / "file.v").read_text() == "module m; endmodule\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.v", "notes"]


def test_generator_digest_covers_every_module_the_generator_imports():
    # A module missing from the digest would let the design cache serve Verilog of older
    # code: import the generator in a fresh interpreter and list what it pulled in.
    code = ("import sys, spinal_hw.generate\n"
            "print(' '.join(sorted(m for m in sys.modules if m.startswith('spinal_hw.'))))\n")
    loaded = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                            text=True).stdout.split()
    from .test_layers import FOUNDATION

    foundation = {f"spinal_hw.{name}" for name in FOUNDATION}
    shaping = {m.split(".")[1] + ".py" for m in loaded if m not in foundation}
    assert "core.py" in shaping and "feed.py" in shaping
    assert shaping <= set(GENERATOR_SOURCES), sorted(shaping - set(GENERATOR_SOURCES))
    here = ROOT / "spinal_hw"
    assert all((here / name).is_file() for name in GENERATOR_SOURCES)


def _bit_serial_artifact(tmp_path):
    """A tiny residual network whose config asks for bit-serial PEs, saved to disk."""
    import dataclasses

    from quantize.artifact import save_artifact

    net = NetworkConfig(d_in=3, hidden=4, blocks=2, integrator=3, d_out=2, timesteps=2,
                        residual=True)
    _, artifact = quantised(net, 0)
    config = artifact.config
    array = dataclasses.replace(config.array, columns=2, pe="bit_serial")
    artifact = dataclasses.replace(artifact, config=dataclasses.replace(config, array=array))
    tmp_path.mkdir(exist_ok=True)
    save_artifact(artifact, tmp_path / "art")
    return artifact


def test_only_bit_serial_designs_record_their_pes_and_planes(tmp_path):
    artifact = _bit_serial_artifact(tmp_path)
    info = generate(artifact, tmp_path / "bs")
    params = info["parameters"]
    assert json.loads((tmp_path / "bs" / f"{TOP}.json").read_text())["parameters"] == params
    # input words of input_bits planes, the spikes one, the residual counts (up to 3) two
    sources = [layer["source"] for layer in info["layers"]]
    want = [{"input": 8, "spikes": 1, "counts": 2}[s] for s in sources]
    assert "counts" in sources and "spikes" in sources
    assert params["pe"] == "bit_serial" and params["planes"] == want
    mult = generate(artifact, tmp_path / "mult", ArrayConfig(columns=2))
    assert "pe" not in mult["parameters"] and "planes" not in mult["parameters"]
    assert {k: v for k, v in params.items() if k not in ("pe", "planes")} == mult["parameters"]


def test_generate_shell_axi_takes_a_bit_serial_artifact(tmp_path, capsys):
    _bit_serial_artifact(tmp_path)
    out = tmp_path / "axi"
    assert main(["generate", "--artifact", str(tmp_path / "art"), "--shell", "axi", "-o",
                 str(out)]) == 0
    info = json.loads((out / "spinal_axi.json").read_text())
    assert info["parameters"]["pe"] == "bit_serial"
    assert info["shell"]["array"]["pe"] == "bit_serial"
    regs = json.loads((out / info["shell"]["regmap"]).read_text())
    pe = [r for r in regs["registers"] if r["name"] == "PE"]
    assert len(pe) == 1 and pe[0]["value"] == 1 and pe[0]["group"] == "param", pe
    assert "#define SPINAL_PE 1u" in (out / "spinal_regs.h").read_text()
    # The multiplying design of the same network has no PE register.
    mult = tmp_path / "mult"
    generate(_bit_serial_artifact(tmp_path / "m"), mult, ArrayConfig(columns=2), shell="axi")
    regs = json.loads((mult / "spinal_regs.json").read_text())
    assert "PE" not in {r["name"] for r in regs["registers"]}
