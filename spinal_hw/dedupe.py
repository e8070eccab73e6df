"""Identical modules of a generated Verilog file, synthesised once.

Amaranth writes one Verilog module per elaborated instance: an array of ``C`` columns has
``C`` neuron-unit modules (``spinal_accel.neuron1``, ``spinal_accel.neuron2``, ...) whose
texts differ in the module name alone (and in the serial number of the one wire that
Yosys' Verilog back end names ``$auto$verilog_backend.cc:N:dump_module$K``). Yosys then
maps every copy on its own: most of an upstream-scale design's synthesis time.

:func:`dedupe_modules` keeps the first module of each class of equal texts (equal once those
serial numbers are renumbered in order of appearance) and points every instance of the
others at it; :meth:`Deduped.expand` puts the dropped modules back into Yosys' ``stat
-json``, each as a copy of its kept twin, so that the statistics read as those of the whole
text: the same instance counts, cells and blocks (``bench/dedupe.py`` compares the two
flows' cells on every recorded design, ``tests/test_dedupe.py`` on small ones).

The Verilog is Yosys' own output (``write_verilog``, via Amaranth), whose layout this
relies on: attributes on lines of their own before ``module``, ``endmodule`` on a line of
its own, one instance per ``TYPE NAME (`` line.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Deduped", "dedupe_modules"]

_MODULE = re.compile(r"^(?:\(\*[^\n]*\*\)\n)*module (\S+) ?\(.*?^endmodule\n", re.S | re.M)
#: The back end's serial-numbered wire: the one name that two equal modules spell apart.
_SERIAL = re.compile(r"(\\\$auto\$verilog_backend\.cc:\d+:dump_module\$)(\d+)")
_INSTANCE = r"^(\s+)({names})(\s+\S+\s*\()"


def _plain(name: str) -> str:
    """A module's name as Yosys' statistics list its instances (no leading ``\\``)."""
    return name.lstrip("\\")


def _canonical(text: str, name: str) -> str:
    """``text`` with its own name blanked and the back end's serial numbers renumbered in
    order of appearance: equal for two modules that differ in nothing else."""
    body = text.replace(name, "\0", 1)
    order: dict[str, int] = {}
    return _SERIAL.sub(lambda m: m.group(1) + str(order.setdefault(m.group(2), len(order))),
                       body)


@dataclass(frozen=True)
class Deduped:
    """The text to synthesise and what it left out.

    Attributes
    ----------
    text : str
        The Verilog with one module per class of equal modules.
    aliases : dict
        Each dropped module -> the kept module it equals (names as Yosys' statistics list
        instances: no leading ``\\``).
    children : dict
        Each module of the original text -> ``{child module: instances}``, the original
        hierarchy (what :meth:`expand` restores).
    """

    text: str
    aliases: dict[str, str] = field(default_factory=dict)
    children: dict[str, dict[str, int]] = field(default_factory=dict)

    def expand(self, stat: dict[str, Any]) -> dict[str, Any]:
        """Yosys' ``stat -json`` of :attr:`text` as that of the original text: every dropped
        module a copy of its kept twin's entry, and every module's instance counts those of
        the original hierarchy."""
        if not self.aliases:
            return stat
        out = copy.deepcopy(stat)
        modules = out["modules"]
        key = {_plain(k): k for k in modules}
        for alias, kept in self.aliases.items():
            if kept in key:
                modules["\\" + alias] = copy.deepcopy(modules[key[kept]])
        classes = set(self.aliases.values())
        for name, entry in modules.items():
            cells = entry.get("num_cells_by_type", {})
            mine = self.children.get(_plain(name), {})
            for kept in classes.intersection(cells):
                # The original instances of this class here, unless flattening moved
                # some (then the counts stay the kept module's: the cells are the same).
                members = {c: n for c, n in mine.items() if self.aliases.get(c, c) == kept}
                if sum(members.values()) == cells[kept]:
                    del cells[kept]
                    cells.update(members)
        return out


def dedupe_modules(text: str) -> Deduped:
    """One module per class of equal modules of ``text`` (see the module docstring); a text
    with no two equal modules comes back as it is, with no aliases."""
    spans = list(_MODULE.finditer(text))
    names = [m.group(1) for m in spans]
    kept: dict[str, str] = {}
    aliases: dict[str, str] = {}
    for m, name in zip(spans, names, strict=True):
        first = kept.setdefault(_canonical(m.group(0), name), name)
        if first != name:
            aliases[name] = first
    instance = re.compile(_INSTANCE.format(names="|".join(re.escape(n) for n in names)),
                          re.M) if names else None
    children: dict[str, dict[str, int]] = {}
    for m, name in zip(spans, names, strict=True):
        kids: dict[str, int] = {}
        for inst in (instance.finditer(m.group(0)) if instance else ()):
            child = _plain(inst.group(2))
            kids[child] = kids.get(child, 0) + 1
        children[_plain(name)] = kids
    if not aliases:
        return Deduped(text)
    parts, pos = [], 0
    for m, name in zip(spans, names, strict=True):
        parts.append(text[pos:m.start()])
        if name not in aliases:
            parts.append(m.group(0))
        pos = m.end()
    parts.append(text[pos:])
    pointed = re.compile(_INSTANCE.format(names="|".join(re.escape(n) for n in aliases)),
                         re.M)
    out = pointed.sub(lambda i: i.group(1) + aliases[i.group(2)] + i.group(3), "".join(parts))
    return Deduped(out, {_plain(a): _plain(k) for a, k in aliases.items()}, children)
