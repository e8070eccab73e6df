"""GTKWave save files (``.gtkw``) for waveforms of the AXI shell, from the design itself.

``spinal-hw verify --sim verilator-axi --waves W.vcd`` writes the waveform and, beside it,
``W.gtkw``: opened with ``gtkwave W.gtkw`` it shows, in groups,

- the token stream (``s_axis_*``), the action stream (``m_axis_*``), the AXI4-Lite
  register bus (``s_axil_*``) and, with external weights, the AXI4 read master
  (``m_axi_*``): the shell's ports as its ``<top>.json`` lists them, grouped by their AMBA
  interface prefix, with the clock, the reset and the interrupt;
- the sequencer state: the state register(s) of the sequencer instance, found by walking the
  generated Verilog's module instances from the top, shown by state name through a
  translate filter file (``W.fsm_state.txt``) whose names come from elaborating the
  generator's own sequencer (Amaranth's FSM decoder), so they are the design's, not a copy.

Nothing here lists a signal by hand: a renamed port or state register changes the save file
with the design (tests/test_gtkw.py checks that every name in it exists in the dump).

The flags are GTKWave's trace flags (``src/analyzer.h``): hex, binary, decimal, right
justified, translated by a filter file, and the blank group begin and end markers.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spinal_hw.fsutil import atomic_file

__all__ = ["Group", "Trace", "design_groups", "is_filter_file", "save_file_path",
           "sequencer_states", "verilog_hierarchy", "write_save_file"]

_HEX, _DEC, _BIN, _RJUSTIFY, _BLANK = 0x2, 0x4, 0x8, 0x20, 0x200
_FTRANSLATED, _GRP_BEGIN, _GRP_END = 0x2000, 0x800000, 0x1000000

#: The shell's interfaces, by port-name prefix (the AMBA names of spinal_hw/shell/axi.py).
INTERFACES = (("s_axis_", "token stream (AXI4-Stream slave s_axis)"),
              ("m_axis_", "action stream (AXI4-Stream master m_axis)"),
              ("s_axil_", "register bus (AXI4-Lite slave s_axil)"),
              ("m_axi_", "weight reads (AXI4 master m_axi, external weights only)"))
#: The group of the ports of no interface (clock, reset, interrupt).
OTHER_PORTS = "clock, reset, interrupt"
#: The instance whose state registers form the last group (``m.submodules.sequencer``).
SEQUENCER = "sequencer"

_MODULE = re.compile(r"^module\s+(\\\S+|\w+)\s*\(", re.M)
# An instance line: module name, an optional parameter list ``#(...)``, instance name.
_INSTANCE = re.compile(r"^\s+(\\\S+|\w+)\s+(?:#\(.*\)\s*)?(\w+)\s*\(\s*$", re.M)
_REG = re.compile(r"^\s*reg\s+(?:\[(\d+):(\d+)\]\s+)?(\w+)\b", re.M)


@dataclass(frozen=True)
class Trace:
    """One signal of the save file: its path below the dump's root, its width, the filter
    file that names its values (or None)."""

    path: str
    width: int
    names: dict[int, str] | None = None


@dataclass
class Group:
    name: str
    traces: list[Trace] = field(default_factory=list)


def save_file_path(waves: str | Path) -> Path:
    """The save file of waveform ``waves``: the same name, ``.gtkw``."""
    return Path(waves).with_suffix(".gtkw")


def verilog_hierarchy(text: str, top: str) -> dict[str, tuple[str, str]]:
    """Every instance below ``top`` in Verilog ``text``: dotted instance path (``core``,
    ``core.sequencer``) -> ``(module name, module body)``."""
    starts = [(m.group(1), m.start()) for m in _MODULE.finditer(text)]
    bodies = {}
    for name, start in starts:
        end = text.find("\nendmodule", start)
        bodies[name.lstrip("\\")] = text[start:end if end >= 0 else len(text)]
    if top not in bodies:
        raise ValueError(f"the Verilog has no module {top!r}")
    found: dict[str, tuple[str, str]] = {}

    def walk(module: str, prefix: str) -> None:
        for m in _INSTANCE.finditer(bodies[module]):
            child = m.group(1).lstrip("\\")
            if child in bodies:
                path = f"{prefix}{m.group(2)}"
                found[path] = (child, bodies[child])
                walk(child, f"{path}.")

    walk(top, "")
    return found


def sequencer_states(hw) -> dict[str, dict[int, str]]:
    """The sequencer's FSM state names by encoding, per state register name, from
    Amaranth's decoder of the generator's own sequencer for ``hw`` (a
    :class:`~spinal_hw.params.HardwareParams`; elaborating it takes tens of ms)."""
    from amaranth.hdl import Fragment

    from spinal_hw.sequencer import Sequencer

    frag = Fragment.get(Sequencer(hw), None)
    out: dict[str, dict[int, str]] = {}
    for stmts in frag.statements.values():
        for stmt in stmts:
            for sig in stmt._lhs_signals():
                if sig.name in out or not sig.name.endswith("state") or sig.decoder is None:
                    continue
                names = {}
                for value in range(1 << len(sig)):
                    try:
                        # Amaranth's FSM decoder says "NAME/value".
                        names[value] = sig.decoder(value).rsplit("/", 1)[0]
                    except KeyError:
                        break
                out[sig.name] = names
    return out


def design_groups(design: Path, info: dict[str, Any],
                  states: dict[str, dict[int, str]] | None = None) -> list[Group]:
    """The save file's groups for the generated shell in ``design`` (``info``: its
    ``<top>.json``), paths below the top module; ``states`` names the values of the
    sequencer's state registers (:func:`sequencer_states`)."""
    groups = [Group(name) for _, name in INTERFACES] + [Group(OTHER_PORTS)]
    for port in info["ports"]:
        for k, (prefix, _) in enumerate(INTERFACES):
            if port["name"].startswith(prefix):
                groups[k].traces.append(Trace(port["name"], port["width"]))
                break
        else:
            groups[-1].traces.append(Trace(port["name"], port["width"]))
    text = (design / f"{info['top']}.v").read_text()
    seq = Group("sequencer state")
    for path, (_, body) in verilog_hierarchy(text, info["top"]).items():
        if path.rsplit(".", 1)[-1] != SEQUENCER:
            continue
        for m in _REG.finditer(body):
            if m.group(3).endswith("state"):
                width = int(m.group(1)) - int(m.group(2)) + 1 if m.group(1) else 1
                names = (states or {}).get(m.group(3))
                seq.traces.append(Trace(f"{path}.{m.group(3)}", width, names or None))
    if seq.traces:
        groups.append(seq)
    return [g for g in groups if g.traces]


def _name(root: str, trace: Trace) -> str:
    full = f"{root}.{trace.path}" if root else trace.path
    return f"{full}[{trace.width - 1}:0]" if trace.width > 1 else full


def is_filter_file(path: str | Path) -> bool:
    """Whether ``path`` holds what :func:`write_save_file` writes as a filter file: lines of
    a number and a name (or nothing)."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return False
    return all(re.fullmatch(r"-?\d+ \S.*", line) for line in lines)


def write_save_file(waves: str | Path, design: Path, info: dict[str, Any], *,
                    root: str | None = None, hw=None) -> Path:
    """Write the GTKWave save file of ``waves`` (:func:`save_file_path`) for the shell in
    ``design``; returns its path.

    ``root`` is the top module's scope in the dump (default ``TOP.<top>``, Verilator's);
    with ``hw`` (the design's :class:`~spinal_hw.params.HardwareParams`) the sequencer's
    state values are shown by name (a filter file beside the save file per state register,
    ``<waves stem>.fsm_state.txt``).
    """
    waves = Path(waves).resolve()
    out = save_file_path(waves)
    root = f"TOP.{info['top']}" if root is None else root
    groups = design_groups(design, info, sequencer_states(hw) if hw is not None else None)
    # A filter file per named register, in GTKWave's numbered filter slots.
    filters = {t.path: (k + 1, waves.with_suffix(f".{t.path.rsplit('.', 1)[-1]}.txt"), t.names)
               for k, t in enumerate(t for g in groups for t in g.traces if t.names)}
    lines = ["[*]", f"[*] GTKWave save file of {info['top']}, written by spinal-hw "
             f"(sim/gtkw.py) from {info['top']}.json and {info['top']}.v", "[*]",
             f'[dumpfile] "{waves}"', f'[savefile] "{out}"', "[timestart] 0",
             "[sst_expanded] 1", "[signals_width] 320"]
    for group in groups:
        lines += [f"@{_GRP_BEGIN | _BLANK:x}", f"-{group.name}"]
        for trace in group.traces:
            if trace.path in filters:
                slot, path, _ = filters[trace.path]
                lines += [f"@{_FTRANSLATED | _DEC | _RJUSTIFY:x}", f"^{slot} {path}"]
            else:
                lines.append(f"@{(_BIN if trace.width == 1 else _HEX) | _RJUSTIFY:x}")
            lines.append(_name(root, trace))
        lines += [f"@{_GRP_END | _BLANK:x}", f"-{group.name}"]
    for _, path, names in filters.values():
        text = "".join(f"{value} {name}\n" for value, name in sorted(names.items()))
        # Its name (<stem>.state.txt) may be a user's file beside the waveform.
        atomic_file(path, lambda tmp, text=text: tmp.write_text(text), owned=is_filter_file,
                    what="a GTKWave filter file")
    atomic_file(out, lambda tmp: tmp.write_text("\n".join(lines) + "\n"))
    return out
