"""The fastest design of the upstream network on each of four parts, as `spinal-hw size
--fastest` finds it: what fits, and what stops a faster one.

Usage::

    SPINAL_HW_CACHE=$PWD/build .venv/bin/python bench/fastest.py   # run, record, print
    .venv/bin/python bench/fastest.py --table    # the markdown table, from the record

The run is the command of ``docs/results.md`` (the fastest design per part), in a fresh
folder: ``spinal-hw latents`` (the upstream config, 64 sequences, seed 1, the golden
activity of ``bench/upstream.py``), then ``spinal-hw size --fastest --json`` for each part of
:data:`DEVICES` (weights streamed through a 1024-bit port where they exceed the part's block
RAM, both PE kinds searched), and for :data:`ONE_PE_KIND` once per PE kind alone (``--pe``),
which the prose compares. ``size``'s figures are the analytic model's (``--sim none``); the
fastest design of each part of :data:`SYNTHESISED` is then synthesised here (about 15
minutes of Yosys, once: cached under ``$SPINAL_HW_CACHE/estimate``). The record
(``bench/results/fastest.json``) keeps each command, its wall time and what it printed, and
those syntheses' cells; ``tests/test_docs.py`` holds the docs' table to :func:`table` of it,
``tests/test_doc_figures.py`` the prose's figures, and ``tests/test_size.py`` sizes one part
again and finds the record's result, so a change to the models that moves a figure fails
there until this is run again.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from _record import commit

from spinal_hw.fsutil import atomic_file

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "bench" / "results" / "fastest.json"

#: The parts of the table, as ``--device`` takes them.
DEVICES = ("xc7a100t", "xc7k325t", "xc7vx690t", "lfe5u-85f")
#: Parts also sized with one PE kind at a time: the prose says what each kind gives there.
ONE_PE_KIND = {"xc7a100t": ("multiply",), "xc7k325t": ("bit_serial",),
               "xc7vx690t": ("bit_serial",), "lfe5u-85f": ("multiply",)}
#: Parts whose fastest design is also synthesised (for its family, with the pinned Yosys,
#: cached): where the model extrapolates furthest (the upstream designs on ECP5 are not among
#: its points: docs/results.md, "The upstream network, synthesised").
SYNTHESISED = ("lfe5u-85f",)
LATENTS = ["latents", "--config", "neurovla_libero", "-n", "64", "--seed", "1",
           "-o", "upstream_latents.npy"]


def size_argv(device: str, pe: str | None = None) -> list[str]:
    """The ``spinal-hw size`` command of one row (``pe``: one PE kind alone)."""
    return (["size", "--config", "neurovla_libero", "--fastest", "--device", device,
             "--activity", "upstream_latents.npy", "--external-bus-bits", "1024", "--sim",
             "none"] + (["--pe", pe] if pe else []) + ["-o", f"fast-{device}-{pe or 'any'}"])


def _spinal_hw(argv: list[str], cwd: str) -> tuple[str, float]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "spinal_hw.cli", *argv], cwd=cwd,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"spinal-hw {' '.join(argv)}: exit {proc.returncode}: "
                         f"{proc.stderr.strip()}")
    return proc.stdout, time.perf_counter() - t0


def sized(device: str, pe: str | None = None, cwd: str | None = None) -> dict[str, Any]:
    """One ``size --fastest --json`` run: its command, wall time and result (the latents
    must be in ``cwd``)."""
    argv = [*size_argv(device, pe), "--json"]
    out, seconds = _spinal_hw(argv, cwd)
    return {"device": device, "pe": pe, "argv": argv, "seconds": round(seconds, 1),
            "result": json.loads(out)}


def synthesised(result: dict[str, Any], cache: Path) -> dict[str, Any]:
    """The chosen design of a ``size`` result synthesised for its family: the untrained
    network ``size`` sized (no ``--artifact``) on the chosen array, checked to be the design
    the model priced."""
    from quantize.flow import untrained_artifact
    from spinal_hw import resources
    from spinal_hw.config import ArrayConfig, load_config
    from spinal_hw.estimate import synthesise_design
    from spinal_hw.params import HardwareParams

    chosen, family = result["chosen"], result["family"]
    config = load_config("neurovla_libero")
    hw = HardwareParams.from_artifact(untrained_artifact(config), ArrayConfig(**chosen["array"]))
    model = resources.predict(hw, family)["total"]
    if round(model["lut"], 1) != chosen["lut"]:
        raise SystemExit(f"{result['device']['name']}: the design rebuilt here is not the one "
                         f"size priced ({model['lut']:.1f} LUTs, not {chosen['lut']})")
    s = synthesise_design(hw, (family,), cache)[family]
    return {"family": family, "total": s["total"], "seconds": s["seconds"],
            "cached": s["cached"]}


def run(cache: Path) -> dict[str, Any]:
    """Every run of the record, in a fresh folder, and the syntheses of :data:`SYNTHESISED`
    (from ``cache`` where it has them)."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="spinal-fastest-") as work:
        _spinal_hw(LATENTS, work)
        runs = [sized(d, None, work) for d in DEVICES]
        runs += [sized(d, pe, work) for d in DEVICES for pe in ONE_PE_KIND.get(d, ())]
    for r in runs:
        if r["device"] in SYNTHESISED and r["pe"] is None:
            r["synthesis"] = synthesised(r["result"], cache)
    return {"commit": commit(), "seconds": round(time.perf_counter() - t0, 1),
            "latents": LATENTS, "runs": runs}


def find(record: dict[str, Any], device: str, pe: str | None = None) -> dict[str, Any]:
    """The result of ``device`` (with ``pe``: that PE kind alone) in ``record``."""
    for r in record["runs"]:
        if r["device"] == device and r["pe"] == pe:
            return r["result"]
    raise KeyError(f"{device} {pe or 'any PE'}: not in the record")


# --- rendering ---------------------------------------------------------------------------

def design(p: dict[str, Any]) -> str:
    """``48 columns, 8 per unit, weights streamed`` (bit-serial PEs and the row-parallel
    dataflow said where they are the design's)."""
    parts = [f"{p['columns']} columns", f"{p['neuron_share']} per unit"]
    if p["pe"] == "bit_serial":
        parts.append("bit-serial PEs")
    if p["dataflow"] == "row_parallel":
        parts.append("row-parallel")
    parts.append("weights streamed" if p["weights"] == "external" else "weights on chip")
    return ", ".join(parts)


def _count(value: float) -> str:
    return f"{value:,.0f}" if value == int(value) else f"{value:,.1f}"


def _overshoot(over: dict[str, dict[str, float]]) -> tuple[str, str]:
    """``DSP 251 > 240`` and the model's figures (``model 250.8``) of the resources over."""
    said, models = [], []
    for k, v in over.items():
        need = math.ceil(v["needed"])
        said.append(f"{k.upper()} {need:,.0f} > {v['available']:,.0f}")
        if need != v["needed"]:
            models.append(f"model {_count(v['needed'])}")
    return ", ".join(said), ", ".join(models)


def extrapolated(point: dict[str, Any]) -> bool:
    """Whether the model extrapolates on a ``size`` point (a caveat of
    :func:`spinal_hw.resources.caveats` says so)."""
    return any(c.startswith("extrapolated") for c in point["model_caveats"])


def binds(result: dict[str, Any]) -> str:
    """What stops a faster design: its overshoot, the design, its latency and the model's
    figures; ``extrapolated`` where the model is (the caveats under the table)."""
    b = result["binding"]
    if "next_faster" not in b:
        return b["text"]
    near = b["next_faster"]
    said, models = _overshoot(b["over_device"])
    notes = [models] if models else []
    if extrapolated(near):
        notes.append("extrapolated")
    return (f"{said} ({design(near)}, {near['latency_ms']:.3f} ms"
            + "".join(f"; {n}" for n in notes) + ")")


def _lut(result: dict[str, Any]) -> str:
    family = result["family"]
    return f"{result['chosen']['lut']:,.0f}" + ("" if family == "xilinx7" else f" ({family})")


def table(record: dict[str, Any]) -> str:
    """The docs' table of the fastest design per part, and the model's caveats under it."""
    lines = ["| device | fastest design | latency | energy | LUT (model) | what binds a faster "
             "one |", "| --- | --- | --- | --- | --- | --- |"]
    caveats = []
    for device in DEVICES:
        r = find(record, device)
        c, name = r["chosen"], r["device"]["name"].upper()
        lines.append(f"| {name} | {design(c)} | {c['latency_ms']:.3f} ms | "
                     f"{c['energy_uj']:,.0f} uJ | {_lut(r)} | {binds(r)} |")
        for caveat in c["model_caveats"]:
            caveats.append(f"- {name}, the fastest design: {caveat}")
        for caveat in r["binding"].get("next_faster", {}).get("model_caveats", []):
            caveats.append(f"- {name}, the faster one: {caveat}")
    text = "\n".join(lines)
    if caveats:
        text += "\n\nThe resource model's caveats on these designs:\n\n" + "\n".join(caveats)
    checked = [r for r in record["runs"] if "synthesis" in r]
    if checked:
        text += "\n\nSynthesised (Yosys; the model's figure and its error in brackets):\n\n"
        text += "\n".join(_synthesised_line(r) for r in checked)
    return text


def _synthesised_line(run: dict[str, Any]) -> str:
    result, synth = run["result"], run["synthesis"]
    chosen, dev, t = result["chosen"], result["device"], synth["total"]
    cells = ", ".join(f"{t[k]:,.0f} {k.upper()} ({chosen[k]:,.0f}, "
                      f"{chosen[k] / t[k] - 1:+.0%})" if t[k] else f"0 {k.upper()}"
                      for k in ("lut", "ff", "dsp", "bram"))
    over = [f"{k.upper()} {t[k]:,.0f} > {dev[k]:,.0f}" for k in ("lut", "ff", "dsp", "bram")
            if t[k] > dev[k]]
    fits = (f"more cells than the part holds ({', '.join(over)})" if over else
            f"cells the part holds (LUT {t['lut']:,.0f} of {dev['lut']:,.0f}, DSP "
            f"{t['dsp']:,.0f} of {dev['dsp']:,.0f})")
    return (f"- {dev['name'].upper()}, the fastest design ({design(chosen)}) on {synth['family']}: "
            f"{cells}; {synth['seconds'] / 60:.0f} min of Yosys: {fits}.")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--table", action="store_true",
                        help="print the table from bench/results/fastest.json, run nothing")
    parser.add_argument("--cache", type=Path, default=None,
                        help="synthesis cache (default $SPINAL_HW_CACHE/estimate)")
    args = parser.parse_args()
    if args.table:
        if not RECORD.is_file():
            print(f"error: {RECORD}: no record yet (run bench/fastest.py)", file=sys.stderr)
            raise SystemExit(2)
        record = json.loads(RECORD.read_text())
    else:
        from spinal_hw.estimate import DEFAULT_CACHE

        record = run(args.cache or DEFAULT_CACHE)
        atomic_file(RECORD, lambda tmp: tmp.write_text(json.dumps(record, indent=1) + "\n"),
                    force=True)
    print(table(record))


if __name__ == "__main__":
    main()
