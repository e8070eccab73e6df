"""X-initialisation cannot hide a reset bug: the compiled Verilator harness builds with
``--x-assign fast --x-initial fast``, which sets every uninitialised variable to whatever is
fastest (zero) instead of X. A register whose reset is missing then still starts at its
initial value, so a run from time 0 passes; the reset test (a reset in the middle of an
inference, ``reset_at``) must fail on such a design, and pass on the real one.
"""

from __future__ import annotations

import re
import shutil

import pytest

import sim.verilog_backend as verilog_backend
from quantize.latents import synthetic_latents
from sim import compiled
from spinal_hw.generate import TOP

from .test_verilog_backend import check, random_artifact

#: The register whose reset the broken design lacks: the controller's state.
REGISTER = "fsm_state"


def drop_reset(text: str, register: str) -> str:
    """``text`` (Amaranth's Verilog) with the synchronous reset of ``register`` removed.

    Amaranth computes a register's next value in an ``always @*`` block (``\\$N = reg;`` then
    the logic, then ``if (rst) begin \\$N = init; end``) and assigns ``reg <= \\$N`` on the
    clock; deleting that ``if (rst)`` leaves the register running through a reset.
    """
    nxt = re.search(rf"^\s*{register} <= (\\\$\d+) ;$", text, re.MULTILINE)
    assert nxt, f"no clocked assignment of {register}"
    name = re.escape(nxt.group(1))
    start = re.search(rf"^\s*{name}  = {register};$", text, re.MULTILINE)
    assert start, f"no next-state block of {register}"
    reset = re.compile(rf"^\s*if \(rst\) begin\n\s*{name}  = [^;]+;\n\s*end\n", re.MULTILINE)
    found = reset.search(text, start.end())
    assert found, f"no reset of {register}"
    return text[:found.start()] + text[found.end():]


@pytest.fixture
def broken_design(monkeypatch, tmp_path):
    """Make :mod:`sim.verilog_backend` simulate a copy of the generated design whose
    :data:`REGISTER` ignores reset."""
    real = verilog_backend.generated

    def generated(artifact, array=None):
        design, info = real(artifact, array)
        copy = tmp_path / "broken-design"
        if not copy.exists():
            shutil.copytree(design, copy)
            top = copy / f"{TOP}.v"
            top.write_text(drop_reset(top.read_text(), REGISTER))
        return copy, info

    monkeypatch.setattr(verilog_backend, "generated", generated)


def test_the_build_initialises_x_fast():
    """The flags this test is about are those of every compiled harness build."""
    args = " ".join(compiled.OPT_ARGS)
    assert "-O3" in args and "--x-assign fast" in args and "--x-initial fast" in args


def test_reset_test_passes_on_the_real_design(tmp_path):
    artifact, array = random_artifact(0)
    latents = synthetic_latents(10, 1, artifact.layers[0].n_in, 2)
    check(artifact, array, latents, "verilator", tmp_path, reset_at=60)


def test_reset_test_fails_on_a_design_with_a_missing_reset(broken_design, tmp_path):
    artifact, array = random_artifact(0)
    latents = synthetic_latents(10, 1, artifact.layers[0].n_in, 2)
    # From time 0 the broken register starts at its initial value: the bug does not show.
    check(artifact, array, latents, "verilator", tmp_path / "plain")
    # A reset at cycle 60 lands inside the first inference; the state machine runs on.
    with pytest.raises(AssertionError):
        check(artifact, array, latents, "verilator", tmp_path / "reset", reset_at=60)


def test_drop_reset_removes_exactly_one_reset():
    text = ("  always @(posedge clk)\n    fsm_state <= \\$9 ;\n  always @* begin\n"
            "    \\$9  = fsm_state;\n    if (go) \\$9  = 4'h1;\n    if (rst) begin\n"
            "      \\$9  = 4'h0;\n    end\n  end\n")
    out = drop_reset(text, "fsm_state")
    assert "if (rst)" not in out and "if (go)" in out
    assert out.count("\\$9") == 3
