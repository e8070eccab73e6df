"""Equal modules synthesised once (:mod:`spinal_hw.dedupe`) against the whole text.

Usage::

    SPINAL_HW_CACHE=$PWD/build .venv/bin/python bench/dedupe.py     # synthesise, write the JSON
    SPINAL_HW_CACHE=$PWD/build .venv/bin/python bench/dedupe.py --only streamed-64-s4
    .venv/bin/python bench/dedupe.py --table                        # markdown, from the JSON

The designs whose whole-text syntheses are committed records: the compact config
(``bench/results/estimate_compact.json``, three families; refused unless its synthesis keys
are today's) and the upstream-scale designs of ``bench/results/upstream.json`` (xilinx7 and
ECP5; every one, or those ``--only`` names). Each is generated again and synthesised here
with ``dedupe=True`` and no netlist (:func:`spinal_hw.estimate.synthesis_job`), two Yosys
processes at a time as the records' were, cached under ``$SPINAL_HW_CACHE/estimate``.
``bench/results/dedupe.json`` gets, per design and family, the record's cells and Yosys
wall time, the deduped run's, their difference per resource and whether the neuron units'
cells are equal.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import upstream
from estimate import COMPACT_RECORD, compact_hw, compact_keys

from quantize.flow import untrained_artifact
from spinal_hw.estimate import DEFAULT_CACHE, synthesise_designs, tool_versions
from spinal_hw.fsutil import atomic_file
from spinal_hw.params import HardwareParams

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "dedupe.json"
COMPARED = ("lut", "ff", "carry", "dsp", "bram", "lutram", "mux")


def recorded(only: list[str] | None = None
             ) -> tuple[list[str], list[HardwareParams], list[dict[str, dict]]]:
    """The designs (``only`` those named), their parameters and their recorded whole-text
    syntheses per family (``total``, ``blocks``, ``seconds``)."""
    compact = json.loads(COMPACT_RECORD.read_text())
    hw = compact_hw()
    if compact_keys(hw=hw) != compact["synthesis_keys"]:
        raise SystemExit(f"{COMPACT_RECORD}: not today's compact design (re-record it)")
    names, hws = ["compact"], [hw]
    records = [{f: {"total": r["total"], "blocks": r["blocks"], "seconds": r["seconds"]}
                for f, r in compact["estimate"]["families"].items()}]
    data = json.loads(upstream.RESULTS.read_text())
    config = upstream.upstream_config()
    artifact = untrained_artifact(config)
    for name, d in data["designs"].items():
        if only is not None and name not in only:
            continue
        names.append(name)
        hws.append(HardwareParams.from_artifact(artifact, upstream.design_array(config, name)))
        fams = {upstream.FAMILY: d["synthesis"],
                **{f: d["other_families"][f]["synthesis"] for f in upstream.OTHER_FAMILIES}}
        records.append({f: {"total": s["total"], "blocks": s["blocks"],
                            "seconds": s["yosys_seconds"]} for f, s in fams.items()})
    return names, hws, records


def run(cache: Path, only: list[str] | None = None) -> dict:
    names, hws, records = recorded(only)
    out = {}
    for name, hw, record in zip(names, hws, records, strict=True):
        synth, = synthesise_designs([hw], tuple(record), cache, names=[name], progress=True,
                                    place=False, dedupe=True)
        out[name] = {}
        for family, whole in record.items():
            once = synth[family]
            out[name][family] = {
                "whole": {"total": whole["total"], "seconds": whole["seconds"]},
                "deduped": {"total": once["total"], "seconds": once["seconds"],
                            "cached": once["cached"]},
                "difference": {r: once["total"][r] - whole["total"][r] for r in COMPARED},
                "neuron_units_equal": once["blocks"]["neuron_units"]
                == whole["blocks"]["neuron_units"],
            }
        print(f"{name}: {json.dumps({f: v['difference'] for f, v in out[name].items()})}",
              file=sys.stderr, flush=True)
    data = {"tool": tool_versions()["yosys"],
            "note": "written by bench/dedupe.py; whole: the committed record's synthesis of "
                    "the whole text; deduped: the same design with dedupe=True, no netlist",
            "designs": out}
    atomic_file(RESULTS, lambda tmp: tmp.write_text(json.dumps(data, indent=1) + "\n"))
    return data


def table(data: dict) -> str:
    """docs/estimates.md's table: per design and family, the LUTs and FFs of both flows and
    Yosys' wall time of both."""
    rows = ["| design | family | LUT whole | LUT deduped | FF whole | FF deduped | DSP, BRAM "
            "| Yosys whole | Yosys deduped |",
            "| --- | --- | ---: | ---: | ---: | ---: | --- | ---: | ---: |"]
    for name, fams in data["designs"].items():
        for family, d in fams.items():
            w, o, diff = d["whole"], d["deduped"], d["difference"]
            same = "equal" if diff["dsp"] == diff["bram"] == 0 else \
                f"{diff['dsp']:+g}, {diff['bram']:+g}"
            rows.append(f"| {name} | {family} | {w['total']['lut']:,} | {o['total']['lut']:,} "
                        f"| {w['total']['ff']:,} | {o['total']['ff']:,} | {same} "
                        f"| {w['seconds']:.0f} s | {o['seconds']:.0f} s |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--table", action="store_true",
                        help="print the table from bench/results/dedupe.json")
    parser.add_argument("--only", nargs="+", choices=list(upstream.DESIGNS), default=None,
                        help="these upstream designs only (besides the compact one)")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
    args = parser.parse_args()
    if args.table:
        print(table(json.loads(RESULTS.read_text())))
        return
    print(table(run(args.cache, args.only)))


if __name__ == "__main__":
    main()
