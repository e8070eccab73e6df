"""Simulation speed on Verilator: the project's paths against a plain C++ testbench (issue 16).

Usage::

    .venv/bin/python bench/verilator_speed.py [--vectors 1000] [--json OUT]   # make bench-sim

On the compact design (``spinal-hw init --seed 0`` + ``quantize``, as ``make rtl``) and the
vectors ``spinal-hw verify --vectors N`` draws (seed 0), in one run:

* **limit**: a plain C++ testbench of ``spinal_accel`` that this script writes and builds
  (a C++ main drives the clock, feeds the tokens through the ready/valid handshake, drains
  the actions; ``verilator --cc --exe --build`` with the project's flags
  :data:`sim.compiled.OPT_ARGS`). Its actions and per-inference cycle counts must equal the
  project's: the bench fails otherwise.
* **simulator**: the project's simulator on the same vectors, the request ``verify`` makes
  (one :class:`sim.session.RTLSession` request on the compiled harness), in cycles/s as the
  harness itself reports them, and its ratio to the limit.
* **verify**: ``spinal-hw verify ARTIFACT --sim verilator --vectors N --json``, the whole
  command, build cached: inferences/s.
* **cosim**: ``spinal-hw cosim --episodes 0`` on Verilator, the whole command: steps/s; and
  the control loop alone (the summary's ``time_split_s``: cortex, cerebellum, accelerator,
  the batched references): ``loop_steps_per_s``.

Wall-clock numbers on a shared machine vary with its load: read them as a floor.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _record import emit

from quantize.artifact import load_artifact
from sim import compiled, tools
from sim.session import RTLSession
from sim.verify import synthetic_words
from sim.verilog_backend import capacity_for
from spinal_hw.generate import TOP, generated

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
CONFIG = ROOT / "spinal_hw" / "configs" / "compact.yaml"

#: The plain testbench: vectors.hex in, results.hex (one action word a line) and cycles.hex
#: (the accelerator's `cycles` counter at each `done`) out, no stalls, cycles and seconds on
#: stdout. Rendered with the design's token and action counts. Verilator spells a port's
#: double underscore ``___05F`` in C++.
PLAIN_MAIN = r"""
#include <chrono>
#include <cstdio>
#include <vector>
#include "V{top}.h"
#include "verilated.h"

int main(int argc, char** argv) {{
    VerilatedContext ctx;
    V{top} dut{{&ctx}};
    std::vector<unsigned> vec;
    FILE* f = std::fopen("vectors.hex", "r");
    unsigned word;
    while (std::fscanf(f, "%x", &word) == 1) vec.push_back(word);
    std::fclose(f);
    const size_t n = vec.size() / {tok};
    std::vector<unsigned> actions, cycles;
    actions.reserve(n * {act});
    // Two evaluations a cycle: the falling edge settles the new inputs, the rising edge
    // clocks them in (the design has no negative-edge logic).
    const auto start = std::chrono::steady_clock::now();
    unsigned long long ticks = 0;
    dut.tokens___05Fvalid = 0;
    dut.actions___05Fready = 0;
    dut.rst = 1;
    for (int k = 0; k < 2; ++k, ++ticks) {{
        dut.clk = 0; dut.eval(); dut.clk = 1; dut.eval();
    }}
    dut.rst = 0;
    size_t vi = 0;
    while (cycles.size() < n) {{
        dut.clk = 0;
        dut.tokens___05Fvalid = vi < vec.size();
        dut.tokens___05Fpayload = vi < vec.size() ? vec[vi] : 0;
        dut.actions___05Fready = 1;
        dut.eval();
        // Sample the handshakes before the edge, as the harness's registers do.
        const bool took = dut.tokens___05Fvalid && dut.tokens___05Fready;
        if (dut.actions___05Fvalid) actions.push_back(dut.actions___05Fpayload);
        if (dut.done) cycles.push_back(dut.cycles);
        dut.clk = 1;
        dut.eval();
        ++ticks;
        if (took) ++vi;
    }}
    const std::chrono::duration<double> took = std::chrono::steady_clock::now() - start;
    f = std::fopen("results.hex", "w");
    for (unsigned a : actions) std::fprintf(f, "%x\n", a);
    std::fclose(f);
    f = std::fopen("cycles.hex", "w");
    for (unsigned c : cycles) std::fprintf(f, "%x\n", c);
    std::fclose(f);
    std::printf("%llu %.6f\n", ticks, took.count());
    dut.final();
    return 0;
}}
"""


def _cli(*argv: str, cwd: Path | None = None) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    proc = subprocess.run([str(BIN / "spinal-hw"), *argv], capture_output=True, text=True,
                          cwd=cwd)
    return time.perf_counter() - start, proc


def _checked(what: str, proc: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    if proc.returncode != 0:
        raise SystemExit(f"{what} failed (exit {proc.returncode}): {proc.stderr[-2000:]}")
    return proc


def artifact_dir(work: Path) -> Path:
    """The compact design's artifact, made as ``make rtl`` makes it."""
    ckpt, art = work / "compact.pt", work / "artifact"
    _checked("init", _cli("init", "--config", str(CONFIG), "--seed", "0", "-o", str(ckpt))[1])
    _checked("quantize", _cli("quantize", str(ckpt), "--config", str(CONFIG), "-o",
                              str(art))[1])
    return art


def plain_limit(artifact, xq: np.ndarray, work: Path) -> dict:
    """Build and run the plain C++ testbench of ``spinal_accel`` on ``xq``."""
    design, info = generated(artifact)
    par = info["parameters"]
    tb = work / "plain"
    tb.mkdir(parents=True, exist_ok=True)
    main = tb / "plain_main.cpp"
    main.write_text(PLAIN_MAIN.format(top=TOP, tok=par["token_words"],
                                      act=par["action_words"]))
    mask = (1 << par["input_bits"]) - 1
    (tb / "vectors.hex").write_text("".join(f"{int(w) & mask:x}\n" for w in xq.reshape(-1)))
    obj = tb / "obj"
    start = time.perf_counter()
    cmd = ["verilator", "--cc", "--exe", "--build", "-j", "2", "-Mdir", str(obj), "--no-timing",
           "-Wno-fatal", *compiled.OPT_ARGS, "--top-module", TOP, "-o", "plain",
           str(main), str(design / f"{TOP}.v")]
    _checked("plain testbench build", subprocess.run(
        cmd, capture_output=True, text=True, env=tools.simulator_env("verilator")))
    build_s = time.perf_counter() - start
    out = _checked("plain testbench", subprocess.run([str(obj / "plain")], cwd=tb,
                                                     capture_output=True, text=True))
    ticks, seconds = out.stdout.split()
    mb = par["membrane_bits"]
    words = np.array([int(x, 16) for x in (tb / "results.hex").read_text().split()])
    actions = np.where(words >= 1 << (mb - 1), words - (1 << mb), words)
    cycles = np.array([int(x, 16) for x in (tb / "cycles.hex").read_text().split()])
    return {"cycles": int(ticks), "seconds": float(seconds),
            "cycles_per_s": int(ticks) / float(seconds), "build_s": build_s,
            "flags": ["--cc", "--exe", "--build", "--no-timing", *compiled.OPT_ARGS],
            "actions": actions, "inference_cycles": cycles}


def project_simulator(artifact, xq: np.ndarray) -> dict:
    """The request ``verify`` makes, on a build it has cached: one session request."""
    with RTLSession(artifact, "verilator", capacity=capacity_for(len(xq))) as rtl:
        start = time.perf_counter()
        run = rtl.run(xq)
        wall = time.perf_counter() - start
        return {"cycles": rtl.sim_cycles, "seconds": rtl.sim_seconds,
                "cycles_per_s": rtl.sim_cycles / rtl.sim_seconds,
                "request_wall_s": wall, "run": run}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--vectors", type=int, default=1000)
    parser.add_argument("--json", default=None)
    parser.add_argument("--no-cosim", action="store_true", help="skip the co-simulation")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench-sim-"))
    try:
        art_path = artifact_dir(work)
        artifact = load_artifact(art_path)
        # The vectors `verify --vectors N` draws (its --seed defaults to 0).
        xq = synthetic_words(artifact, args.vectors, 0)
        limit = plain_limit(artifact, xq, work)
        print(f"limit: {limit['cycles_per_s']:.0f} cycles/s", file=sys.stderr)
        # Warm the build cache first (verify's own build), so that no timing includes it.
        sim = project_simulator(artifact, xq)
        sim = project_simulator(artifact, xq)
        run = sim.pop("run")
        if not (np.array_equal(limit["actions"], run.actions_int.reshape(-1))
                and np.array_equal(limit["inference_cycles"], run.counters["cycles"])):
            raise SystemExit("the plain testbench and the project disagree")
        print(f"simulator: {sim['cycles_per_s']:.0f} cycles/s", file=sys.stderr)
        verify_s, proc = _cli("verify", "--artifact", str(art_path), "--sim", "verilator",
                              "--vectors", str(args.vectors), "--json")
        verify = json.loads(_checked("verify", proc).stdout)
        record = {
            "bench": "verilator_speed", "design": "spinal_hw/configs/compact.yaml (init --seed 0)",
            "vectors": args.vectors, "machine": {"cpus": os.cpu_count(),
                                                 "platform": platform.platform(),
                                                 "load_avg": os.getloadavg()},
            "verilator": tools.find_cached("verilator").version,
            "limit": {k: v for k, v in limit.items()
                      if k not in ("actions", "inference_cycles")},
            "simulator": {**sim, "ratio_to_limit": sim["cycles_per_s"] / limit["cycles_per_s"],
                          "bit_exact_with_limit": True},
            "verify": {"command": f"spinal-hw verify ARTIFACT --sim verilator --vectors "
                                  f"{args.vectors} --json", "wall_s": verify_s,
                       "inferences_per_s": args.vectors / verify_s,
                       "bit_exact": verify["bit_exact"],
                       "cycle_model_exact": verify["cycle_model_exact"]},
        }
        if not args.no_cosim:
            out = work / "cosim"
            cosim_s, proc = _cli("cosim", "--episodes", "0", "--backend", "verilator",
                                 "--out", str(out), "--json", cwd=ROOT)
            summary = json.loads((out / "summary.json").read_text())
            _checked("cosim", proc)
            split = summary["time_split_s"]
            record["cosim"] = {"command": "spinal-hw cosim --episodes 0", "wall_s": cosim_s,
                               "steps": summary["steps"],
                               "bit_exact_steps": summary["bit_exact_steps"],
                               "steps_per_s": summary["steps"] / cosim_s,
                               # The control steps alone (the summary's own timing), without
                               # the command's start, quantisation, build lookup and figures.
                               "loop_steps_per_s": summary["steps"] / split["total"],
                               "time_split_s": split}
        record["aims"] = {
            "verify_inferences_per_s>=300": record["verify"]["inferences_per_s"] >= 300,
            "simulator_ratio>=0.8": record["simulator"]["ratio_to_limit"] >= 0.8,
            **({"cosim_steps_per_s>=100": record["cosim"]["steps_per_s"] >= 100}
               if "cosim" in record else {}),
        }
        emit(record, args.json)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
