"""The generator against a baseline commit: lockstep equivalence and synthesised cells.

Usage::

    SPINAL_HW_CACHE=$PWD/build .venv/bin/python bench/equivalence.py            # lockstep (*)
    SPINAL_HW_CACHE=$PWD/build .venv/bin/python bench/equivalence.py --cells    # and Yosys
    SPINAL_HW_CACHE=$PWD/build .venv/bin/python bench/equivalence.py --table    # from the JSON

(*) keeping the record's cells, with the commit they were synthesised at (:func:`carry_cells`);
``--same-verilog COMMIT`` says which designs' Verilog and memory images are still COMMIT's,
and ``--refresh-cells`` synthesises only the designs whose Verilog changed since the record's
cells (:func:`refresh_cells`).

Each design of :data:`POINTS` (the calibration designs of ``bench/estimate.py`` the baseline
can build: both dataflows, residual networks, the external weight port) is generated twice:
by the baseline commit's generator (its tree from ``git archive``, run with its own
``bench/estimate.py`` ``point_hw``) and by this checkout's. The two run in lockstep
(:func:`sim.equivalence.lockstep`: shared random inputs, random resets, every output compared
on every cycle). ``--cells`` also synthesises both for the three families of
``spinal_hw.estimate`` with the project's flow, and once more with the control parts inlined
into the top (``estimate.INLINE_CONTROL``), the form in which the baseline's one-module control
was synthesised; the baseline's cells are those of its own resource calibration (same flow and
Yosys), whose recorded generator digest must be the baseline tree's.

The default baseline, 7faa9db, is the last commit before the renovation of issue 12 (its
calibration is ``configs/resources/calibration.json`` at c677ae7: the generator did not change
between them). ``bench/results/equivalence.json`` holds the record; ``--table`` renders it.
``--fixtures`` writes the baseline's Verilog of :data:`FIXTURE_POINTS` to
``tests/data/lockstep_baseline``, which ``tests/test_equivalence.py`` runs against this
checkout's (no git history needed).

``--reordered`` measures how far the cells move when nothing but the text changes: this
checkout's Verilog of :data:`REORDER_POINTS` is synthesised as generated and again with the
continuous assignments of every module in another order (:func:`reorder_assigns`, seeded;
Verilog's ``assign`` statements are order-free, so the circuit is the same), into
``bench/results/reordered.json`` (``--table`` renders it with ``--json`` pointing there).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _record import emit
from estimate import CALIBRATION_POINTS, point_hw

from sim.equivalence import lockstep
from spinal_hw.estimate import DEFAULT_CACHE, FAMILIES, synthesise_generated, tool_versions
from spinal_hw.feed import ExternalFeed
from spinal_hw.generate import generate

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "equivalence.json"
BASELINE = "7faa9db"
#: The array options the baseline's ``ArrayConfig`` did not have yet (and numerics overrides,
#: which its ``point_hw`` did not take).
NEWER_OPTIONS = frozenset({"neuron_share", "pe", "numerics"})
#: The calibration designs the baseline can build: none with shared neuron units or
#: bit-serial PEs.
POINTS = [p for p in CALIBRATION_POINTS if not NEWER_OPTIONS & p[8].keys()]
CYCLES = 1_000_000
#: The designs whose baseline Verilog tests/test_equivalence.py holds (``--fixtures``):
#: residual blocks on the row-parallel dataflow (the write-back's old words, the row-parallel
#: feed) and the external weight port, the parts the split moved most.
FIXTURE_POINTS = [
    (24, 48, 2, 48, 7, 4, True, 4, {"dataflow": "row_parallel"}),
    (16, 32, 1, 16, 4, 4, False, 4,
     {"weight_budget_kbit": 0, "external_bus_bits": 16, "external_latency": 4}),
]
FIXTURES = ROOT / "tests" / "data" / "lockstep_baseline"
REORDERED = ROOT / "bench" / "results" / "reordered.json"
#: The designs of ``--reordered``: the two fixture designs and the smallest calibration one.
REORDER_POINTS = [CALIBRATION_POINTS[0], *FIXTURE_POINTS]

_GENERATE = """\
import json, sys
from estimate import point_hw
from spinal_hw.generate import generate
for point, out in json.load(sys.stdin):
    hw = point_hw(tuple(point))
    generate(hw.artifact, out, hw.array)
"""


class BaselineTree:
    """The tree of ``commit`` unpacked in a scratch folder, run with this environment."""

    def __init__(self, commit: str):
        self.commit = commit
        self._tmp = tempfile.TemporaryDirectory(prefix="spinal-baseline-")
        self.root = Path(self._tmp.name)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit],
                                 capture_output=True, check=False)
        if archive.returncode != 0:
            raise SystemExit(f"git archive {commit}: {archive.stderr.decode().strip()}")
        subprocess.run(["tar", "-x", "-C", str(self.root)], input=archive.stdout, check=True)

    def python(self, code: str, stdin: str = "") -> str:
        env = {**os.environ, "PYTHONPATH": f"{self.root}{os.pathsep}{self.root / 'bench'}"}
        run = subprocess.run([sys.executable, "-c", code], input=stdin, text=True,
                             cwd=self.root, env=env, capture_output=True, check=False)
        if run.returncode != 0:
            tail = (run.stderr.strip().splitlines() or ["no output"])[-1]
            raise SystemExit(f"the code of {self.commit} failed: {tail}")
        return run.stdout

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._tmp.cleanup()


def baseline_designs(tree: BaselineTree, points, out: Path) -> list[Path]:
    """Generate ``points`` with the generator of the baseline ``tree`` into ``out/<i>``."""
    out.mkdir(parents=True, exist_ok=True)
    dirs = [out / str(i) for i in range(len(points))]
    tree.python(_GENERATE, json.dumps([[list(p), str(d)]
                                       for p, d in zip(points, dirs, strict=True)]))
    return dirs


def baseline_cells(tree: BaselineTree, points) -> list[dict]:
    """The synthesised totals of ``points`` from the baseline ``tree``'s own resource
    calibration, which must have been made by that tree's generator (its recorded digest is
    checked against the tree's)."""
    commit = tree.commit
    digest = tree.python("from spinal_hw import resources\n"
                         "print(resources.generator_digest())").strip()
    files = [p for p in (tree.root / "configs" / "resources" / "calibration.json",
                         tree.root / "spinal_hw" / "configs" / "resources"
                         / "calibration.json") if p.is_file()]
    if not files:
        raise SystemExit(f"{commit} has no resource calibration")
    calibration = json.loads(files[0].read_text())
    if calibration["generator_sha256"] != digest:
        raise SystemExit(f"{commit}'s calibration was made by another generator "
                         f"({calibration['generator_sha256'][:12]}, the tree's {digest[:12]})")
    by_point = {json.dumps(p["point"]): p["synthesis"] for p in calibration["points"]}
    return [{fam: by_point[json.dumps(list(point))][fam]["total"] for fam in FAMILIES}
            for point in points]


def current_designs(points, out: Path) -> list[Path]:
    """Generate ``points`` with this checkout's generator into ``out/<i>``."""
    out.mkdir(parents=True, exist_ok=True)
    dirs = []
    for i, point in enumerate(points):
        hw = point_hw(point)
        generate(hw.artifact, out / str(i), hw.array)
        dirs.append(out / str(i))
    return dirs


def baseline_outstanding(design: Path) -> int | None:
    """The requests a memory may hold unanswered when the generated ``design`` runs against
    the baseline (None: weights on chip): one fewer than the external feed's tags, so that
    its tag FIFO never fills. The baseline's feed offered a request (``wreq.valid``) even
    with that FIFO full, and a memory that took it sent a row the feed never counted
    (fixed since; tests/test_equivalence.py); short of that the two behave alike."""
    par = json.loads((design / "spinal_accel.json").read_text())["parameters"]
    if not par.get("external_weights"):
        return None
    return ExternalFeed.tag_depth(par["external_latency"], par["beats_per_row"]) - 1


def _cells(dirs: list[Path], inline_control: bool) -> list[dict]:
    """The synthesised totals of generated designs per family (the synthesis cache first,
    the rest one Yosys per core)."""
    return [{fam: r["total"] for fam, r in design.items()}
            for design in synthesise_generated(dirs, FAMILIES, DEFAULT_CACHE, progress=True,
                                               inline_control=inline_control)]


def reorder_assigns(text: str, seed: int) -> str:
    """``text`` (Yosys' Verilog) with the one-line ``assign`` statements of each module
    shuffled among their own lines: the same circuit, written in another order."""
    rng = random.Random(seed)
    lines = text.split("\n")
    slots: list[int] = []
    for i, line in enumerate(lines):
        if line.startswith("module "):
            slots = []
        elif line.startswith("  assign ") and line.endswith(";"):
            slots.append(i)
        elif line.startswith("endmodule"):
            texts = [lines[k] for k in slots]
            rng.shuffle(texts)
            for k, t in zip(slots, texts, strict=True):
                lines[k] = t
    return "\n".join(lines)


def reordered(seed: int = 1) -> dict:
    """The cells of :data:`REORDER_POINTS` as generated and with :func:`reorder_assigns`."""
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="spinal-reordered-") as tmp:
        generated = current_designs(REORDER_POINTS, Path(tmp) / "generated")
        shuffled = []
        for i, d in enumerate(generated):
            other = Path(tmp) / "reordered" / str(i)
            shutil.copytree(d, other)
            verilog = other / "spinal_accel.v"
            verilog.write_text(reorder_assigns(verilog.read_text(), seed + i))
            shuffled.append(other)
        cells = _cells(generated + shuffled, False)
    n = len(REORDER_POINTS)
    return {"seed": seed, "tool": tool_versions()["yosys"],
            "commit": _git("rev-parse", "--short", "HEAD"),
            "seconds": round(time.perf_counter() - start, 1),
            "designs": [{"point": list(p), "generated": cells[i], "reordered": cells[n + i]}
                        for i, p in enumerate(REORDER_POINTS)]}


def lut_changes(data: dict, key: str) -> dict[str, tuple[float, float]]:
    """Per family, the least and the most relative change in LUTs over the designs of a
    record with cells, from ``before`` to ``key`` (``after``, ``after_inlined``); or of a
    ``--reordered`` record, from ``generated`` to ``reordered``."""
    base = "generated" if key == "reordered" else "before"
    rows = [r if key == "reordered" else r["cells"] for r in data["designs"]]
    out = {}
    for fam in FAMILIES:
        changes = [c[key][fam]["lut"] / c[base][fam]["lut"] - 1 for c in rows]
        out[fam] = (min(changes), max(changes))
    return out


def generator_change(old: dict, new: dict) -> dict:
    """How the cells of two records with cells of the same designs differ, design by design
    and family by family in the same flow: ``ff`` (least and most FFs added), whether that
    number is ``ff_same_per_family`` for each design, whether DSPs, block RAM and LUT RAM are
    ``others_same``, and the relative LUT change with the hierarchy kept (``lut``) and with
    the control inlined (``lut_inlined``), least and most."""
    pairs = list(zip(old["designs"], new["designs"], strict=True))
    if [a["point"] for a, _ in pairs] != [b["point"] for _, b in pairs]:
        raise ValueError("the two records hold other designs")
    ff = [[b["cells"][k][f]["ff"] - a["cells"][k][f]["ff"] for k in ("after", "after_inlined")
           for f in FAMILIES] for a, b in pairs]

    def lut(key: str) -> tuple[float, float]:
        changes = [b["cells"][key][f]["lut"] / a["cells"][key][f]["lut"] - 1
                   for a, b in pairs for f in FAMILIES]
        return min(changes), max(changes)

    return {"ff": (min(map(min, ff)), max(map(max, ff))),
            "ff_same_per_family": all(len(set(row)) == 1 for row in ff),
            "others_same": all(a["cells"][k][f][r] == b["cells"][k][f][r] for a, b in pairs
                               for k in ("after", "after_inlined") for f in FAMILIES
                               for r in ("dsp", "bram", "lutram")),
            "lut": lut("after"), "lut_inlined": lut("after_inlined")}


def reordered_table(data: dict) -> str:
    """``--reordered``'s record: LUTs and FFs as generated and reordered, per family."""
    lines = ["| design |" + "".join(f" {f} LUT | {f} FF |" for f in FAMILIES),
             "| --- |" + " --- | --- |" * len(FAMILIES)]
    for row in data["designs"]:
        cols = ""
        for fam in FAMILIES:
            g, r = row["generated"][fam], row["reordered"][fam]
            cols += "".join(f" {g[k]:,} / {r[k]:,} ({(r[k] - g[k]) / g[k]:+.1%}) |"
                            for k in ("lut", "ff"))
        lines.append(f"| {_design_name(row['point'])} |{cols}")
    return "\n".join(lines)


def same_verilog(commit: str) -> list[dict]:
    """For each design of :data:`POINTS`, whether this checkout's generator writes the same
    Verilog and memory images as ``commit``'s, byte for byte (then a synthesis of either is
    a synthesis of both: the cells recorded at ``commit`` hold today)."""
    with tempfile.TemporaryDirectory(prefix="spinal-same-verilog-") as tmp:
        return compare_designs(commit, Path(tmp))[0]


def compare_designs(commit: str, out: Path) -> tuple[list[dict], list[Path]]:
    """:func:`same_verilog`'s rows, and the designs this checkout generated for them under
    ``out`` (kept, so that a caller synthesises those that changed without generating them
    again)."""
    with BaselineTree(commit) as tree:
        then = baseline_designs(tree, POINTS, out / "then")
    now = current_designs(POINTS, out / "now")
    rows = [{"point": list(p), "design": _design_name(p),
             "verilog": _same(a, b, ["spinal_accel.v"]),
             "memories": _same(a, b, sorted({f.relative_to(d).as_posix() for d in (a, b)
                                             for f in (d / "mem").rglob("*") if f.is_file()}))}
            for p, a, b in zip(POINTS, then, now, strict=True)]
    return rows, now


def refresh_cells(previous: dict) -> dict:
    """``previous`` (a record with cells) with today's cells: the designs whose Verilog and
    memory images are still those of its ``cells_commit`` (:func:`same_verilog`) keep their
    recorded syntheses, which are then today's (the same inputs to the same Yosys), and the
    others, as generated for that comparison, are synthesised again, both flows. Minutes
    where ``--cells`` takes an hour."""
    if not all("cells" in d for d in previous["designs"]) or "cells_commit" not in previous:
        raise SystemExit("the record has no cells (and their commit) to refresh; run --cells")
    if [tuple(d["point"]) for d in previous["designs"]] != POINTS:
        raise SystemExit("the record holds other designs than POINTS; run --cells")
    tool = tool_versions()["yosys"]
    if previous["tool"] != tool:
        raise SystemExit(f"the record's cells are of {previous['tool']}, not {tool}; run --cells")
    head = _git("rev-parse", "--short", "HEAD")
    start = time.perf_counter()
    designs = [dict(d, cells=dict(d["cells"])) for d in previous["designs"]]
    with tempfile.TemporaryDirectory(prefix="spinal-refresh-") as tmp:
        same, now = compare_designs(previous["cells_commit"], Path(tmp))
        changed = [i for i, d in enumerate(same) if not (d["verilog"] and d["memories"])]
        dirs = [now[i] for i in changed]
        for key, inline in (("after", False), ("after_inlined", True)):
            for i, totals in zip(changed, _cells(dirs, inline), strict=True):
                designs[i]["cells"][key] = totals
    return {**previous, "designs": designs, "cells_commit": head,
            "cells_seconds": round(time.perf_counter() - start, 1),
            "cells_reused": {"from": previous["cells_commit"],
                             "designs": len(POINTS) - len(changed)}}


def _same(a: Path, b: Path, names: list[str]) -> bool:
    return all((a / n).is_file() and (b / n).is_file()
               and (a / n).read_bytes() == (b / n).read_bytes() for n in names)


def write_fixtures(commit: str, out: Path) -> None:
    """The baseline's Verilog and description of :data:`FIXTURE_POINTS` into ``out/<i>``,
    with ``out/source.json`` naming the commit and the points (the test needs no history)."""
    with (BaselineTree(commit) as tree,
          tempfile.TemporaryDirectory(prefix="spinal-fixtures-") as tmp):
        dirs = baseline_designs(tree, FIXTURE_POINTS, Path(tmp))
        shutil.rmtree(out, ignore_errors=True)
        for i, d in enumerate(dirs):
            (out / str(i)).mkdir(parents=True)
            for name in ("spinal_accel.v", "spinal_accel.json"):
                shutil.copy(d / name, out / str(i) / name)
    (out / "source.json").write_text(json.dumps(
        {"commit": commit, "written_by": "bench/equivalence.py --fixtures",
         "points": [list(p) for p in FIXTURE_POINTS]}, indent=1) + "\n")


def run(commit: str, cycles: int, cells: bool) -> dict:
    start = time.perf_counter()
    # The checkout's commit as the designs are generated: others may commit during the run.
    head = _git("rev-parse", "--short", "HEAD")
    # One unpacked baseline tree for its designs and its calibration.
    with (BaselineTree(commit) as tree,
          tempfile.TemporaryDirectory(prefix="spinal-equivalence-") as tmp):
        before = baseline_designs(tree, POINTS, Path(tmp) / "before")
        after = current_designs(POINTS, Path(tmp) / "after")
        designs = []
        for i, (point, b, a) in enumerate(zip(POINTS, before, after, strict=True)):
            result = lockstep(b, a, cycles, seed=i + 1, max_outstanding=baseline_outstanding(a))
            print(f"{point}: {result.to_dict()}", file=sys.stderr, flush=True)
            designs.append({"point": list(point), "lockstep": result.to_dict()})
        if cells:
            for key, totals in (("before", baseline_cells(tree, POINTS)),
                                ("after", _cells(after, False)),
                                ("after_inlined", _cells(after, True))):
                for row, t in zip(designs, totals, strict=True):
                    row.setdefault("cells", {})[key] = t
    record = {"baseline": commit, "cycles": cycles, "tool": tool_versions()["yosys"],
              "seconds": round(time.perf_counter() - start, 1), "commit": head,
              "designs": designs}
    if cells:
        record["cells_commit"] = record["commit"]
    return record


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                          check=True).stdout.strip()


def carry_cells(fresh: dict, previous: Path) -> dict:
    """``fresh``, a lockstep run without ``--cells``, with the cells of the record at
    ``previous`` when that holds them for the same designs and baseline, and the commit they
    were synthesised at (``cells_commit``): the lockstep takes minutes and the syntheses an
    hour, and a run of one must not erase the other's results."""
    if not previous.is_file():
        return fresh
    old = json.loads(previous.read_text())
    if (old.get("baseline") != fresh["baseline"]
            or [d["point"] for d in old["designs"]] != [d["point"] for d in fresh["designs"]]
            or not all("cells" in d for d in old["designs"]) or "cells_commit" not in old):
        return fresh
    at = old["cells_commit"]
    designs = [{**row, "cells": was["cells"]}
               for row, was in zip(fresh["designs"], old["designs"], strict=True)]
    reused = {"cells_reused": old["cells_reused"]} if "cells_reused" in old else {}
    return {**fresh, "cells_commit": at, **reused, "designs": designs}


#: The cells besides LUTs the cell table compares.
OTHER_CELLS = ("ff", "bram", "dsp", "lutram")


def _design_name(point) -> str:
    d_in, hidden, blocks, integrator, d_out, steps, residual, columns, array = point
    kind = ("external " + str(array["external_bus_bits"]) + "-bit"
            if "external_bus_bits" in array else array.get("dataflow", "broadcast"))
    return (f"{d_in}-{hidden}x{blocks}-{integrator}-{d_out} T{steps}"
            f"{' res' if residual else ''}, {columns} col, {kind}")


def table(data: dict) -> str:
    """The lockstep record and (with ``--cells``) the cell comparison as Markdown tables."""
    at = f"; lockstep at {data['commit']}" if "commit" in data else ""
    lines = [f"Baseline {data['baseline']}; {data['cycles']:,} cycles per design{at}.", "",
             "| design | outputs equal every cycle | inferences | action words | resets |",
             "| --- | --- | --- | --- | --- |"]
    for row in data["designs"]:
        ls = row["lockstep"]
        verdict = "yes" if ls["equal"] else f"NO: cycle {ls['mismatch_cycle']}, " \
            + ", ".join(ls["mismatched"])
        lines.append(f"| {_design_name(row['point'])} | {verdict} | {ls['inferences']:,} |"
                     f" {ls['actions']:,} | {ls['resets']} |")
    if not all("cells" in row for row in data["designs"]):
        return "\n".join(lines)
    synthesised = f" (synthesised at {data['cells_commit']})" \
        if "cells_commit" in data else ""
    if data.get("cells_reused", {}).get("designs"):
        reused = data["cells_reused"]
        synthesised = (f" (those of {data['cells_commit']}: {reused['designs']} designs' "
                       f"Verilog as at {reused['from']}, whose syntheses they keep)")
    lines += ["", "LUTs before / after / after with the control inlined, and the other cells "
              "(" + ", ".join(OTHER_CELLS) + f") of the inlined run against before{synthesised}:",
              "",
              "| design |" + "".join(f" {f} LUT | {f} other |" for f in FAMILIES),
              "| --- |" + " --- | --- |" * len(FAMILIES)]
    for row in data["designs"]:
        c = row["cells"]
        cols = ""
        for fam in FAMILIES:
            b, a, n = c["before"][fam], c["after"][fam], c["after_inlined"][fam]
            other = ", ".join(f"{k} {n[k] - b[k]:+g}" for k in OTHER_CELLS if n[k] != b[k])
            cols += (f" {b['lut']:,} / {a['lut']:,} / {n['lut']:,} |"
                     f" {other or 'same'} |")
        lines.append(f"| {_design_name(row['point'])} |{cols}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=BASELINE)
    parser.add_argument("--cycles", type=int, default=CYCLES)
    parser.add_argument("--cells", action="store_true",
                        help="synthesise both generators' designs too (about 40 min cold)")
    parser.add_argument("--refresh-cells", action="store_true",
                        help="today's cells into the record, synthesising only the designs "
                             "whose Verilog changed since its cells_commit")
    parser.add_argument("--table", action="store_true", help="render bench/results' record")
    parser.add_argument("--fixtures", action="store_true",
                        help="write the baseline's Verilog of FIXTURE_POINTS for the tests")
    parser.add_argument("--reordered", action="store_true",
                        help="synthesise this checkout's designs with their assigns reordered")
    parser.add_argument("--same-verilog", metavar="COMMIT", default=None,
                        help="whether each design's Verilog and memory images are COMMIT's "
                             "(are the cells recorded there today's?)")
    parser.add_argument("--json", default=None,
                        help=f"the record (default {RESULTS.relative_to(ROOT)}, or "
                             f"{REORDERED.relative_to(ROOT)} with --reordered)")
    args = parser.parse_args()
    record = Path(args.json) if args.json else REORDERED if args.reordered else RESULTS
    if args.table:
        data = json.loads(record.read_text())
        print(reordered_table(data) if "seed" in data else table(data))
        return
    if args.reordered:
        emit(reordered(), record)
        return
    if args.refresh_cells:
        emit(refresh_cells(json.loads(record.read_text())), record)
        return
    if args.same_verilog:
        emit({"commit": args.same_verilog, "designs": same_verilog(args.same_verilog)},
             args.json)
        return
    if args.fixtures:
        write_fixtures(args.baseline, FIXTURES)
        print(FIXTURES)
        return
    result = run(args.baseline, args.cycles, args.cells)
    emit(result if args.cells else carry_cells(result, record), record)


if __name__ == "__main__":
    main()
