"""GTKWave save files (sim/gtkw.py): `verify --waves` on the AXI shell writes a VCD and a
``.gtkw`` whose every signal exists in the dump, grouped as the streams, the register bus and
the sequencer state, the state shown by the names of the generator's own FSM."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from quantize.artifact import save_artifact
from quantize.flow import untrained_artifact
from sim.gtkw import INTERFACES, OTHER_PORTS, verilog_hierarchy
from spinal_hw.config import load_config

from .conftest import CONFIGS
from .test_cli import cli


def vcd_signals(path):
    """Every signal of a VCD's header, as GTKWave names it (``a.b.c[7:0]``), with its
    identifier code; and the values each code takes (binary strings)."""
    scopes, names, values = [], {}, {}
    with open(path) as f:
        for line in f:
            words = line.split()
            if words[:1] == ["$scope"]:
                scopes.append(words[2])
            elif words[:1] == ["$upscope"]:
                scopes.pop()
            elif words[:1] == ["$var"]:
                width, code, name = int(words[2]), words[3], words[4]
                if width > 1 and not words[5].startswith("["):
                    name += f"[{width - 1}:0]"
                elif width > 1:
                    name += words[5]
                names[".".join([*scopes, name])] = code
            elif words[:1] == ["$enddefinitions"]:
                break
        wanted = set(names.values())
        for line in f:
            if line.startswith("b"):
                value, code = line[1:].split()
                if code in wanted:
                    values.setdefault(code, set()).add(int(value, 2))
    return names, values


@pytest.fixture(scope="module")
def waves(tmp_path_factory):
    d = tmp_path_factory.mktemp("waves")
    save_artifact(untrained_artifact(load_config(CONFIGS / "compact.yaml")), d / "art")
    return d


def test_verify_waves_on_the_shell_writes_a_save_file_of_the_dumps_signals(waves, capsys):
    vcd = waves / "one.vcd"
    assert cli("verify", "--artifact", waves / "art", "--sim", "verilator-axi", "--vectors", 2,
               "--vector", 1, "--waves", vcd, "--json") == 0
    out = json.loads(capsys.readouterr().out)
    assert out["bit_exact"] and out["vectors"] == 1
    gtkw = waves / "one.gtkw"
    assert out["gtkw"] == str(gtkw)
    lines = gtkw.read_text().splitlines()
    assert f'[dumpfile] "{vcd.resolve()}"' in lines
    signals = [ln for ln in lines if ln and ln[0] not in "@-[*^"]
    names, values = vcd_signals(vcd)
    missing = [s for s in signals if s not in names]
    assert not missing, missing
    # Groups: each interface of the shell, the other ports, the sequencer state; each opened
    # and closed (GTKWave's group begin and end flags).
    groups = [ln[1:] for ln in lines if ln.startswith("-")]
    # (No AXI4 master: the compact config's weights are on chip.)
    present = [(p, name) for p, name in INTERFACES if p != "m_axi_"]
    expected = [name for _, name in present] + [OTHER_PORTS, "sequencer state"]
    assert groups == [g for g in expected for _ in range(2)]
    begins = [lines[k + 1] for k, ln in enumerate(lines) if ln == "@800200"]
    ends = [lines[k + 1] for k, ln in enumerate(lines) if ln == "@1000200"]
    assert begins == ends == [f"-{g}" for g in expected]
    assert not any(".m_axi_" in sig for sig in signals)
    for prefix, name in present:
        start = lines.index(f"-{name}")
        body = lines[start + 1:lines.index(f"-{name}", start + 1)]
        got = [ln.rsplit(".", 1)[-1] for ln in body if ln[0] not in "@-^"]
        assert got and all(g.startswith(prefix) for g in got), name
    assert "TOP.spinal_axi.s_axis_tdata[7:0]" in signals
    assert "TOP.spinal_axi.s_axil_rdata[31:0]" in signals
    # The state register, translated by a filter file that names every value it takes.
    state = [s for s in signals if s.startswith("TOP.spinal_axi.core.sequencer.")]
    assert len(state) == 1 and re.search(r"state\[\d+:0\]$", state[0])
    k = lines.index(state[0])
    assert lines[k - 2] == "@2024" and lines[k - 1].startswith("^1 ")
    table = dict(ln.split(" ", 1) for ln in Path(lines[k - 1][3:]).read_text().splitlines())
    assert table["0"] == "LOAD" and "OUTPUT" in table.values()
    taken = values[names[state[0]]]
    assert len(taken) > 3 and {str(v) for v in taken} <= set(table)


def test_the_hierarchy_follows_instances_with_parameters():
    text = """\
module top(a);
  \\top.core  #(.MEM_DIR(MEM_DIR)) core (
    .a(a)
  );
endmodule
module \\top.core (a);
  \\top.core.sequencer  sequencer (
    .a(a)
  );
  wire x;
endmodule
module \\top.core.sequencer (a);
  reg [2:0] fsm_state = 3'h0;
endmodule
"""
    tree = verilog_hierarchy(text, "top")
    assert list(tree) == ["core", "core.sequencer"]
    assert tree["core.sequencer"][0] == "top.core.sequencer"
    with pytest.raises(ValueError, match="no module 'other'"):
        verilog_hierarchy(text, "other")


def test_a_file_beside_the_waveform_that_is_not_a_filter_file_is_kept(waves, capsys):
    """The state register's filter file (`<stem>.fsm_state.txt`) replaced whatever was there."""
    notes = waves / "two.fsm_state.txt"
    notes.write_text("my notes about run two\n")
    code = cli("verify", "--artifact", waves / "art", "--sim", "verilator-axi", "--vectors", 1,
               "--waves", waves / "two.vcd", "--json")
    err = capsys.readouterr().err
    assert code == 2 and "two.fsm_state.txt: exists and is not a GTKWave filter file" in err, err
    assert notes.read_text() == "my notes about run two\n"
