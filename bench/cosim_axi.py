"""The whole shipped episode on the AXI shell (``verilator-axi``) against the bare core
(``verilator``): equal steps, and what each costs (issue 15, point 4).

Usage::

    .venv/bin/python bench/cosim_axi.py [--episode 0] [--json bench/results/cosim_axi.json]

(``WORK`` in the recorded command lines is the bench's scratch directory.)

On the shipped sample (``spinal-hw cosim``'s default dataset), one whole episode, three runs
of the whole command:

1. ``spinal-hw cosim --episodes E --backend verilator``: quantises the policy's spinal SNN
   (the artifact of the other two runs) and co-simulates the bare core;
2. ``spinal-hw cosim --episodes E --backend verilator-axi --artifact A``: the AXI shell on
   Verilator, every inference through the host driver (its build warmed first by a
   one-vector ``verify``, so that no timing includes a compile);
3. ``spinal-hw cosim --episodes E --backend verilator --artifact A``: the bare core again, on
   the same footing as run 2 (no quantisation).

Every column of the three ``steps.csv`` but the wall times (actions of the RTL, the float
policy and the recording, cycles per pass, spikes per layer, clipped inputs, bit-exact flags)
must be equal: the bench fails otherwise. It reports each run's wall time, steps per second
and the seconds the runtime waited on the accelerator (``time_split_s.accelerator`` of the
summary), per inference.

Wall-clock numbers on a shared machine vary with its load: read them as a floor.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _record import emit

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _cli(*args: str) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    proc = subprocess.run([str(BIN / "spinal-hw"), *args], capture_output=True, text=True,
                          cwd=ROOT)
    return time.perf_counter() - start, proc


def _checked(what: str, proc: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    if proc.returncode != 0:
        raise SystemExit(f"{what} failed (exit {proc.returncode}): {proc.stderr.strip()}")
    return proc


def _steps(out: Path) -> list[dict[str, str]]:
    with open(out / "steps.csv") as f:
        return [{k: v for k, v in row.items() if not k.startswith("time_")}
                for row in csv.DictReader(f)]


def _run(name: str, work: Path, out: str, episode: int, backend: str, *extra: str) -> dict:
    command = ["cosim", "--episodes", str(episode), "--backend", backend, *extra,
               "--scheduler", "local", "--out", f"{work}/{out}", "--json"]
    shown = "spinal-hw " + " ".join(command).replace(str(work), "WORK")
    print(f"{name}: {shown}", file=sys.stderr)
    wall, proc = _cli(*command)
    _checked(name, proc)
    summary = json.loads((work / out / "summary.json").read_text())
    inferences = summary["energy"]["inferences"]
    accel = summary["time_split_s"]["accelerator"]
    return {"command": shown, "wall_s": wall,
            "steps": summary["steps"], "bit_exact_steps": summary["bit_exact_steps"],
            "steps_per_s": summary["steps"] / wall, "inferences": inferences,
            "accelerator_s": accel, "accelerator_ms_per_inference": 1e3 * accel / inferences,
            "cycles_mean": summary["cycles_mean"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench-cosim-axi-"))
    try:
        ep = args.episode
        first = _run("quantise + bare", work, "first", ep, "verilator")
        artifact = work / "first" / "artifact"
        # The shell's Verilator build, out of every timing.
        _checked("warm-up", _cli("verify", "--artifact", str(artifact), "--sim",
                                 "verilator-axi", "--vectors", "1", "--json")[1])
        axi = _run("verilator-axi", work, "axi", ep, "verilator-axi", "--artifact",
                   str(artifact))
        bare = _run("verilator", work, "bare", ep, "verilator", "--artifact", str(artifact))
        tables = {k: _steps(work / k) for k in ("first", "axi", "bare")}
        differing = [k for k, (a, b) in enumerate(zip(tables["axi"], tables["bare"],
                                                      strict=True)) if a != b]
        record = {
            "bench": "cosim_axi",
            "dataset": "the shipped sample (spinal-hw cosim's default)", "episode": ep,
            "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                        "load_avg": os.getloadavg()},
            "runs": {"quantise_and_bare": first, "verilator_axi": axi, "verilator": bare},
            "steps_equal": not differing and tables["first"] == tables["bare"],
            "compared_columns": list(tables["bare"][0]) if tables["bare"] else [],
            "first_differing_step": differing[0] if differing else None,
            "axi_over_bare_accelerator_time": axi["accelerator_s"] / bare["accelerator_s"],
        }
        emit(record, args.json)
        if not record["steps_equal"] or axi["bit_exact_steps"] != axi["steps"]:
            raise SystemExit("verilator-axi and verilator disagree")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
