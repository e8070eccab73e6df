"""Estimate benchmark and resource-model calibration.

Usage::

    .venv/bin/python bench/estimate.py [--json OUT]     # time one `estimate`, cold and cached
    .venv/bin/python bench/estimate.py --calibrate      # refit the resource calibration
    .venv/bin/python bench/estimate.py --calibrate-shell   # refit the model's AXI shell block
    .venv/bin/python bench/estimate.py --holdout        # leave-one-out errors of that fit
    .venv/bin/python bench/estimate.py --fit-errors     # the committed fit's own errors
    .venv/bin/python bench/estimate.py --shell-table    # docs/estimates.md's shell tables
    .venv/bin/python bench/estimate.py --compact-table  # docs/results.md's, from the record
    .venv/bin/python bench/estimate.py --calibrate --scheduler tcp://HOST:8786  # on a cluster
    .venv/bin/python bench/estimate.py --paper          # the paper comparison of docs/results.md
    .venv/bin/python bench/estimate.py --record-compact # bench/results/estimate_compact.json

The timing run estimates the compact config (``spinal_hw/configs/compact.yaml``: all three
families, Fmax on LFE5U-85F) twice with an empty cache directory: the first run is cold
(every synthesis runs), the second is served from the cache. ``--calibrate`` synthesises
:data:`CALIBRATION_POINTS` for every family and the upstream-scale designs of
``bench/upstream.py`` for its ``SCALE_FAMILIES`` (as that bench does, each class of equal
modules once and no netlist: the same jobs, so what one synthesised the other reads from
the cache) and fits :mod:`spinal_hw.resources` on them.
``--calibrate-shell`` synthesises the AXI shell of :data:`SHELL_POINTS` (and their bare cores,
from the cache where ``--calibrate`` put them) for every family and fits the model's
``shell`` block on the difference; it writes the calibration file's ``shell`` section only.
Both reuse the results the calibration file records for jobs of the same synthesis keys
(:func:`recorded_results`; equal keys are equal Yosys inputs), so that after a generator
change only the designs it changed are synthesised; ``--fresh`` reuses none.

``--record-compact`` runs ``spinal-hw estimate --config compact --json`` once (three syntheses,
about 8 minutes of both cores cold; the cache is ``--cache``) and writes its JSON to
:data:`COMPACT_RECORD` with the synthesis key of each family's job (:func:`spinal_hw.estimate.
design_jobs`: the key names the Verilog, the memory images, the script and the Yosys
version). tests/test_estimate.py reads that record instead of synthesising the compact design:
it requires today's keys to be the recorded ones and holds today's analytic model to the
recorded synthesis. The timing run writes the same record from its cold run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from _record import emit

from quantize.flow import untrained_artifact
from spinal_hw import resources
from spinal_hw.config import ArrayConfig, Config, NetworkConfig, NumericsConfig
from spinal_hw.estimate import (
    DEFAULT_CACHE,
    FAMILIES,
    SWEEP_FLOW,
    TOOLS,
    synthesise_designs,
    tool_versions,
)
from spinal_hw.executor import open_pool, run_tasks
from spinal_hw.params import HardwareParams
from spinal_hw.paths import CONFIGS
from spinal_hw.shell.regmap import stream_bytes

ROOT = Path(__file__).resolve().parents[1]

#: (d_in, hidden, blocks, integrator, d_out, timesteps, residual, columns, array): a spread
#: of small designs; ``array`` overrides the array section (the row-parallel dataflow, the
#: external weight port, bit-serial PEs). tests/test_estimate.py checks the fit on a design
#: outside it.
RP = {"dataflow": "row_parallel"}
BS = {"pe": "bit_serial"}


def _ext(bus: int, latency: int) -> dict:
    return {"weight_budget_kbit": 0, "external_bus_bits": bus, "external_latency": latency}


CALIBRATION_POINTS = [
    (16, 32, 1, 16, 4, 4, False, 2, {}),
    (16, 32, 1, 16, 4, 4, False, 6, {}),
    (32, 64, 2, 32, 7, 4, False, 8, {}),
    (24, 48, 1, 24, 7, 2, False, 4, {}),
    (32, 64, 1, 64, 7, 8, False, 4, {}),
    (24, 48, 2, 48, 7, 4, True, 4, {}),
    (48, 96, 2, 96, 7, 4, True, 8, {}),
    (20, 40, 1, 40, 5, 2, True, 6, {}),
    (16, 32, 2, 32, 4, 8, False, 3, {}),
    (64, 128, 2, 128, 7, 4, False, 2, {}),
    (32, 64, 1, 32, 7, 2, False, 16, {}),
    (16, 32, 1, 16, 4, 4, False, 4, RP),
    (24, 48, 2, 48, 7, 4, True, 4, RP),
    (32, 64, 1, 64, 7, 8, False, 2, RP),
    (20, 40, 1, 40, 5, 2, True, 6, RP),
    (32, 64, 2, 32, 7, 4, False, 8, RP),
    (16, 32, 1, 16, 4, 4, False, 4, _ext(16, 4)),
    (24, 48, 1, 24, 7, 2, False, 8, _ext(32, 8)),
    (32, 64, 1, 64, 7, 8, False, 4, _ext(8, 2)),
    (24, 48, 2, 48, 7, 4, True, 6, _ext(64, 16)),
    # Neuron units shared by several columns (array.neuron_share), broadcast and external. A
    # row-parallel one (16, 32, 1, 16, 4, 4, False, 8, {**RP, "neuron_share": 8}) synthesised
    # 19 % above the model fitted with it on ECP5 and pulled the broadcast designs' ECP5 fit
    # 4 % low (the compact config's check in tests/test_estimate.py fell outside 10 %):
    # row-parallel designs with shared units are outside the calibration and say so.
    (32, 64, 1, 64, 7, 8, False, 8, {"neuron_share": 4}),
    (24, 48, 2, 48, 7, 4, True, 8, {"neuron_share": 2}),
    (24, 48, 1, 24, 7, 2, False, 8, {**_ext(32, 8), "neuron_share": 4}),
    # Bit-serial PEs (array.pe: bit_serial): adders, the feed's plane shifters (per column;
    # also per row and column in a row-parallel feed of residual counts) and plane counters;
    # broadcast, residual counts (more planes than spikes), eight steps, row-parallel with
    # and without residual counts, external weights and shared neuron units.
    (16, 32, 1, 16, 4, 4, False, 6, BS),
    (24, 48, 2, 48, 7, 4, True, 4, BS),
    (32, 64, 1, 64, 7, 8, False, 2, BS),
    (24, 48, 2, 48, 7, 4, True, 4, {**RP, **BS}),
    (16, 32, 1, 16, 4, 4, False, 4, {**RP, **BS}),
    (24, 48, 1, 24, 7, 2, False, 8, {**_ext(32, 8), **BS}),
    (32, 64, 1, 64, 7, 8, False, 8, {"neuron_share": 4, **BS}),
    # Other product shifts (numerics.membrane_headroom_bits moves every layer's prod_shift by
    # as much), up to 7, 16 (upstream's largest) and 18; the units choose among as many shifts
    # as their layers have distinct ones.
    (16, 32, 1, 16, 4, 4, False, 4, {"numerics": {"membrane_headroom_bits": 0}}),
    (32, 64, 1, 64, 7, 8, False, 4, {"numerics": {"membrane_headroom_bits": 7}}),
    (24, 48, 2, 48, 7, 4, True, 4, {"numerics": {"membrane_headroom_bits": 8}}),
    (64, 128, 2, 128, 7, 4, False, 2, {"numerics": {"membrane_headroom_bits": 8}}),
]


#: The points whose AXI shell (``--shell axi``) the model's ``shell`` block is fitted on
#: (:func:`shell_calibration`): a subset of :data:`CALIBRATION_POINTS` that spans the shell's
#: quantities (2 to 8 columns, 2 to 8 steps, one and two blocks, residual, row-parallel, the
#: memory window's size and row width) and three with external weights. The shell's AXI4
#: read master takes a data width of 64 to 1024 bits only, so the 8- to 32-bit external
#: points of the core's calibration cannot have one: two of them come at 128 and 64 bits
#: (their bare cores are synthesised beside, for the difference the block is fitted on).
SHELL_POINTS = [
    (16, 32, 1, 16, 4, 4, False, 2, {}),
    (24, 48, 1, 24, 7, 2, False, 4, {}),
    (16, 32, 2, 32, 4, 8, False, 3, {}),
    (24, 48, 2, 48, 7, 4, True, 4, {}),
    (32, 64, 1, 64, 7, 8, False, 4, {}),
    (16, 32, 1, 16, 4, 4, False, 4, RP),
    (24, 48, 2, 48, 7, 4, True, 4, RP),
    (24, 48, 2, 48, 7, 4, True, 6, _ext(64, 16)),
    (16, 32, 1, 16, 4, 4, False, 4, _ext(128, 4)),
    (32, 64, 1, 64, 7, 8, False, 4, _ext(64, 2)),
]


def point_hw(point) -> HardwareParams:
    """The design of a calibration ``point``; its ``array`` overrides may hold a
    ``numerics`` section's overrides too (under that key)."""
    d_in, hidden, blocks, integrator, d_out, steps, residual, columns, array = point
    array = dict(array)
    numerics = NumericsConfig(**array.pop("numerics", {}))
    net = NetworkConfig(d_in=d_in, hidden=hidden, blocks=blocks, integrator=integrator,
                        d_out=d_out, timesteps=steps, residual=residual, layer_norm=True)
    config = Config(network=net, numerics=numerics,
                    array=ArrayConfig(columns=columns, **array))
    return HardwareParams.from_artifact(untrained_artifact(config), config.array)





def recorded_results(calibration: dict | None) -> dict[str, dict]:
    """The syntheses a calibration records, by synthesis key: what a later calibration's
    jobs of the same keys (the same Yosys inputs) take instead of running again. The core's
    points give blocks and totals, the shell's their shell designs' and (where no core point
    has the key) their bare cores' totals."""
    known: dict[str, dict] = {}
    if not calibration:
        return known
    for p in calibration.get("points", []):
        for fam, key in p.get("keys", {}).items():
            known[key] = {**p["synthesis"][fam], "family": fam, "key": key}
    for p in calibration.get("shell", {}).get("axi", {}).get("points", []):
        for fam, key in p.get("keys", {}).items():
            known[key] = {**p["synthesis"][fam], "family": fam, "key": key}
        for fam, key in p.get("bare_keys", {}).items():
            known.setdefault(key, {"total": p["bare"][fam], "family": fam, "key": key})
    return known


def _reused(records: list[dict]) -> dict[str, int]:
    """How many of the sweeps' jobs were reused, synthesised or read from the cache; takes
    the ``_results`` off ``records``, which the calibration file does not keep."""
    jobs = [s for r in records for s in r.pop("_results")]
    return {"reused": sum(bool(s.get("reused")) for s in jobs),
            "synthesised": sum(not s.get("cached") for s in jobs),
            "from_cache": sum(bool(s.get("cached")) and not s.get("reused") for s in jobs)}


def calibration_sweep(cache: Path, pool, points, families=tuple(FAMILIES),
                      progress: bool = True, known: dict[str, dict] | None = None
                      ) -> list[dict]:
    """The designs of ``points`` synthesised on ``families``, the Yosys runs spread over
    ``pool`` (:mod:`spinal_hw.executor`; the cached ones are not sent, nor those ``known``
    by key, :func:`recorded_results`); one calibration record per point, with its jobs'
    results under ``_results`` for :func:`_reused` to count."""
    hws = [point_hw(point) for point in points]
    synth = synthesise_designs(hws, families, cache, pool, names=[str(p) for p in points],
                               progress=progress, known=known, **SWEEP_FLOW)
    # The keys let a later calibration reuse what its generator leaves unchanged.
    return [{"point": list(point), "features": resources.features(hw),
             "synthesis": {f: {"blocks": s["blocks"], "total": s["total"]}
                           for f, s in design.items()},
             "keys": {f: s["key"] for f, s in design.items()},
             "_results": list(design.values())}
            for point, hw, design in zip(points, hws, synth, strict=True)]


def _previous() -> dict | None:
    out = resources.CALIBRATION_FILE
    return json.loads(out.read_text()) if out.is_file() else None


def calibrate(cache: Path, scheduler: str | None = None, fresh: bool = False) -> dict:
    """Synthesise the calibration designs and fit the model on them; the jobs whose
    synthesis keys the previous calibration records take its results (unless ``fresh``),
    so that a generator change synthesises only the designs it changed."""
    from upstream import SCALE_FAMILIES, scale_points

    digest = resources.generator_digest()
    known = {} if fresh else recorded_results(_previous())
    start = time.perf_counter()
    # The small designs on every family, then the upstream-scale ones where the model is
    # quoted (from the cache where bench/upstream.py synthesised them already).
    with open_pool(scheduler, needs=(TOOLS["yosys"],)) as pool:
        print(f"calibration on {pool.describe()}", file=sys.stderr, flush=True)
        points = (calibration_sweep(cache, pool, CALIBRATION_POINTS, known=known)
                  + calibration_sweep(cache, pool, scale_points(), SCALE_FAMILIES,
                                      known=known))
    print(f"calibration: {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
    jobs = _reused(points)
    data = {"tool": tool_versions()["yosys"], "generator_sha256": digest,
            "note": "written by bench/estimate.py --calibrate; point = (d_in, hidden, "
                    "blocks, integrator, d_out, timesteps, residual, columns, array "
                    "overrides, a numerics key among them the numerics section's), "
                    "untrained network (seed 0), default numerics but those; jobs: "
                    "reused from the previous calibration by synthesis key, synthesised, "
                    "or read from the synthesis cache",
            "jobs": jobs, "coefficients": resources.fit(points), "points": points}
    if resources.generator_digest() != digest:
        raise SystemExit("the generator's sources changed during the calibration; run it again")
    old = _previous()
    if old and "shell" in old:
        # The shell's section is fitted by --calibrate-shell; its own digest says whether
        # it still holds (it covers the generator's sources).
        data["shell"] = old["shell"]
    _write_json(resources.CALIBRATION_FILE, data)
    return data


def _write_json(out: Path, data: dict) -> None:
    """``data`` as ``out``, replaced whole: a run stopped midway leaves the old file."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(out)


def shell_sweep(cache: Path, pool, points=SHELL_POINTS, families=tuple(FAMILIES),
                progress: bool = True, known: dict[str, dict] | None = None) -> list[dict]:
    """The AXI shell designs of ``points`` and their bare cores synthesised on ``families``
    (on ``pool``; cached or ``known`` ones not sent, as in :func:`calibration_sweep`); one
    shell calibration record per point: the core's and the shell's quantities, the shell
    design's blocks and total, the bare core's total."""
    hws = [point_hw(point) for point in points]
    names = [str(p) for p in points]
    # Synthesised as the core's calibration points are (calibration_sweep): the bare cores
    # are its jobs.
    shell = synthesise_designs(hws, families, cache, pool, names=[f"axi {n}" for n in names],
                               progress=progress, shell="axi", known=known, **SWEEP_FLOW)
    bare = synthesise_designs(hws, families, cache, pool, names=names, progress=progress,
                              known=known, **SWEEP_FLOW)
    return [{"point": list(point), "features": resources.features(hw),
             "shell_features": resources.shell_features(hw),
             "stream_bytes": list(stream_bytes(hw)),
             "synthesis": {f: {"blocks": s["blocks"], "total": s["total"],
                               "seconds": s["seconds"]} for f, s in design.items()},
             "bare": {f: b["total"] for f, b in core.items()},
             "keys": {f: s["key"] for f, s in design.items()},
             "bare_keys": {f: b["key"] for f, b in core.items()},
             "_results": [*design.values(), *core.values()]}
            for point, hw, design, core in zip(points, hws, shell, bare, strict=True)]


def calibrate_shell(cache: Path, scheduler: str | None = None, fresh: bool = False) -> dict:
    """Fit the model's ``shell`` block (:func:`spinal_hw.resources.fit_shell`) on
    :func:`shell_sweep` and store it as the calibration file's ``shell.axi`` section, the
    rest of the file as it was; the jobs the file records by key are reused unless
    ``fresh`` (as in :func:`calibrate`)."""
    digest = resources.shell_digest()
    data = resources.load_calibration()
    known = {} if fresh else recorded_results(data)
    start = time.perf_counter()
    with open_pool(scheduler, needs=(TOOLS["yosys"],)) as pool:
        print(f"shell calibration on {pool.describe()}", file=sys.stderr, flush=True)
        points = shell_sweep(cache, pool, known=known)
    seconds = time.perf_counter() - start
    print(f"shell calibration: {seconds:.1f} s", file=sys.stderr, flush=True)
    jobs = _reused(points)
    if resources.shell_digest() != digest:
        raise SystemExit("the generator's or the shell's sources changed during the "
                         "calibration; run it again")
    section = {"tool": tool_versions()["yosys"], "shell_sha256": digest,
               "note": "written by bench/estimate.py --calibrate-shell; the shell block is "
                       "fitted on the shell design's total minus the bare core's (both "
                       "synthesised), point as in the core's points",
               "jobs": jobs, "coefficients": resources.fit_shell(points), "points": points}
    section["errors"] = shell_errors(section, data["coefficients"])
    data.setdefault("shell", {})["axi"] = section
    _write_json(resources.CALIBRATION_FILE, data)
    return section


def shell_errors(section: dict, core: dict | None = None) -> dict:
    """Errors of the ``shell`` block on its calibration points, per family and resource
    (``lut``, ``ff``, ``bram``, ``dsp``): of the fit (``fit``) and leave-one-out (each point
    predicted by a fit on the others, ``holdout``), relative to the synthesised shell design's
    total (the block's error is the whole estimate's, the core's model apart; relative to the
    difference itself it means little where the writable core saves about what the shell
    adds: the row-parallel designs); with the core's ``coefficients`` also ``estimate``, the
    core's model plus the shell block against the shell design's synthesis."""
    points = section["points"]
    out: dict = {}
    for kind in ("fit", "holdout"):
        rows = []
        for k, p in enumerate(points):
            coefs = (section["coefficients"] if kind == "fit"
                     else resources.fit_shell(points[:k] + points[k + 1:]))
            for fam in p["synthesis"]:
                model = resources.evaluate(coefs[fam], {"shell": p["shell_features"]})["shell"]
                synth = resources.shell_overhead(p, fam)
                total = p["synthesis"][fam]["total"]
                err = {r: round((model[r] - synth[r]) / max(total[r], 1), 4)
                       for r in ("lut", "ff", "bram", "dsp")}
                rows.append({"point": p["point"], "family": fam, "relative_error": err})
        out[kind] = _worst(rows)
    if core is not None:
        # The whole estimate of --shell axi: the core's model and the shell block (fitted).
        rows = []
        for p in points:
            for fam in p["synthesis"]:
                blocks = resources.evaluate(core[fam], p["features"])
                blocks["shell"] = resources.evaluate(section["coefficients"][fam],
                                                     {"shell": p["shell_features"]})["shell"]
                total = p["synthesis"][fam]["total"]
                err = {r: round((sum(b[r] for b in blocks.values()) - total[r])
                                / max(total[r], 1), 4) for r in ("lut", "ff", "bram", "dsp")}
                rows.append({"point": p["point"], "family": fam, "relative_error": err})
        out["estimate"] = _worst(rows)
    return out


def _worst(rows: list[dict]) -> dict:
    """``rows`` of relative errors and the worst absolute one per resource."""
    return {"worst_abs_relative_error": {r: max(abs(row["relative_error"][r]) for row in rows)
                                         for r in rows[0]["relative_error"]}, "rows": rows}


#: The committed record of the compact config's estimate (``--record-compact``).
COMPACT_RECORD = ROOT / "bench" / "results" / "estimate_compact.json"

#: The config of the record and of the timing run, as the command line names it.
COMPACT_CONFIG = "compact"


def _estimate_argv(cache: Path) -> list[str]:
    return [str(ROOT / ".venv" / "bin" / "spinal-hw"), "estimate", "--config", COMPACT_CONFIG,
            "--cache", str(cache), "--json"]


def compact_hw() -> HardwareParams:
    """The compact config's design as ``spinal-hw estimate --config compact`` builds it (the
    untrained seed-0 network of the config, the config's array)."""
    from spinal_hw.config import load_config

    config = load_config(CONFIGS / "compact.yaml")
    return HardwareParams.from_artifact(untrained_artifact(config), config.array)


def compact_keys(families=tuple(FAMILIES), hw: HardwareParams | None = None
                 ) -> dict[str, str]:
    """Today's synthesis key of the compact design (``hw``, else :func:`compact_hw`'s) per
    family (its Verilog generated in a scratch directory; no Yosys run)."""
    from spinal_hw.estimate import design_jobs

    design = hw if hw is not None else compact_hw()
    return {job.family: job.key for job in design_jobs([design], families)[0]}


def compact_record(result: dict, seconds: float) -> dict:
    """The record of ``result`` (``estimate --config compact --json``), which took
    ``seconds``, with each family's synthesis key; refused if the key of the result is not
    the key of today's job (the design changed during the estimate). The keys, not a digest
    of the generator's sources, say whether the record is today's: sources that change and
    give the same Yosys inputs keep it."""
    keys = compact_keys(tuple(result["families"]))
    ran = {name: fam["key"] for name, fam in result["families"].items()}
    if ran != keys:
        raise SystemExit("the generator's sources changed during the estimate (its synthesis "
                         "keys are no longer today's); run it again")
    return {"note": "written by bench/estimate.py --record-compact (or its timing run); "
                    "tests/test_estimate.py requires synthesis_keys to be today's keys of "
                    "the compact design and holds the analytic model to these syntheses",
            "command": f"spinal-hw estimate --config {COMPACT_CONFIG} --json",
            "estimate_s": round(seconds, 1),
            "synthesis_keys": keys, "estimate": result}


def record_compact(cache: Path) -> dict:
    """Run ``spinal-hw estimate --config compact --json`` (cache ``cache``) and write its
    record (:func:`compact_record`) to :data:`COMPACT_RECORD`."""
    start = time.perf_counter()
    proc = subprocess.run(_estimate_argv(cache), capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise SystemExit(f"spinal-hw estimate failed (exit {proc.returncode}): "
                         f"{proc.stderr.strip()}")
    record = compact_record(json.loads(proc.stdout), time.perf_counter() - start)
    _write_json(COMPACT_RECORD, record)
    return record


#: How docs/results.md names each family's flow and cells in the compact table: the
#: synthesis command, the carry, block RAM and DSP cells (None: counted, not named).
COMPACT_TABLE_NAMES = {
    "xilinx7": ("xilinx7 (`synth_xilinx`)", "CARRY4", "RAMB36", "DSP48E1"),
    "ecp5": ("ecp5 (`synth_ecp5`)", "CCU2C", "DP16KD", "MULT18X18D"),
    "ice40": ("ice40 UltraPlus (`synth_ice40 -dsp`)", None, "EBR", "SB_MAC16"),
}


def compact_table(record: dict) -> str:
    """Markdown table of the compact record (:data:`COMPACT_RECORD`): per family the
    synthesised totals, the model's LUT and FF, Yosys' seconds and the energy per inference
    (rendering only)."""
    lines = ["| family | LUT | FF | carry | BRAM | DSP | LUT RAM | model LUT / FF | synthesis | "
             "energy / inference |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for fam, f in record["estimate"]["families"].items():
        label, carry, bram, dsp = COMPACT_TABLE_NAMES[fam]
        t, model, energy = f["total"], f["model"]["total"], f["energy"]
        lines.append(
            f"| {label} | {t['lut']:,} | {t['ff']:,} | {t['carry']:,}"
            f"{' ' + carry if carry else ''} | {t['bram']:g} {bram} | {t['dsp']:,} {dsp} | "
            f"{t['lutram']:,} | {model['lut']:,.0f} / {model['ff']:,.0f} | "
            f"{f['seconds']:.0f} s | {energy['energy_uj']:.2f} uJ "
            f"({energy['power_mw']:.3g} mW) |")
    return "\n".join(lines)


def time_estimate(cache: Path) -> dict:
    shutil.rmtree(cache, ignore_errors=True)
    runs = []
    for _ in range(2):
        start = time.perf_counter()
        proc = subprocess.run(_estimate_argv(cache), capture_output=True, text=True,
                              check=True, cwd=ROOT)
        runs.append((time.perf_counter() - start, json.loads(proc.stdout)))
    (cold, first), (warm, second) = runs
    _write_json(COMPACT_RECORD, compact_record(first, cold))
    fam = first["families"]
    return {"config": "spinal_hw/configs/compact.yaml",
            "estimate_cold_s": round(cold, 1), "estimate_cached_s": round(warm, 1),
            "synthesis_s": {k: v["seconds"] for k, v in fam.items()},
            "fmax": first.get("fmax"),
            "lut_ff": {k: [v["total"]["lut"], v["total"]["ff"]] for k, v in fam.items()},
            "cached_second_run": all(v["cached"] for v in second["families"].values()),
            "tools": first["tools"]}


def holdout(calibration: dict, scheduler: str | None = None) -> dict:
    """Leave-one-out errors of the resource model: each calibration design predicted by a fit
    on the others (how well the model interpolates between the designs it was fitted on);
    the fits, a task each, spread over the executor of ``scheduler``
    (:mod:`spinal_hw.executor`)."""
    points = calibration["points"]
    folds = [(f"without {held['point']}", (points[:k] + points[k + 1:],))
             for k, held in enumerate(points)]
    with open_pool(scheduler) as pool:
        fits = run_tasks(pool, resources.fit, folds, what="hold-out fits")
    rows = model_errors(points, fits)
    return {"designs": len(points), "worst_abs_relative_error": _rounded(worst_errors(rows)),
            "rows": _rounded_rows(rows)}


def fit_errors(calibration: dict) -> dict:
    """The committed model against each calibration design it was fitted on (what
    tests/test_resources.py bounds): the worst relative error per resource, row-parallel
    designs (held to a wider bound) apart from the others, and every design's."""
    points = calibration["points"]
    rows = model_errors(points, [calibration["coefficients"]] * len(points))

    def row_parallel(row) -> bool:
        return row["point"][8].get("dataflow") == "row_parallel"

    return {"designs": len(points),
            "worst_abs_relative_error": _rounded(
                worst_errors(rows, lambda row: not row_parallel(row))),
            "worst_abs_relative_error_row_parallel": _rounded(worst_errors(rows, row_parallel)),
            "rows": _rounded_rows(rows)}


def model_errors(points: list[dict], coefficients: list[dict]) -> list[dict]:
    """Per point and family, the relative error of ``coefficients[k]``'s model of point k
    against its synthesis, for :data:`HOLDOUT_RESOURCES` (unrounded; the commands round
    what they print)."""
    rows = []
    for held, coefs in zip(points, coefficients, strict=True):
        for family, synth in held["synthesis"].items():
            blocks = resources.evaluate(coefs[family], held["features"])
            errors = {}
            for r in HOLDOUT_RESOURCES:
                model = sum(b[r] for b in blocks.values())
                errors[r] = (model - synth["total"][r]) / max(synth["total"][r], 1)
            rows.append({"point": held["point"], "family": family, "relative_error": errors})
    return rows


def worst_errors(rows: list[dict], keep=None) -> dict[str, float]:
    """The worst absolute error per resource of the rows (:func:`model_errors`', or the shell
    calibration's ``errors``) that ``keep`` takes (every row without it)."""
    kept = [row for row in rows if keep is None or keep(row)]
    return {r: max(abs(row["relative_error"][r]) for row in kept) for r in HOLDOUT_RESOURCES}


def _rounded(errors: dict[str, float]) -> dict[str, float]:
    return {r: round(e, 4) for r, e in errors.items()}


def _rounded_rows(rows: list[dict]) -> list[dict]:
    return [{**row, "relative_error": _rounded(row["relative_error"])} for row in rows]


#: The totals :func:`holdout` compares (BRAM relative to the synthesised count, at least 1:
#: a design of no block RAM that the model gives half a block misses by 0.5).
HOLDOUT_RESOURCES = ("lut", "ff", "dsp", "bram")


PAPER = {"latency_ms": 2.19, "lut": 51953, "ff": 27880, "bram": 169, "energy_uj": 870.0}


#: The device of the paper-table row that streams the weights (the largest 7-series part in
#: spinal_hw/configs/devices.yaml) and the external port it is given: a full 128 x 8-bit row
#: per beat.
STREAM_DEVICE, STREAM_BUS_BITS = "xc7k325t", 1024


def paper_comparison(vectors: int) -> dict:
    """The upstream network at 20 MHz against the paper's figures (REFERENCE section 1).

    Designs of the sweep over columns and both dataflows (:func:`spinal_hw.size.
    candidate_arrays`), at the golden model's activity on synthetic latents (slowest
    vector): the smallest (fewest modelled LUTs) below the paper's 2.19 ms and the fastest
    within its 51,953 LUTs, both with the weights on chip (more than any 7-series part
    holds), and the smallest below 2.19 ms that fits :data:`STREAM_DEVICE` with its weights
    streamed through the external port. Resources are the analytic model's (xilinx7;
    synthesising the full design is out of reach of a benchmark run), energies the xilinx7
    defaults.
    """
    from quantize.latents import synthetic_latents
    from spinal_hw.config import DATAFLOWS, NEURON_SHARES, load_config
    from spinal_hw.estimate import device
    from spinal_hw.size import BRAM_BITS, activity, candidate_arrays, evaluate, over_device

    config = load_config(CONFIGS / "neurovla_libero.yaml")
    artifact = untrained_artifact(config)
    net = config.network
    act = activity(artifact, "golden",
                   latents=synthetic_latents(vectors, net.timesteps, net.d_in, 1))
    cal = resources.load_calibration()
    dev = device(STREAM_DEVICE)

    def sweep(array, weights, dev=None):
        return [evaluate(HardwareParams.from_artifact(artifact, a), act, "xilinx7", cal)
                for a in candidate_arrays(artifact, array, DATAFLOWS, weights, dev,
                                          "xilinx7", None, NEURON_SHARES)]

    points = sweep(config.array, "on-chip")
    fast = [p for p in points if p["latency_ms"] < PAPER["latency_ms"]]
    small = [p for p in points if p["lut"] <= PAPER["lut"]]
    rows = {}
    if fast:
        rows["smallest below 2.19 ms"] = min(fast, key=lambda p: p["lut"])
    if small:
        rows["fastest within 51,953 LUTs"] = min(small, key=lambda p: p["latency_ms"])
    streamed = sweep(dataclasses.replace(config.array, external_bus_bits=STREAM_BUS_BITS),
                     "external", dev)
    fits = [p for p in streamed if p["latency_ms"] < PAPER["latency_ms"]
            and not over_device(p, dev, "xilinx7")]
    if fits:
        rows[f"smallest below 2.19 ms on {STREAM_DEVICE.upper()}, weights streamed"] = \
            min(fits, key=lambda p: p["lut"])
    return {"paper": PAPER, "rows": rows, "tool": cal["tool"],
            "activity": f"golden model, {vectors} synthetic latent sequences (seed 1), "
                        "slowest vector",
            "weight_bits": points[0]["weight_bits"],
            "stream": {"device": STREAM_DEVICE, "external_bus_bits": STREAM_BUS_BITS,
                       "external_latency": config.array.external_latency},
            "largest_7series_bram_bits": {"device": STREAM_DEVICE,
                                          "bits": dev["bram"] * BRAM_BITS["xilinx7"]}}


def paper_table(data: dict) -> str:
    """Markdown table of :func:`paper_comparison` (rendering only)."""
    p = data["paper"]
    lines = ["| design | columns | dataflow | weights | latency | LUT | FF | BRAM (36 Kb) | "
             "DSP | energy |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
             f"| paper (FPGA, 20 MHz) | ? | ? | ? | {p['latency_ms']} ms | {p['lut']:,} | "
             f"{p['ff']:,} | {p['bram']} | ? | {p['energy_uj'] / 1000:.2f} mJ |"]
    for name, r in data["rows"].items():
        lines.append(f"| ours: {name} | {r['columns']} | {r['dataflow']} | {r['weights']} | "
                     f"{r['latency_ms']:.3f} ms | {r['lut']:,.0f} | {r['ff']:,.0f} | "
                     f"{r['bram']:,.0f} | {r['dsp']:,.0f} | {r['energy_uj'] / 1000:.3f} mJ |")
    return "\n".join(lines)


def _point_label(point) -> str:
    """A calibration point in this module's notation: its tuple, then what its array
    overrides (``row-parallel``, ``external, 64-bit``)."""
    *network, array = point
    kinds = (["row-parallel"] if array.get("dataflow") == "row_parallel" else []) + (
        [f"external, {array['external_bus_bits']}-bit"] if "external_bus_bits" in array else [])
    return " ".join([f"`({', '.join(map(str, network))})`", *kinds])


def shell_table(calibration: dict) -> str:
    """Markdown table of the shell calibration (``shell.axi.points`` of ``calibration``):
    per point and family, LUT / FF / BRAM of the ``shell`` block, of the shell design, of the
    bare core, and the shell design's total less the bare core's (rendering only)."""
    def cells(c: dict) -> str:
        return f"{c['lut']:g} / {c['ff']:g} / {c['bram']:g}"

    lines = ["| point (`bench/estimate.py` notation) | family | `shell` block LUT / FF / BRAM "
             "| shell design LUT / FF / BRAM | bare core LUT / FF / BRAM | difference LUT / FF "
             "/ BRAM |",
             "| --- | --- | --- | --- | --- | --- |"]
    for rec in calibration["shell"]["axi"]["points"]:
        label = _point_label(rec["point"])
        for fam, synth in rec["synthesis"].items():
            total, bare = synth["total"], rec["bare"][fam]
            diff = {k: total[k] - bare[k] for k in ("lut", "ff", "bram")}
            lines.append(f"| {label}{' ' if label else ''}| {fam} | "
                         f"{cells(synth['blocks']['shell'])} | "
                         f"{cells(total)} | {cells(bare)} | {cells(diff)} |")
            label = ""
    return "\n".join(lines)


def shell_errors_table(calibration: dict) -> str:
    """Markdown table of the shell calibration's errors (``shell.axi.errors``): the worst
    absolute LUT and FF error per family of the fit and of the leave-one-out predictions,
    row-parallel designs apart (rendering only)."""
    errors = calibration["shell"]["axi"]["errors"]
    families = list(dict.fromkeys(row["family"] for row in errors["fit"]["rows"]))

    def worst(kind: str, row_parallel: bool) -> tuple[int, str]:
        rows = [r for r in errors[kind]["rows"]
                if (r["point"][8].get("dataflow") == "row_parallel") == row_parallel]
        designs = len({json.dumps(r["point"]) for r in rows})
        cells = []
        for fam in families:
            mine = worst_errors(rows, lambda r, fam=fam: r["family"] == fam)
            cells.append(" / ".join(f"{mine[k]:.1%}".replace("%", " %") for k in ("lut", "ff")))
        return designs, " | ".join(cells)

    lines = ["| |" + "".join(f" {fam} LUT / FF |" for fam in families),
             "| --- |" + " --- |" * len(families)]
    n, cells = worst("fit", False)
    lines.append(f"| fit, {n} broadcast and external designs | {cells} |")
    lines.append(f"| leave-one-out, the same | {worst('holdout', False)[1]} |")
    n, cells = worst("holdout", True)
    lines.append(f"| leave-one-out, the {n} row-parallel designs | {cells} |")
    return "\n".join(lines)


def time_size() -> dict:
    """One `size` sweep of the upstream network (2.19 ms budget, worst case, no RTL run)."""
    out = ROOT / "build" / "bench" / "size"
    argv = [str(ROOT / ".venv" / "bin" / "spinal-hw"), "size", "--config",
            str(CONFIGS / "neurovla_libero.yaml"), "--latency-budget-ms", "2.19",
            "--sim", "none", "--out", str(out), "--json"]
    start = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    swept = json.loads((out / "size.json").read_text())["points"] if proc.returncode == 0 else []
    return {"size_sweep_s": round(seconds, 1), "size_exit_status": proc.returncode,
            "size_points": len(swept),
            "size_result": json.loads(proc.stdout)["chosen"] if proc.returncode == 0
            else proc.stderr.strip()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calibrate", action="store_true")
    parser.add_argument("--calibrate-shell", action="store_true",
                        help="fit the resource model's AXI shell block (SHELL_POINTS)")
    parser.add_argument("--fresh", action="store_true",
                        help="with --calibrate or --calibrate-shell: synthesise every design "
                             "(or read the synthesis cache) instead of reusing the "
                             "calibration's recorded results of the same synthesis keys")
    parser.add_argument("--paper", action="store_true",
                        help="the paper comparison of docs/results.md (markdown table and JSON)")
    parser.add_argument("--holdout", action="store_true",
                        help="leave-one-out errors of the resource model on its calibration")
    parser.add_argument("--record-compact", action="store_true",
                        help="estimate the compact config (three families) and write "
                             "bench/results/estimate_compact.json, the record "
                             "tests/test_estimate.py reads")
    parser.add_argument("--fit-errors", action="store_true",
                        help="the committed model's errors on its own calibration designs")
    parser.add_argument("--compact-table", action="store_true",
                        help="docs/results.md's table of the compact estimate, from "
                             "bench/results/estimate_compact.json")
    parser.add_argument("--shell-table", action="store_true",
                        help="the shell calibration's tables of docs/estimates.md (cells "
                             "and errors), from the committed calibration")
    parser.add_argument("--vectors", type=int, default=64)
    parser.add_argument("--cache", default=str(DEFAULT_CACHE))
    parser.add_argument("--json", default=None)
    parser.add_argument("--scheduler", default=None,
                        help="where --calibrate's syntheses and --holdout's fits run: "
                             "dask-local (default), local or tcp://HOST:PORT "
                             "(spinal_hw/executor.py)")
    args = parser.parse_args()
    if args.calibrate:
        data = calibrate(Path(args.cache), args.scheduler, args.fresh)
        emit({"calibration": str(resources.CALIBRATION_FILE), "tool": data["tool"],
              "points": len(data["points"])}, args.json)
        return
    if args.calibrate_shell:
        section = calibrate_shell(Path(args.cache), args.scheduler, args.fresh)
        emit({"calibration": str(resources.CALIBRATION_FILE), "tool": section["tool"],
              "shell_points": len(section["points"]),
              "errors": {k: v["worst_abs_relative_error"]
                         for k, v in section["errors"].items()}}, args.json)
        return
    if args.fit_errors:
        emit(fit_errors(resources.load_calibration()), args.json)
        return
    if args.compact_table:
        print(compact_table(json.loads(COMPACT_RECORD.read_text())))
        return
    if args.shell_table:
        calibration = resources.load_calibration()
        print(shell_table(calibration) + "\n\n" + shell_errors_table(calibration))
        return
    if args.holdout:
        emit(holdout(resources.load_calibration(), args.scheduler), args.json)
        return
    if args.record_compact:
        record = record_compact(Path(args.cache))
        fams = record["estimate"]["families"]
        emit({"record": str(COMPACT_RECORD.relative_to(ROOT)), "estimate_s": record["estimate_s"],
              "synthesis_keys": record["synthesis_keys"],
              "lut_ff": {k: [v["total"]["lut"], v["total"]["ff"]] for k, v in fams.items()},
              "synthesis_s": {k: v["seconds"] for k, v in fams.items()},
              "cached": {k: v["cached"] for k, v in fams.items()}}, args.json)
        return
    if args.paper:
        data = paper_comparison(args.vectors)
        print(paper_table(data), file=sys.stderr)
        emit(data, args.json)
        return
    record = {**time_estimate(Path(args.cache) / "bench"), **time_size()}
    emit(record, args.json)


if __name__ == "__main__":
    main()
