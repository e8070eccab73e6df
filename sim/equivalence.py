"""Lockstep equivalence of two generated designs: the same inputs, every output every cycle.

A generator change that claims to change no behaviour (a refactoring, a split into
components, a new code path that should give the same circuit) is checked here on the
Verilog itself, independently of the golden and cycle models: both designs run side by side
in one Verilator model, ``lockstep``, whose stimulus is drawn inside the simulation from a
seeded generator (no Python in the cycle loop), and every output port of the two is compared
on every cycle. The stimulus needs no knowledge of the network:

- ``rst`` is held for the first cycles, then drawn once in ``reset_every`` cycles on average,
  so inferences are also cut at random points;
- every other input is random on every cycle: the token words and their ``valid``, the
  ``ready`` of the action stream (3 in 4 cycles for a ``valid`` or ``ready``);
- a design with the external weight port gets a memory that accepts ``wreq`` on random
  cycles and returns ``beats_per_row`` random beats per request on ``wrsp``, in order, at
  random times (the port's protocol; the beats' contents do not matter when both designs see
  the same); ``max_outstanding`` caps the requests it holds unanswered (none by default).

The two designs must have the same ports (``spinal_accel.json``), not the same top: their
Verilog is renamed (every identifier holding a design's own top's name takes the first
design's with a ``gold_`` or ``gate_`` prefix, so designs generated with other ``--name``
prefixes compare too) so that both elaborate in one model; :file:`sim/lockstep_main.cpp`
drives the clock and stops at the first cycle on which an output differs. Equal outputs
over a run are evidence, not a proof: the bench reports the cycles, inferences and action
words it covered.
"""

from __future__ import annotations

import json
import re
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim import compiled, runner
from spinal_hw.errors import InputError, SimulatorError
from spinal_hw.paths import design_description

__all__ = ["MAIN", "MAX_CYCLES", "LockstepResult", "lockstep", "lockstep_verilog"]

#: The C++ main of the lockstep model.
MAIN = Path(__file__).with_name("lockstep_main.cpp")
_TOP = "lockstep"
#: Cycles of reset before the first draw.
_BOOT = 4
#: The mask of differing outputs is one 64-bit word.
_MAX_OUTPUTS = 64
#: The most cycles a run takes: its C++ main counts them in an ``int64_t`` (and its
#: ``strtoull`` would saturate anything past 64 bits without a word).
MAX_CYCLES = 2 ** 63 - 1


@dataclass(frozen=True)
class LockstepResult:
    """What one lockstep run covered and where (if anywhere) the designs parted.

    Attributes
    ----------
    cycles : int
        Cycles run: all asked for, or up to the first difference.
    inferences, actions : int
        Inferences completed (``done`` pulses) and action words taken, by the first design.
    resets : int
        Resets drawn after the first.
    mismatch_cycle : int or None
        The first cycle on which an output differed.
    mismatched : tuple of str
        The outputs that differed on that cycle.
    """

    cycles: int
    inferences: int
    actions: int
    resets: int
    mismatch_cycle: int | None
    mismatched: tuple[str, ...]

    @property
    def equal(self) -> bool:
        return self.mismatch_cycle is None

    def to_dict(self) -> dict[str, Any]:
        return {"equal": self.equal, "cycles": self.cycles, "inferences": self.inferences,
                "actions": self.actions, "resets": self.resets,
                "mismatch_cycle": self.mismatch_cycle, "mismatched": list(self.mismatched)}


#: A Verilog (and C) identifier: what a port or top name must be to go into the bench.
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
#: The widest port the bench drives (its random words are drawn 64 bits at a time).
_MAX_WIDTH = 1 << 16
#: The description ``spinal-hw generate`` writes without ``--name``.
_DEFAULT_INFO = "spinal_accel.json"


def _description(rtl_dir: Path) -> Path:
    """The ``<top>.json`` of ``rtl_dir`` that names its own top (``spinal_accel.json``, or
    ``foo_accel.json`` of ``generate --name foo``); ``spinal_accel.json`` when none does, so
    that the refusal names the file a user would look for."""
    if not rtl_dir.is_dir():
        raise SimulatorError(f"{rtl_dir}: not a directory (give a `spinal-hw generate` "
                             f"output directory)")
    found = design_description(rtl_dir, prefer=_DEFAULT_INFO)
    return rtl_dir / _DEFAULT_INFO if found is None else found[0]


def _checked_ports(path: Path, ports: Any) -> list[dict[str, Any]]:
    # The names and widths go into the bench's Verilog as they are: a damaged description
    # must not reach Verilator (or the bench generator's own indexing) as a traceback.
    if not isinstance(ports, list) or not ports:
        raise SimulatorError(f"{path}: 'ports' must be a list of ports, not {str(ports)[:40]}")
    for port in ports:
        ok = (isinstance(port, dict) and isinstance(port.get("name"), str)
              and _IDENTIFIER.fullmatch(port["name"]) is not None
              and port.get("direction") in ("in", "out")
              and type(port.get("width")) is int and 1 <= port["width"] <= _MAX_WIDTH)
        if not ok:
            raise SimulatorError(f"{path}: in 'ports', {str(port)[:60]} is not a port (a "
                                 f"Verilog name, direction in or out, width 1..{_MAX_WIDTH})")
    return ports


def _describe(rtl_dir: Path) -> dict[str, Any]:
    path = _description(rtl_dir)
    try:
        data = json.loads(path.read_text())
        top, ports, params = data["top"], data["ports"], data["parameters"]
    except FileNotFoundError:
        # Said as "not a generated design's description" of a file that is not there.
        raise SimulatorError(f"{path}: missing, so {rtl_dir} holds no generated design (give "
                             "a `spinal-hw generate` output directory)") from None
    except (OSError, ValueError, KeyError, TypeError):
        raise SimulatorError(f"{path}: not a generated design's description (no readable "
                             "top, ports and parameters; write it with `spinal-hw generate`)"
                             ) from None
    if "shell" in data:
        raise SimulatorError(f"{path}: an AXI shell (`generate --shell axi`); lockstep compares "
                             f"bare cores, generated without --shell")
    if not isinstance(top, str) or not _IDENTIFIER.fullmatch(top):
        raise SimulatorError(f"{path}: 'top' must be a Verilog identifier, not {top!r}")
    beats = params.get("beats_per_row", 1) if isinstance(params, dict) else None
    if type(beats) is not int or beats < 1:
        raise SimulatorError(f"{path}: 'parameters' must be a mapping whose beats_per_row "
                             f"(if any) is a positive integer, not {str(params)[:60]}")
    return {"top": top, "ports": _checked_ports(path, ports), "parameters": params,
            "verilog": rtl_dir / f"{top}.v"}


def _port_difference(gold: list[dict[str, Any]], gate: list[dict[str, Any]]) -> str:
    g = {p["name"]: (p["direction"], p["width"]) for p in gold}
    t = {p["name"]: (p["direction"], p["width"]) for p in gate}
    parts = []
    if only := [n for n in g if n not in t]:
        parts.append("only in the first: " + ", ".join(only))
    if only := [n for n in t if n not in g]:
        parts.append("only in the second: " + ", ".join(only))
    if other := [f"{n} {g[n][0]} {g[n][1]} -> {t[n][0]} {t[n][1]}" for n in g
                 if n in t and g[n] != t[n]]:
        parts.append("changed: " + ", ".join(other))
    return "; ".join(parts) or "the same ports in another order"


def _renamed(verilog: Path, top: str, name: str) -> str:
    """The Verilog with every identifier holding ``top`` renamed to ``name``: module names
    and their instantiations (``top``, ``\\top.sub``) move out of each other's way; a
    consistent renaming of whole identifiers changes no behaviour. It substitutes within
    lines, so a line of the renamed text is that line of ``verilog``."""
    try:
        text = verilog.read_text()
    except OSError as exc:
        raise SimulatorError(f"{verilog}: cannot read the design's Verilog ({exc.strerror})"
                             ) from None
    return re.sub(rf"(?<![\w$]){re.escape(top)}(?![\w$])", name, text)


def _user_paths(message: str, copies: dict[Path, Path]) -> str:
    """``message`` with each renamed copy's path (as given and resolved, the build resolves
    its sources) replaced by the path of the design's Verilog it was made from."""
    for copy, original in copies.items():
        for name in dict.fromkeys((str(copy.resolve()), str(copy))):
            message = message.replace(name, str(original))
    return message


class _OutOfBits(SimulatorError):
    """The reset draw and the handshakes need more than the 64 random bits of a cycle."""


def lockstep_verilog(ports: list[dict[str, Any]], top: str, *, beats_per_row: int = 1,
                     reset_every: int = 1 << 16, max_outstanding: int | None = None) -> str:
    """The ``lockstep`` module: ``gold_<top>`` and ``gate_<top>`` on shared random inputs.

    Ports: ``clk``, ``seed`` (64 bits, read on the first edge) in; ``mismatch`` (one bit per
    output of the designs, in ``ports`` order), ``done_pulse``, ``action_fire`` and
    ``reset_drawn`` (the first design's) out.

    Raises
    ------
    InputError
        ``reset_every`` so large that its draw leaves too few of the 64 random bits of a
        cycle for the design's handshakes (naming the largest that fits).
    SimulatorError
        A design the bench cannot drive (no clk/rst, too many outputs or handshakes).
    """
    if reset_every < 2 or reset_every & (reset_every - 1):
        raise ValueError(f"reset_every must be a power of two of at least 2, not {reset_every}")
    try:
        return _lockstep_text(ports, top, beats_per_row, reset_every, max_outstanding)
    except _OutOfBits:
        bits = reset_every.bit_length() - 1
        # The largest rate that fits, if any (text only: each try takes microseconds).
        fits = next((k for k in range(bits - 1, 0, -1)
                     if _fits(ports, top, beats_per_row, 1 << k, max_outstanding)), None)
        if fits is None:
            raise
        raise InputError(f"--reset-every 2**{bits} takes {bits} of the 64 random bits a "
                         f"cycle draws and leaves too few for {top}'s handshakes; give at "
                         f"most 2**{fits}") from None


def _fits(ports: list[dict[str, Any]], top: str, beats_per_row: int, reset_every: int,
          max_outstanding: int | None) -> bool:
    try:
        _lockstep_text(ports, top, beats_per_row, reset_every, max_outstanding)
    except _OutOfBits:
        return False
    return True


def _lockstep_text(ports: list[dict[str, Any]], top: str, beats_per_row: int,
                   reset_every: int, max_outstanding: int | None = None) -> str:
    if beats_per_row < 1:
        raise ValueError(f"beats_per_row must be at least 1, not {beats_per_row}")
    if max_outstanding is not None and not 1 <= max_outstanding < 1 << 16:
        raise ValueError(f"max_outstanding must be in 1..65535, not {max_outstanding}")
    inputs = [p for p in ports if p["direction"] == "in"]
    outputs = [p for p in ports if p["direction"] == "out"]
    names = {p["name"] for p in ports}
    if not {"clk", "rst"} <= {p["name"] for p in inputs}:
        raise SimulatorError(f"{top}: the lockstep bench needs clk and rst inputs")
    if len(outputs) > _MAX_OUTPUTS:
        raise SimulatorError(f"{top}: {len(outputs)} outputs; the lockstep bench compares "
                             f"at most {_MAX_OUTPUTS}")
    external = "wreq__valid" in names
    reset_bits = reset_every.bit_length() - 1
    lines = [
        "// Generated by sim/equivalence.py: two designs on the same random inputs.",
        f"module {_TOP}(input wire clk, input wire [63:0] seed,",
        f"                output wire [{len(outputs) - 1}:0] mismatch,",
        "                output wire done_pulse, output wire action_fire,",
        "                output wire reset_drawn);",
        "  function automatic [63:0] mix64(input [63:0] x);",
        "    reg [63:0] z;",
        "    begin",
        "      z = (x ^ (x >> 30)) * 64'hbf58476d1ce4e5b9;",
        "      z = (z ^ (z >> 27)) * 64'h94d049bb133111eb;",
        "      mix64 = z ^ (z >> 31);",
        "    end",
        "  endfunction",
        "  reg [63:0] state = 64'd0;",
        "  reg started = 1'b0;",
        f"  reg [2:0] boot = 3'd{_BOOT};",
        "  always @(posedge clk) begin",
        "    state <= started ? state + 64'h9e3779b97f4a7c15 : seed;",
        "    started <= 1'b1;",
        "    if (boot != 3'd0) boot <= boot - 3'd1;",
        "  end",
    ]
    bit = reset_bits  # the next free bit of r0: the 3-in-4 handshakes
    nxt = 1

    def chance() -> str:
        nonlocal bit
        if bit + 2 > 64:
            raise _OutOfBits(f"{top}: too many handshake inputs for the lockstep bench")
        expr = f"(r0[{bit + 1}:{bit}] != 2'd0)"
        bit += 2
        return expr

    def random_bits(width: int) -> str:
        nonlocal nxt
        n = (width + 63) // 64
        parts = ", ".join(f"r{nxt + i}" for i in reversed(range(n)))
        nxt += n
        return f"{{{parts}}}" if n > 1 else parts

    drive: dict[str, str] = {}
    for p in inputs:
        name, width = p["name"], p["width"]
        if name in ("clk", "rst"):
            continue
        if external and name == "wrsp__valid":
            drive[name] = f"(outstanding != 16'd0) & {chance()}"
        elif external and name == "wreq__ready" and max_outstanding is not None:
            drive[name] = f"(outstanding < 16'd{max_outstanding}) & {chance()}"
        elif name.endswith("__valid") or name.endswith("__ready"):
            drive[name] = chance()
        else:
            drive[name] = f"{random_bits(width)}[{width - 1}:0]"
    # r0 holds the reset draw and the handshakes; r1 up the data words, as many as drawn.
    lines.append("  // Word k of this cycle's random bits.")
    for k in range(nxt):
        lines.append(f"  wire [63:0] r{k} = mix64(state ^ 64'd{k * 0x2545F4914F6CDD1D % 2**64});")
    drawn = f"(r0[{reset_bits - 1}:0] == {reset_bits}'d0)"
    lines += [f"  wire rst = (boot != 3'd0) | {drawn};",
              f"  assign reset_drawn = (boot == 3'd0) & {drawn};"]
    if external:
        lines += ["  reg [15:0] outstanding = 16'd0;", "  reg [15:0] beat = 16'd0;"]
    for p in inputs:
        if p["name"] in drive:
            lines.append(f"  wire [{p['width'] - 1}:0] i_{p['name']} = {drive[p['name']]};")
    for p in outputs:
        for side in ("g", "t"):
            lines.append(f"  wire [{p['width'] - 1}:0] {side}_{p['name']};")
    if external:
        # The memory (its registers above): requests counted, beats_per_row beats returned
        # per request in order.
        rsp_ready = "g_wrsp__ready" if "wrsp__ready" in names else "1'b1"
        lines += [
            "  wire req_fire = g_wreq__valid & i_wreq__ready;",
            f"  wire rsp_fire = i_wrsp__valid & {rsp_ready};",
            f"  wire row_done = rsp_fire & (beat == 16'd{beats_per_row - 1});",
            "  always @(posedge clk) begin",
            "    if (rst) begin",
            "      outstanding <= 16'd0;",
            "      beat <= 16'd0;",
            "    end else begin",
            "      outstanding <= outstanding + {15'd0, req_fire} - {15'd0, row_done};",
            "      if (rsp_fire) beat <= row_done ? 16'd0 : beat + 16'd1;",
            "    end",
            "  end",
        ]
    for side, prefix in (("g", "gold_"), ("t", "gate_")):
        conns = [".clk(clk)", ".rst(rst)"]
        conns += [f".{n}(i_{n})" for n in drive]
        conns += [f".{p['name']}({side}_{p['name']})" for p in outputs]
        lines.append(f"  {prefix}{top} {side}_dut (" + ", ".join(conns) + ");")
    for i, p in enumerate(outputs):
        lines.append(f"  assign mismatch[{i}] = g_{p['name']} != t_{p['name']};")
    fire = ("g_actions__valid & i_actions__ready"
            if "actions__valid" in names and "actions__ready" in drive else "1'b0")
    done = "g_done" if "done" in names else "1'b0"
    lines += [
        "  reg done_q = 1'b0;",
        f"  always @(posedge clk) done_q <= {done};",
        f"  assign done_pulse = {done} & ~done_q & ~rst;",
        f"  assign action_fire = {fire} & ~rst;",
        "endmodule",
    ]
    return "\n".join(lines) + "\n"


def lockstep(gold: str | Path, gate: str | Path, cycles: int, seed: int = 1, *,
             reset_every: int = 1 << 16, max_outstanding: int | None = None,
             optimize: bool = True,
             cache_dir: runner.PathLike | None = None,
             timeout_s: float = runner.DEFAULT_TIMEOUT_S) -> LockstepResult:
    """Run the generated designs in ``gold`` and ``gate`` (``spinal-hw generate`` folders)
    in lockstep for ``cycles`` cycles on the inputs drawn from ``seed``.

    Raises
    ------
    SimulatorError
        A folder without a readable description or Verilog, designs with different ports, or
        a build or run that failed.
    """
    if not 1 <= cycles <= MAX_CYCLES:
        raise ValueError(f"cycles must be in [1, {MAX_CYCLES}], not {cycles}")
    a, b = _describe(Path(gold)), _describe(Path(gate))
    if a["ports"] != b["ports"]:
        raise SimulatorError(f"{gate}: its ports differ from {gold}'s ("
                             f"{_port_difference(a['ports'], b['ports'])})")
    # Each side's own top is renamed to gold_<top> and gate_<top> of one name (the first
    # design's): designs generated with other --name prefixes compare as well as two of one.
    top = a["top"]
    outputs = [p["name"] for p in a["ports"] if p["direction"] == "out"]
    beats = int(a["parameters"].get("beats_per_row", 1))
    with tempfile.TemporaryDirectory(prefix="spinal-lockstep-") as tmp:
        srcs = []
        # The renamed copies lie in a directory deleted below: a build error naming one must
        # name the user's file instead (its line numbers hold, _renamed keeps the lines).
        copies = {}
        for prefix, d in (("gold_", a), ("gate_", b)):
            path = Path(tmp) / f"{prefix}{top}.v"
            path.write_text(_renamed(d["verilog"], d["top"], prefix + top))
            srcs.append(path)
            copies[path] = d["verilog"]
        bench = Path(tmp) / f"{_TOP}.v"
        bench.write_text(lockstep_verilog(a["ports"], top, beats_per_row=beats,
                                          reset_every=reset_every,
                                          max_outstanding=max_outstanding))
        srcs.append(bench)
        try:
            build = compiled.build_executable(srcs, MAIN, _TOP, kind="lockstep",
                                              label=f"{gold} against {gate}",
                                              optimize=optimize, cache_dir=cache_dir,
                                              timeout_s=timeout_s)
        except SimulatorError as err:
            raise SimulatorError(_user_paths(str(err), copies)) from None
    exe = build.build_dir / compiled.EXE
    try:
        proc = subprocess.run([str(exe), str(cycles), str(seed)], capture_output=True,
                              text=True, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        raise SimulatorError(f"lockstep run of {gold} against {gate} ran past the "
                             f"{timeout_s:g} s wall-clock timeout") from None
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise SimulatorError(f"lockstep run of {gold} against {gate} failed with status "
                             f"{proc.returncode}: {tail}")
    try:
        out = json.loads(proc.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        raise SimulatorError(f"lockstep run of {gold} against {gate} printed no result: "
                             f"{proc.stdout[-200:]!r}") from None
    first = out["first_mismatch"]
    mask = out["mismatch_mask"]
    return LockstepResult(
        cycles=out["cycles"], inferences=out["inferences"], actions=out["actions"],
        resets=out["resets"], mismatch_cycle=None if first < 0 else first,
        mismatched=tuple(n for i, n in enumerate(outputs) if mask >> i & 1))
