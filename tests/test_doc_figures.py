"""The figures that the prose of the docs quotes are those of the committed records.

``tests/test_docs.py`` holds the rendered tables; this holds the sentences. Each entry of
:data:`FIGURES` is a phrase as a doc writes it, with format fields, and a function of the
records (``bench/results/*.json`` and the resource calibration) that gives the fields: a
derived figure (a model's error, a per-column value, a worst case over designs) is computed
here from the record, never typed in. A recalibration after a generator change rewrites the
records, and a sentence still quoting the old figures then fails here, naming the record key.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import pytest

from spinal_hw import resources

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
sys.path.insert(0, str(ROOT / "bench"))

import equivalence  # noqa: E402
import estimate  # noqa: E402
import fastest  # noqa: E402

FAMILIES = ("xilinx7", "ecp5", "ice40")
WORDS = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")


class Figure(NamedTuple):
    """A phrase of ``doc`` whose fields ``values(records)`` gives, from ``source``."""

    name: str
    doc: str
    phrase: str
    values: Callable[[dict[str, Any]], dict[str, Any]]
    source: str


def load_records() -> dict[str, Any]:
    """The committed records the docs quote, by short name."""
    records = {name: json.loads((RESULTS / f"{name}.json").read_text())
               for name in ("estimate_compact", "figures", "upstream", "equivalence",
                            "equivalence_now", "reordered", "fastest")}
    records["calibration"] = resources.load_calibration()
    return records


def _normalised(text: str) -> str:
    # Prose wraps anywhere, so a phrase is compared with every run of whitespace as one space.
    return " ".join(text.split())


# --- estimate_compact.json ------------------------------------------------------------------

def _compact(rec: dict) -> dict:
    return rec["estimate_compact"]["estimate"]["families"]


def _compact_error(rec: dict, family: str, r: str) -> float:
    """The model's error on the compact config's synthesis of ``family``, in per cent."""
    fam = _compact(rec)[family]
    return 100 * (fam["model"]["total"][r] / fam["total"][r] - 1)


def _compact_errors(rec: dict) -> dict:
    return {f"{r}_{f}": _compact_error(rec, f, r) for f in FAMILIES for r in ("lut", "ff")}


def _compact_blocks(rec: dict) -> dict:
    blocks = _compact(rec)["xilinx7"]["blocks"]
    return {f"{b}_{r}": blocks[b][r] for b in blocks for r in blocks[b]}


def _compact_over(rec: dict) -> dict:
    fmax = rec["estimate_compact"]["estimate"]["fmax"]
    return {"device": fmax["device"], **fmax["over"]["dsp"]}


def _compact_within(rec: dict) -> dict:
    # "within N %": the worst error over families and resources, rounded up.
    worst = max(abs(_compact_error(rec, f, r)) for f in FAMILIES for r in ("lut", "ff", "dsp"))
    return {"pes": rec["estimate_compact"]["estimate"]["design"]["pes"],
            "within": math.ceil(round(worst, 1))}


def _compact_measured(rec: dict) -> dict:
    dsp = max(abs(_compact_error(rec, f, "dsp")) for f in FAMILIES)
    return {**_compact_errors(rec), "dsp": dsp}


# --- figures.json ---------------------------------------------------------------------------

def _design(rec: dict, name: str) -> dict:
    return rec["figures"]["designs"][name]


def _upstream_designs(rec: dict) -> dict:
    return {n: d for n, d in rec["figures"]["designs"].items() if d["topology"] != "compact"}


def _sharing_units(rec: dict) -> dict:
    units = {k: _design(rec, n)["neuron_units_per_column"]
             for k, n in (("c1", "compact-s1"), ("c4", "compact-s4"),
                          ("u1", "streamed-67"), ("u4", "streamed-64-s4"))}
    return {f"{k}_{r}": round(v[r], 2) for k, v in units.items() for r in ("lut", "dsp")}


def _sharing_totals(rec: dict) -> dict:
    one, four = _design(rec, "compact-s1"), _design(rec, "compact-s4")
    cut = {r: 100 * (1 - four["total"][r] / one["total"][r]) for r in ("lut", "ff", "dsp")}
    return {**cut, "more": 100 * (four["cycles"] / one["cycles"] - 1),
            "c1": one["cycles"], "c4": four["cycles"]}


def _control(rec: dict) -> dict:
    one, four = _design(rec, "compact-s1"), _design(rec, "compact-s4")
    control = four["synthesis"]["xilinx7"]["blocks"]["control"]["lut"]
    return {"s1": one["synthesis"]["xilinx7"]["blocks"]["control"]["lut"], "s4": control,
            "per_column": control / four["columns"],
            "beyond": four["beyond_pes_per_column"]["lut"]}


def _best_beyond(rec: dict) -> dict:
    name, best = min(rec["figures"]["designs"].items(),
                     key=lambda item: item[1]["beyond_pes_per_column"]["lut"])
    unshared = [d for d in _upstream_designs(rec).values() if d["array"]["neuron_share"] == 1]
    return {"name": name, "topology": best["topology"],
            "lut": best["beyond_pes_per_column"]["lut"], "columns": best["columns"],
            "share": best["array"]["neuron_share"],
            "unshared": min(d["beyond_pes_per_column"]["lut"] for d in unshared),
            "met": "yes" if best["beyond_pes_per_column"]["lut"] <= 150 else "no"}


def _useful(rec: dict) -> dict:
    shared = [d["useful_per_dsp_cycle"] for d in _upstream_designs(rec).values()
              if d["array"]["neuron_share"] > 1]
    unshared = [d["useful_per_dsp_cycle"] for d in _upstream_designs(rec).values()
                if d["array"]["neuron_share"] == 1]
    return {"c1": _design(rec, "compact-s1")["useful_per_dsp_cycle"],
            "c4": _design(rec, "compact-s4")["useful_per_dsp_cycle"],
            "u1": max(unshared), "lo": min(shared), "hi": max(shared)}


def _placed(rec: dict) -> dict:
    one, four = _design(rec, "compact-s1"), _design(rec, "compact-s4")
    return {"dsp": four["synthesis"]["ecp5"]["total"]["dsp"],
            **one["place_and_route"]["over"]["dsp"], "fmax": four["place_and_route"]["fmax_mhz"],
            "latency": four["latency_ms_at_fmax"],
            "ratio": four["fmax_mhz"] / four["clock_mhz"], "clock": four["clock_mhz"],
            "columns": four["columns"], "share": four["array"]["neuron_share"]}


# --- fastest.json ---------------------------------------------------------------------------

def _fastest_on_chip(rec: dict) -> dict:
    """The XC7VX690T's fastest design, on chip, and the faster one its block RAM stops."""
    r = fastest.find(rec["fastest"], "xc7vx690t")
    chosen, near = r["chosen"], r["binding"]["next_faster"]
    assert chosen["weights"] == near["weights"] == "on-chip"
    # The sentence says "model extrapolated" of both.
    assert fastest.extrapolated(chosen) and fastest.extrapolated(near)
    return {"columns": chosen["columns"], "ms": chosen["latency_ms"],
            "n_columns": near["columns"], **r["binding"]["over_device"]["bram"]}


def _pe_kinds(part: str, binding: str):
    """The fastest design of ``part`` (bit-serial) against its fastest multiplying one, and
    what binds the bit-serial one (``binding``, the one resource the prose names)."""
    def values(rec: dict) -> dict:
        both = fastest.find(rec["fastest"], part)
        mult = fastest.find(rec["fastest"], part, "multiply")
        b, m = both["chosen"], mult["chosen"]
        assert b["pe"] == "bit_serial" and m["pe"] == "multiply"
        assert both["binding"]["over_device"].keys() == {binding}
        return {"dsp": both["device"]["dsp"], "m_columns": m["columns"],
                "m_ms": m["latency_ms"], "m_uj": m["energy_uj"], "b_columns": b["columns"],
                "b_ms": b["latency_ms"], "b_uj": b["energy_uj"],
                "ratio": m["latency_ms"] / b["latency_ms"]}
    return values


def _bit_serial_on_7series(rec: dict) -> dict:
    """The fastest bit-serial design of the larger 7-series parts, slower than their
    multiplying picks (which is why size keeps those)."""
    names = ("xc7k325t", "xc7vx690t")
    serial = [fastest.find(rec["fastest"], d, "bit_serial") for d in names]
    for d, s in zip(names, serial, strict=True):
        best = fastest.find(rec["fastest"], d)["chosen"]
        assert best["pe"] == "multiply" and s["chosen"]["latency_ms"] > best["latency_ms"]
    return {"k": serial[0]["chosen"]["latency_ms"], "v": serial[1]["chosen"]["latency_ms"]}


def _synthesised_run(rec: dict) -> dict:
    """The one run of fastest.json whose design is synthesised (the LFE5U-85F's)."""
    [run] = [r for r in rec["fastest"]["runs"] if "synthesis" in r]
    return run


def _fastest_synthesised(rec: dict) -> dict:
    """The LFE5U-85F's fastest design as synthesised: it fits the part's cells (the sentence
    says so), with this share of its LUTs, and fewer DSPs than the model's."""
    run = _synthesised_run(rec)
    t, dev, chosen = run["synthesis"]["total"], run["result"]["device"], run["result"]["chosen"]
    assert all(t[k] <= dev[k] for k in ("lut", "ff", "dsp", "bram"))
    assert t["dsp"] < chosen["dsp"] and t["lut"] > chosen["lut"]
    return {"used": 100 * t["lut"] / dev["lut"]}


def _fastest_model(rec: dict) -> dict:
    """The LFE5U-85F's fastest design, synthesised and as the model gives it."""
    run = _synthesised_run(rec)
    t, chosen = run["synthesis"]["total"], run["result"]["chosen"]
    return {"lut": t["lut"], "model_lut": chosen["lut"], "dsp": t["dsp"],
            "model_dsp": chosen["dsp"], "lut_error": 100 * (chosen["lut"] / t["lut"] - 1)}


def _fastest_seconds(rec: dict) -> dict:
    seconds = [r["seconds"] for r in rec["fastest"]["runs"]]
    return {"total": rec["fastest"]["seconds"] / 60, "lo": min(seconds), "hi": max(seconds)}


# --- upstream.json --------------------------------------------------------------------------

def _without_upstream(rec: dict) -> dict:
    designs = rec["upstream"]["designs"].values()
    return {r: 100 * max(abs(d["model_without_upstream_points"][r]) for d in designs)
            for r in ("lut", "ff", "dsp")}


def _other_family_errors(rec: dict, family: str = "ecp5") -> dict:
    """The range of the model's error on ``family``'s syntheses of the upstream designs, per
    resource, and on LUTs that of the fit without them (``small``), in per cent."""
    errors = [d["other_families"][family]["model"]["error"]
              for d in rec["upstream"]["designs"].values()]
    out = {}
    for r in ("lut", "ff", "dsp", "bram"):
        out[f"{r}_lo"] = 100 * min(e[r] for e in errors)
        out[f"{r}_hi"] = 100 * max(e[r] for e in errors)
    small = [d["other_families"][family]["model_without_upstream_points"]["lut"]
             for d in rec["upstream"]["designs"].values()]
    out["small_lo"], out["small_hi"] = 100 * min(small), 100 * max(small)
    out["bram"] = ("exact" if out["bram_lo"] == out["bram_hi"] == 0
                   else f"{out['bram_lo']:+.0f} % to {out['bram_hi']:+.0f} % off")
    return out


def _ecp5_roms(rec: dict) -> dict:
    """The block RAM the ECP5 syntheses of the upstream designs take (the constant ROMs, the
    buffers and the gain table), and Yosys' minutes."""
    ecp5 = [d["other_families"]["ecp5"]["synthesis"] for d in rec["upstream"]["designs"].values()]
    bram = [e["total"]["bram"] for e in ecp5]
    minutes = [round(e["yosys_seconds"] / 60) for e in ecp5]
    return {"bram_lo": min(bram), "bram_hi": max(bram), "min_lo": min(minutes),
            "min_hi": max(minutes)}


def _ecp5_units(rec: dict) -> dict:
    """LUTs per neuron unit of the upstream designs on ECP5, synthesised and modelled, and on
    xilinx7 (synthesised)."""
    designs = rec["upstream"]["designs"].values()

    def per_unit(d, cells):
        return cells["neuron_units"]["lut"] / d["neuron_units"]

    ecp5 = [per_unit(d, d["other_families"]["ecp5"]["synthesis"]["blocks"]) for d in designs]
    # The model's unit is the same in every design (the same network): one figure.
    [model_unit] = {round(per_unit(d, d["other_families"]["ecp5"]["model"]["blocks"]))
                    for d in designs}
    xilinx = {round(per_unit(d, d["synthesis"]["blocks"])) for d in designs}
    return {"lo": round(min(ecp5)), "hi": round(max(ecp5)), "model": model_unit,
            "xilinx7": min(xilinx)}


def _unit_per_column(rec: dict) -> dict:
    # A unit per column: the unshared design's neuron-unit block over its units, LUTs to tens.
    design = next(d for d in rec["upstream"]["designs"].values()
                  if d["array"]["neuron_share"] == 1)
    block = design["synthesis"]["blocks"]["neuron_units"]
    return {"lut": round(block["lut"] / design["neuron_units"], -1),
            "dsp": block["dsp"] / design["neuron_units"]}


def _fastest_by_port(rec: dict) -> dict:
    """Per weight-port width, the fastest upstream design within the paper's LUTs: 2048 and
    1024 bits as ``w``/``n`` fields."""
    paper = rec["upstream"]["paper"]
    values = {"paper_ms": paper["latency_ms"], "paper_lut": paper["lut"]}
    for key, bits in (("w", 2048), ("n", 1024)):
        design = min((d for d in rec["upstream"]["designs"].values()
                      if d["array"]["external_bus_bits"] == bits
                      and d["synthesis"]["total"]["lut"] <= paper["lut"]),
                     key=lambda d: d["latency_ms"])
        values |= {f"{key}_ms": design["latency_ms"],
                   f"{key}_lut": design["synthesis"]["total"]["lut"],
                   f"{key}_columns": design["array"]["columns"],
                   f"{key}_share": design["array"]["neuron_share"]}
    values["speedup"] = paper["latency_ms"] / values["w_ms"]
    return values


def _upstream_errors(rec: dict) -> dict:
    designs = list(rec["upstream"]["designs"].values())
    return {"error": 100 * max(abs(d["model"]["error"][r]) for d in designs
                               for r in ("lut", "ff", "dsp")),
            "n": WORDS[len(designs)], "before": max(_without_upstream(rec).values())}


# --- calibration.json, the core -------------------------------------------------------------

def _fit_errors(rec: dict, keep: Callable[[dict], bool]) -> dict:
    """The worst error (per cent) of the committed core model on the calibration designs
    ``keep`` takes (by their array overrides), per resource, unrounded
    (``bench/estimate.py --fit-errors`` prints them rounded)."""
    cal = rec["calibration"]
    rows = estimate.model_errors(cal["points"], [cal["coefficients"]] * len(cal["points"]))
    worst = estimate.worst_errors(rows, lambda row: keep(row["point"][8]))
    return {r: 100 * worst[r] for r in ("lut", "ff", "dsp")}


def _core_fit(rec: dict) -> dict:
    rp = _fit_errors(rec, lambda extra: extra.get("dataflow") == "row_parallel")
    return {**_fit_errors(rec, lambda extra: extra.get("dataflow") != "row_parallel"),
            **{f"rp_{r}": v for r, v in rp.items()}}


def _bit_serial_fit(rec: dict) -> dict:
    return {"worst": max(_fit_errors(rec, lambda extra: extra.get("pe") == "bit_serial")
                         .values())}


def _bram_coefficient(rec: dict) -> dict:
    cal = rec["calibration"]
    coefs = sorted({f"{cal['coefficients'][f]['memories']['bram'][f'bram@{f}']:.3f}"
                    for f in cal["coefficients"]})
    return {"coef": " / ".join(coefs),
            "pairs": sum(len(p["synthesis"]) for p in cal["points"])}


def _calibration_designs(rec: dict) -> dict:
    return {"n": len(rec["calibration"]["points"])}


# --- calibration.json, the AXI shell --------------------------------------------------------

def _shell_points(rec: dict) -> list[dict]:
    return rec["calibration"]["shell"]["axi"]["points"]


def _shell_point(rec: dict, point: list) -> dict:
    return next(p for p in _shell_points(rec) if p["point"] == point)


def _core_point(rec: dict, point: list) -> dict:
    return next(p for p in rec["calibration"]["points"] if p["point"] == point)


def _broadcast(rec: dict) -> list[dict]:
    return [p for p in _shell_points(rec) if p["point"][8] == {}]


def _row_parallel(rec: dict) -> list[dict]:
    return [p for p in _shell_points(rec) if p["point"][8].get("dataflow") == "row_parallel"]


def _external(rec: dict) -> list[dict]:
    return [p for p in _shell_points(rec) if "external_bus_bits" in p["point"][8]]


def _difference(point: dict, family: str, r: str = "lut") -> float:
    """The shell design's total minus the bare core's."""
    return point["synthesis"][family]["total"][r] - point["bare"][family][r]


SMALLEST = [16, 32, 1, 16, 4, 4, False, 2, {}]


def _writable_memories(rec: dict) -> dict:
    shell, core = _shell_point(rec, SMALLEST), _core_point(rec, SMALLEST)
    mem = {f: (core["synthesis"][f]["blocks"]["memories"], shell["synthesis"][f]["blocks"]
               ["memories"]) for f in FAMILIES}
    return {**{f"bare_{f}": mem[f][0]["lutram"] for f in FAMILIES},
            **{f"shell_{f}": mem[f][1]["lutram"] for f in FAMILIES},
            "gain": mem["ice40"][1]["bram"] - mem["ice40"][0]["bram"]}


def _control_moves(rec: dict) -> dict:
    moves = {"lut": [], "ff": []}
    for shell in _broadcast(rec):
        core = _core_point(rec, shell["point"])
        for f in FAMILIES:
            for r, move in moves.items():
                move.append(shell["synthesis"][f]["blocks"]["control"][r]
                            - core["synthesis"][f]["blocks"]["control"][r])
    return {"lut_lo": min(moves["lut"]), "lut_hi": max(moves["lut"]),
            "ff_lo": min(moves["ff"]), "ff_hi": max(moves["ff"])}


def _row_parallel_ice40(rec: dict) -> dict:
    larger = max(_row_parallel(rec), key=lambda p: p["bare"]["ice40"]["lut"])
    core = _core_point(rec, larger["point"])
    return {"control": larger["synthesis"]["ice40"]["blocks"]["control"]["lut"]
            - core["synthesis"]["ice40"]["blocks"]["control"]["lut"],
            "point": ", ".join(map(str, larger["point"][:8])),
            "shell": larger["synthesis"]["ice40"]["total"]["lut"],
            "bare": larger["bare"]["ice40"]["lut"]}


def _smallest_external_shell(rec: dict) -> dict:
    external = _external(rec)
    smallest = min(external, key=lambda p: p["synthesis"]["xilinx7"]["blocks"]["shell"]["lut"])
    bus = smallest["point"][8]["external_bus_bits"]
    return {"bus": bus, "n": WORDS[len(external)],
            "one": WORDS[sum(p["point"][8]["external_bus_bits"] == bus for p in external)],
            "lut": smallest["synthesis"]["xilinx7"]["blocks"]["shell"]["lut"]}


def _shell_estimate(rec: dict) -> dict:
    rows = rec["calibration"]["shell"]["axi"]["errors"]["estimate"]["rows"]

    def worst(rp: bool, resource: str, family: str | None = None) -> float:
        return 100 * estimate.worst_errors(
            rows, lambda row: (row["point"][8].get("dataflow") == "row_parallel") == rp
            and family in (None, row["family"]))[resource]

    return {**{f: worst(False, "lut", f) for f in FAMILIES}, "ff": worst(False, "ff"),
            "dsp": worst(False, "dsp"), **{f"rp_{f}": worst(True, "lut", f) for f in FAMILIES}}


def _ecp5_difference(rec: dict) -> dict:
    two = _shell_point(rec, SMALLEST)
    four = _shell_point(rec, [24, 48, 1, 24, 7, 2, False, 4, {}])
    return {"two": _difference(two, "ecp5"), "two_columns": two["point"][7],
            "four": _difference(four, "ecp5"), "four_columns": four["point"][7]}


def _row_parallel_differences(rec: dict) -> dict:
    one, other = sorted(_difference(p, "ice40") for p in _row_parallel(rec))
    return {"one": one, "other": other}


def _ice40_blocks(rec: dict) -> dict:
    more = [_difference(p, "ice40", "bram") for p in _broadcast(rec)]
    return {"lo": min(more), "hi": max(more)}


def _shell_bram(rec: dict) -> dict:
    errors = rec["calibration"]["shell"]["axi"]["errors"]
    return {"bram": 100 * max(errors[k]["worst_abs_relative_error"]["bram"]
                              for k in ("fit", "holdout", "estimate"))}


# --- equivalence.json, reordered.json ------------------------------------------------------

def _percent(change: float) -> str:
    return f"{100 * change:+.1f} %"


def _lut_changes(rec: dict, key: str) -> dict:
    record = rec["reordered" if key == "reordered" else "equivalence"]
    changes = equivalence.lut_changes(record, key)
    return {f"{f}_{end}": _percent(v) for f, (lo, hi) in changes.items()
            for end, v in (("lo", lo), ("hi", hi))}


def _inlined(rec: dict) -> dict:
    changes = equivalence.lut_changes(rec["equivalence"], "after_inlined")
    # The sentence says every design lost LUTs: only while the record says so.
    fewer = "fewer" if all(hi < 0 for _, hi in changes.values()) else "NOT all fewer"
    return {**_lut_changes(rec, "after_inlined"), "fewer": fewer}


def _reordered(rec: dict) -> dict:
    changes = equivalence.lut_changes(rec["reordered"], "reordered").values()
    return {"lo": _percent(min(lo for lo, _ in changes)),
            "hi": _percent(max(hi for _, hi in changes)),
            "commit": rec["reordered"]["commit"]}


def _generator_change(rec: dict) -> dict:
    change = equivalence.generator_change(rec["equivalence"], rec["equivalence_now"])
    return {"ff_lo": change["ff"][0], "ff_hi": change["ff"][1],
            "same_ff": "the same number" if change["ff_same_per_family"] else "NOT the same",
            "others": "the same" if change["others_same"] else "NOT the same",
            "lut_lo": _percent(change["lut"][0]), "lut_hi": _percent(change["lut"][1]),
            "in_lo": _percent(change["lut_inlined"][0]),
            "in_hi": _percent(change["lut_inlined"][1])}


def _over_baseline_now(rec: dict) -> dict:
    over = [(d, f) for d in rec["equivalence_now"]["designs"] for f in FAMILIES
            if d["cells"]["after_inlined"][f]["lut"] > d["cells"]["before"][f]["lut"]]
    if len(over) != 1:
        return {"pairs": f"{WORDS[len(over)]} design-family pairs"}
    [(d, f)] = over
    return {"pairs": "one design-family pair", "before": f"{d['cells']['before'][f]['lut']:,}",
            "after": f"{d['cells']['after_inlined'][f]['lut']:,}", "columns": d["point"][7],
            "family": {"ecp5": "ECP5", "ice40": "iCE40", "xilinx7": "xilinx7"}[f]}


ESTIMATE_COMPACT = "bench/results/estimate_compact.json estimate.families"
FIGURES = "bench/results/figures.json designs"
UPSTREAM = "bench/results/upstream.json designs"
FASTEST = "bench/results/fastest.json runs"
CORE = "calibration.json points, coefficients"
SHELL = "calibration.json shell.axi.points"

#: Each sentence's figures and the record that gives them.
DOC_FIGURES = [
    # equivalence.json, reordered.json
    Figure("LUTs moved by the split", "docs/results.md",
           "With the hierarchy kept, the split moves LUTs by {xilinx7_lo} to {xilinx7_hi} on "
           "xilinx7, {ecp5_lo} to {ecp5_hi} on ecp5 and {ice40_lo} to {ice40_hi} on ice40.",
           lambda rec: _lut_changes(rec, "after"),
           "bench/results/equivalence.json designs.cells.{after,before}.*.lut"),
    Figure("LUTs with the control inlined", "docs/results.md",
           "With the control inlined, every design on every family has {fewer} LUTs than "
           "before ({xilinx7_hi} to {xilinx7_lo} on xilinx7, {ecp5_hi} to {ecp5_lo} on ecp5, "
           "{ice40_hi} to {ice40_lo} on ice40).", _inlined,
           "bench/results/equivalence.json designs.cells.{after_inlined,before}.*.lut"),
    Figure("cells of the accumulator select a cycle ahead", "docs/results.md",
           "Each design has {ff_lo} to {ff_hi} more FFs, {same_ff} on every family and in both "
           "flows (the new registers), {others} DSPs, block RAM and LUT RAM, and LUTs {lut_lo} "
           "to {lut_hi} apart with the hierarchy kept and {in_lo} to {in_hi} with the control "
           "inlined", _generator_change,
           "bench/results/equivalence{,_now}.json designs.cells (generator_change)"),
    Figure("inlined LUTs of today over the baseline's", "docs/results.md",
           "Against the baseline that leaves {pairs} with more LUTs with the control inlined "
           "than before: {before} -> {after} for the {columns}-column design on {family}.",
           _over_baseline_now,
           "bench/results/equivalence_now.json designs.cells.{after_inlined,before}.*.lut"),
    Figure("LUTs moved by reordering", "docs/results.md",
           "Reordering alone moves LUTs by {lo} to {hi}", _reordered,
           "bench/results/reordered.json designs.{reordered,generated}.*.lut"),
    # estimate_compact.json
    Figure("compact blocks", "docs/results.md",
           "Per block on xilinx7 (LUT / FF / DSP): PE array {pe_array_lut:,} / {pe_array_ff:,} "
           "/ {pe_array_dsp} (the accumulators sit in the DSP48E1s), neuron units "
           "{neuron_units_lut:,} / {neuron_units_ff:,} / {neuron_units_dsp}, spike detector "
           "{spike_detector_lut:,} / {spike_detector_ff:,} / {spike_detector_dsp}, control "
           "(sequencer, the output layer's membranes and the action registers, constant ROMs "
           "in logic) "
           "{control_lut:,} / {control_ff:,} / {control_dsp}, memories {memories_bram:g} "
           "RAMB36 + {memories_lutram:,} LUT RAM", _compact_blocks,
           f"{ESTIMATE_COMPACT}.xilinx7.blocks"),
    Figure("compact DSPs over the ECP5", "docs/results.md",
           "The {needed} MULT18X18D are more than an {device}'s {available}", _compact_over,
           "bench/results/estimate_compact.json estimate.fmax.{device,over.dsp}"),
    Figure("compact model error", "docs/results.md",
           "is within {lut_xilinx7:+.1f} / {lut_ecp5:+.1f} / {lut_ice40:+.1f} % of these LUT "
           "counts and {ff_xilinx7:+.1f} / {ff_ecp5:+.1f} / {ff_ice40:+.1f} % of the FF counts "
           "(xilinx7 / ecp5 / ice40)", _compact_errors,
           f"{ESTIMATE_COMPACT}.<f>.model.total / total - 1"),
    Figure("compact model error", "docs/estimates.md",
           "(measured: LUT {lut_xilinx7:+.1f} % / {lut_ecp5:+.1f} % / {lut_ice40:+.1f} % on "
           "xilinx7 / ecp5 / ice40, FF {ff_xilinx7:+.1f} % / {ff_ecp5:+.1f} % / "
           "{ff_ice40:+.1f} %, DSP within {dsp:.1f} %)", _compact_measured,
           f"{ESTIMATE_COMPACT}.<f>.model.total / total - 1"),
    Figure("compact extrapolation", "docs/estimates.md",
           "the compact config's {pes} PEs (within {within} % all the same)", _compact_within,
           f"{ESTIMATE_COMPACT}.<f>.model.total / total - 1, estimate.design.pes"),
    Figure("compact BRAM", "docs/estimates.md",
           "list: {xilinx7:g} / {ecp5:g} / {ice40:g}, the synthesised counts",
           lambda rec: {f: _compact(rec)[f]["total"]["bram"] for f in FAMILIES},
           f"{ESTIMATE_COMPACT}.<f>.total.bram"),
    Figure("bare core beside the shell", "README.md",
           "against the bare core's {lut:,} / {ff:,} / {bram:g} / {lutram:,} for the same network",
           lambda rec: _compact(rec)["xilinx7"]["total"], f"{ESTIMATE_COMPACT}.xilinx7.total"),
    # figures.json
    Figure("shared neuron units per column", "docs/results.md",
           "cuts the neuron units from {c1_lut:.0f} to {c4_lut:.0f} LUTs and from {c1_dsp:g} to "
           "{c4_dsp:g} DSP per column (compact; {u1_lut:.0f} to {u4_lut:.0f} LUTs and "
           "{u1_dsp:g} to {u4_dsp:g} DSPs on the upstream topology)", _sharing_units,
           f"{FIGURES}.<compact-s1, compact-s4, streamed-67, streamed-64-s4>"
           ".neuron_units_per_column"),
    Figure("sharing's cut of the compact total", "docs/results.md",
           "the compact design's total by {lut:.0f} % in LUTs, {ff:.0f} % in FFs and {dsp:.0f} % "
           "in DSPs, for {more:.0f} % more cycles ({c1} to {c4}:", _sharing_totals,
           f"{FIGURES}.<compact-s1, compact-s4>.{{total,cycles}}"),
    Figure("control block per column", "docs/results.md",
           "the units' selects: {s1:,} to {s4:,} LUTs): {per_column:.0f} of the compact `-s4` "
           "design's {beyond:.0f} LUTs per column", _control,
           f"{FIGURES}.<compact-s1, compact-s4>.synthesis.xilinx7.blocks.control.lut, "
           "beyond_pes_per_column.lut"),
    Figure("best cost beyond the PEs", "docs/results.md",
           "(the best here is {lut:.0f}, {topology} `{name}`)", _best_beyond,
           f"{FIGURES}.*.beyond_pes_per_column.lut (least)"),
    Figure("useful accumulates per DSP", "docs/results.md",
           "per DSP per cycle rise from {c1:.2f} to {c4:.2f} (compact) and from {u1:.2f} to "
           "{lo:.2f}-{hi:.2f} (upstream)", _useful, f"{FIGURES}.*.useful_per_dsp_cycle"),
    Figure("shared compact design placed", "docs/results.md",
           "fits the LFE5U-85F ({dsp} of its {available} MULT18X18D; the unshared one needs "
           "{needed} and is not placed): Fmax **{fmax:.1f} MHz**", _placed,
           f"{FIGURES}.compact-s4.{{synthesis.ecp5.total.dsp,place_and_route.fmax_mhz}}, "
           "compact-s1.place_and_route.over.dsp"),
    Figure("latency at the Fmax", "docs/results.md",
           "its latency at that Fmax is {latency:.3f} ms, {ratio:.2f} times shorter than at "
           "{clock:g} MHz", _placed,
           f"{FIGURES}.compact-s4.{{latency_ms_at_fmax,fmax_mhz,clock_mhz}}"),
    Figure("aim: cost beyond the PEs", "docs/results.md",
           "| {lut:.1f} LUTs ({columns} columns, {share} per unit); {unshared:.1f} with a unit "
           "per column | {met} |", _best_beyond, f"{FIGURES}.*.beyond_pes_per_column.lut"),
    Figure("aim: Fmax", "docs/results.md",
           "| {fmax:.1f} MHz ({columns} columns, {share} per unit; one placement", _placed,
           f"{FIGURES}.compact-s4.place_and_route.fmax_mhz"),
    # fastest.json
    Figure("the fastest on-chip design", "docs/results.md",
           "`spinal-hw size --fastest --device xc7vx690t` picks {columns} columns on chip at "
           "{ms:.3f} ms, model extrapolated: the {n_columns}-column design needs {needed:,.1f} "
           "of its {available:,} RAMB36", _fastest_on_chip,
           f"{FASTEST} xc7vx690t.{{chosen,binding}}"),
    Figure("the PE kinds on ECP5", "docs/results.md",
           "on the LFE5U-85F, whose {dsp} multipliers hold only {m_columns} multiplying columns "
           "({m_ms:.3f} ms, {m_uj:,.0f} uJ with `--pe multiply`), {b_columns} bit-serial "
           "columns run the network in {b_ms:.3f} ms ({b_uj:,.0f} uJ), {ratio:.2f} times "
           "faster", _pe_kinds("lfe5u-85f", "dsp"),
           f"{FASTEST} lfe5u-85f (any PE, multiply).chosen"),
    Figure("the PE kinds on the XC7A100T", "docs/results.md",
           "on the XC7A100T, whose {dsp} DSPs hold {m_columns} multiplying columns ({m_ms:.3f} "
           "ms, {m_uj:,.0f} uJ with `--pe multiply`), {b_columns} bit-serial columns run it in "
           "{b_ms:.3f} ms ({b_uj:,.0f} uJ), {ratio:.2f} times faster, until the LUTs run out",
           _pe_kinds("xc7a100t", "lut"), f"{FASTEST} xc7a100t (any PE, multiply).chosen"),
    Figure("bit-serial on 7-series", "docs/results.md",
           "On the XC7K325T and the XC7VX690T the fastest bit-serial designs (`--pe "
           "bit_serial`: {k:.3f} and {v:.3f} ms) are slower than the multiplying ones",
           _bit_serial_on_7series, f"{FASTEST} xc7k325t, xc7vx690t bit_serial.chosen.latency_ms"),
    Figure("the LFE5U-85F design synthesised", "docs/results.md",
           "Its cells still fit the part, {used:.1f} % of its LUTs taken", _fastest_synthesised,
           f"{FASTEST} lfe5u-85f.synthesis.total, result.device.lut"),
    Figure("the LFE5U-85F design synthesised", "docs/estimates.md",
           "synthesised to {used:.1f} % of the part's LUTs", _fastest_synthesised,
           f"{FASTEST} lfe5u-85f.synthesis.total, result.device.lut"),
    Figure("fastest bench time", "docs/results.md",
           "(about {total:.0f} min on these 2 cores, {lo:.0f} to {hi:.0f} s a part,",
           _fastest_seconds, f"{FASTEST} seconds, runs.*.seconds"),
    # upstream.json
    Figure("model without the upstream points", "docs/results.md",
           "fitted without them it missed by at most {lut:.2g} % on LUTs, {ff:.2g} % on FFs and "
           "{dsp:.2g} % on DSPs", _without_upstream,
           f"{UPSTREAM}.*.model_without_upstream_points (worst)"),
    Figure("the fastest 2048-bit design synthesised", "docs/results.md",
           "LUTs); synthesis gives {w_lut:,} today", _fastest_by_port,
           f"{UPSTREAM}.<2048-bit port>.synthesis.total.lut"),
    Figure("what a port width buys", "docs/results.md",
           "that width more columns buy nothing: {n_ms:.3f} ms is the best a 1024-bit port gives "
           "within the paper's LUTs. Twice the width (5.1 GB/s at 20 MHz, less than one 64-bit "
           "DDR4-2400 channel gives) lets {w_columns} columns reach {w_ms:.3f} ms",
           _fastest_by_port, f"{UPSTREAM}.*.{{latency_ms,array,synthesis.total.lut}}"),
    Figure("the upstream designs on ECP5", "docs/results.md",
           "the model's LUTs are {lut_lo:+.1f} % to {lut_hi:+.1f} % off, its FFs {ff_lo:+.1f} % "
           "to {ff_hi:+.1f} %, its DSPs {dsp_lo:+.1f} % to {dsp_hi:+.1f} % and its block RAM "
           "{bram}. Fitted on the small designs alone it is {small_lo:+.1f} % to {small_hi:+.1f} "
           "% off on LUTs", _other_family_errors,
           f"{UPSTREAM}.*.other_families.ecp5.{{model.error,model_without_upstream_points}}"),
    Figure("the upstream designs on ECP5", "README.md",
           "its LUTs are within {lut_lo:+.1f} % to {lut_hi:+.1f} % of them, and {small_lo:+.1f} % "
           "to {small_hi:+.1f} % fitted on the small designs alone", _other_family_errors,
           f"{UPSTREAM}.*.other_families.ecp5.{{model.error,model_without_upstream_points}}.lut"),
    Figure("the ECP5 neuron units", "docs/results.md",
           "a neuron unit of this network takes {lo:,} to {hi:,} LUTs on ECP5 (on xilinx7 it takes "
           "{xilinx7})", _ecp5_units,
           f"{UPSTREAM}.*.{{other_families.ecp5.synthesis.blocks,synthesis.blocks}}"
           ".neuron_units.lut / neuron_units"),
    Figure("the ECP5 neuron units", "docs/results.md",
           "the model's unit here is {model:,} LUTs", _ecp5_units,
           f"{UPSTREAM}.*.other_families.ecp5.model.blocks.neuron_units.lut / neuron_units"),
    Figure("the LFE5U-85F design against the model", "docs/results.md",
           "{lut:,} LUTs against the model's {model_lut:,.0f} ({lut_error:+.0f} %", _fastest_model,
           f"{FASTEST} lfe5u-85f.{{synthesis.total,result.chosen}}"),
    Figure("the LFE5U-85F design against the model", "docs/results.md",
           "{dsp} DSPs against {model_dsp:.0f}. Its cells", _fastest_model,
           f"{FASTEST} lfe5u-85f.{{synthesis.total,result.chosen}}"),
    Figure("the ECP5 constant ROMs", "docs/results.md",
           "the seven designs take {bram_lo:g} to {bram_hi:g} EBR", _ecp5_roms,
           f"{UPSTREAM}.*.other_families.ecp5.synthesis.total"),
    Figure("the ECP5 syntheses' time", "docs/results.md",
           "(`synth_ecp5`; {min_lo} to {min_hi} minutes each, two side by side)", _ecp5_roms,
           f"{UPSTREAM}.*.other_families.ecp5.synthesis.yosys_seconds"),
    Figure("a unit per column", "docs/results.md",
           "a unit per column is about {lut:.0f} LUTs and {dsp:.0f} DSPs", _unit_per_column,
           f"{UPSTREAM}.streamed-67.synthesis.blocks.neuron_units / neuron_units"),
    Figure("a unit per column", "docs/architecture.md",
           "(about {lut:.0f} LUTs and {dsp:.0f} DSPs on xilinx7 at the upstream size",
           _unit_per_column, f"{UPSTREAM}.streamed-67.synthesis.blocks.neuron_units"),
    Figure("aim: upstream latency", "docs/results.md",
           "| {w_ms:.3f} ms with a 2048-bit weight port ({w_columns} columns, {w_share} per "
           "unit, {w_lut:,} LUTs synthesised): {speedup:.2f}x faster than the paper's "
           "{paper_ms:g} ms; {n_ms:.3f} ms with a 1024-bit port ({n_columns} columns, "
           "{n_share} per unit, {n_lut:,} LUTs)", _fastest_by_port,
           f"{UPSTREAM}.*.{{latency_ms,array,synthesis.total.lut}}, paper"),
    Figure("aim: model error", "docs/results.md",
           "| within {error:.1f} % on LUT, FF and DSP on all {n} (in the calibration); at most "
           "{before:.2g} % before they were", _upstream_errors,
           f"{UPSTREAM}.*.{{model.error,model_without_upstream_points}} (worst)"),
    Figure("upstream headline", "README.md",
           "take **{w_ms:.3f} ms at 20 MHz in {w_lut:,} LUTs**, against the paper's {paper_ms:g} "
           "ms in {paper_lut:,}; with a 1024-bit port the best within the paper's LUTs is "
           "{n_ms:.3f} ms ({n_columns} columns, {n_lut:,} LUTs)", _fastest_by_port,
           f"{UPSTREAM}.*.{{latency_ms,array,synthesis.total.lut}}, paper"),
    # calibration.json: the core
    Figure("core fit, worst", "docs/estimates.md",
           "measured worst {lut:.1f} % LUT, {ff:.1f} % FF, {dsp:.1f} % DSP, row-parallel "
           "{rp_lut:.1f} / {rp_ff:.1f} / {rp_dsp:.1f} %, `bench/estimate.py --fit-errors`",
           _core_fit, f"{CORE} (bench/estimate.py --fit-errors)"),
    Figure("bit-serial fit, worst", "docs/estimates.md",
           "fitted, every one within {worst:.1f} %.", _bit_serial_fit,
           f"{CORE}, the bit-serial points"),
    Figure("BRAM coefficient", "docs/estimates.md",
           "gives it a coefficient of {coef} on every family: the geometry is every calibration "
           "design's synthesised count, all {pairs} design-family pairs", _bram_coefficient,
           "calibration.json coefficients.<f>.memories.bram.bram@<f>, points.*.synthesis"),
    Figure("calibration designs", "docs/results.md",
           "The analytic model, fitted on the {n} calibration designs", _calibration_designs,
           "calibration.json points"),
    Figure("calibration designs", "docs/estimates.md",
           "four columns per neuron unit: {n} points in all)", _calibration_designs,
           "calibration.json points"),
    # calibration.json: the shell
    Figure("shell's writable memories", "docs/estimates.md",
           "the bare core has {bare_xilinx7} / {bare_ecp5} / {bare_ice40} LUTs of LUT RAM and the "
           "shell's core {shell_xilinx7} / {shell_ecp5} / {shell_ice40} on xilinx7 / ecp5 / "
           "ice40, and iCE40 gains {gain:g} SB_RAM40_4K", _writable_memories,
           f"{SHELL}[0].synthesis.<f>.blocks.memories against points[0]'s"),
    Figure("shell's control", "docs/estimates.md",
           "`control` move by {lut_lo:+,} to {lut_hi:+,} on the broadcast designs (the ROM logic "
           "gone, the write ports added), its FFs by {ff_lo:+,} to {ff_hi:+,}", _control_moves,
           f"{SHELL}.*.synthesis.<f>.blocks.control against the core points'"),
    Figure("row-parallel shell on iCE40", "docs/estimates.md",
           "(`control` {control:,} LUTs on iCE40 on the larger one): on `({point})` row-parallel "
           "the shell design has {shell:,} iCE40 LUTs where the bare core has {bare:,}",
           _row_parallel_ice40, f"{SHELL}.<row-parallel>.{{synthesis,bare}}.ice40"),
    Figure("smallest external shell block", "docs/estimates.md",
           "the {one} {bus}-bit external design has the smallest shell block of the {n} "
           "external ones, {lut:,} 7-series LUTs", _smallest_external_shell,
           f"{SHELL}.<external>.synthesis.xilinx7.blocks.shell.lut"),
    Figure("shell estimate, worst", "docs/estimates.md",
           "worst {xilinx7:.1f} % / {ecp5:.1f} % / {ice40:.1f} % LUT on xilinx7 / ecp5 / ice40 "
           "(broadcast and external), {ff:.1f} % FF, {dsp:.1f} % DSP; row-parallel "
           "{rp_xilinx7:.1f} % / {rp_ecp5:.1f} % / {rp_ice40:.1f} % LUT", _shell_estimate,
           "calibration.json shell.axi.errors.estimate.rows"),
    Figure("shell cost on ECP5", "docs/estimates.md",
           "(the difference is {two:,} LUTs on the {two_columns}-column design and {four:,} on a "
           "{four_columns}-column one", _ecp5_difference,
           f"{SHELL}.<(16..2), (24..4)>.synthesis.ecp5.total.lut - bare.ecp5.lut"),
    Figure("row-parallel shell cost on iCE40", "docs/estimates.md",
           "how a multi-port writable weight memory maps ({one:,} iCE40 LUTs on one, {other:,} "
           "on the other)", _row_parallel_differences,
           f"{SHELL}.<row-parallel>.synthesis.ice40.total.lut - bare.ice40.lut"),
    Figure("shell's iCE40 blocks", "docs/estimates.md",
           "(iCE40: {lo:g} to {hi:g} blocks more for the window's memories)", _ice40_blocks,
           f"{SHELL}.<broadcast>.synthesis.ice40.total.bram - bare.ice40.bram"),
    Figure("shell BRAM errors", "docs/estimates.md",
           "(`shell.axi.errors`: fit, leave-one-out and estimate {bram:.1f} %", _shell_bram,
           "calibration.json shell.axi.errors.*.worst_abs_relative_error.bram"),
]


@pytest.fixture(scope="module")
def records() -> dict[str, Any]:
    return load_records()


@pytest.mark.parametrize("figure", DOC_FIGURES,
                         ids=[f"{f.doc.removeprefix('docs/')}: {f.name}" for f in DOC_FIGURES])
def test_the_prose_quotes_the_figures_of_its_record(figure, records):
    expected = _normalised(figure.phrase.format(**figure.values(records)))
    text = _normalised((ROOT / figure.doc).read_text())
    assert expected in text, (f"{figure.doc} lacks {expected!r}, which {figure.source} gives "
                              "(a new record? update the doc's figure)")


def test_each_phrase_names_a_figure_of_its_record(records):
    # A phrase without a field would hold the doc to typed-in text, not to the record.
    for figure in DOC_FIGURES:
        assert "{" in figure.phrase.replace("{{", ""), f"{figure.name}: no figure in its phrase"
        figure.phrase.format(**figure.values(records))
