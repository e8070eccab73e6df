"""The upstream network's weights streamed through the AXI shell's AXI4 read master.

Usage::

    SPINAL_HW_CACHE=$PWD/build nice .venv/bin/python bench/axi_upstream.py
    SPINAL_HW_CACHE=$PWD/build nice .venv/bin/python bench/axi_upstream.py --design streamed-64-s4

Generates the AXI shell (``spinal-hw generate --shell axi``) of a streamed design of
``bench/upstream.py`` (the upstream topology, untrained seed-0 network, weights external at
1024 bits; default ``streamed-67``, the paper-comparison row), builds it on Verilator, runs
``--vectors`` synthetic input vectors through the host driver with cocotbext-axi's DRAM model
(``AxiRamRead``, fixed latency, holding ``mem/weights_ext.hex``) serving the weights
(``sim/tests_cocotb/axi_master.py``, test ``weights_over_axi``), and compares the actions with
the golden model and every counter read over AXI4-Lite with the cycle model at the DRAM
model's latency. Writes ``bench/results/axi_upstream.json``: the bit-exact count, the cycles
against the model per vector, the wall times (generate, Verilator build, simulation) and the
Verilator version. Not part of ``make test``.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.upstream import DESIGNS, design_array, upstream_config  # noqa: E402
from quantize.flow import untrained_artifact  # noqa: E402
from quantize.golden import GoldenModel  # noqa: E402
from sim.axi_bench import AXI_RAM_LATENCY  # noqa: E402
from sim.runner import build, run  # noqa: E402
from sim.verify import synthetic_words  # noqa: E402
from spinal_hw.cycle_model import expected_counters  # noqa: E402
from spinal_hw.errors import SpinalError  # noqa: E402
from spinal_hw.fsutil import atomic_file  # noqa: E402
from spinal_hw.generate import generate  # noqa: E402
from spinal_hw.params import HardwareParams  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "axi_upstream.json"
#: A base above 4 GiB (WEIGHT_BASE_HI in use), beat-aligned.
WEIGHT_BASE = 0x1_0000_0000


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", default="streamed-67", choices=sorted(DESIGNS))
    ap.add_argument("--vectors", type=int, default=5)
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("-o", "--output", type=Path, default=RESULTS)
    args = ap.parse_args(argv)

    cache = Path(os.environ.get("SPINAL_HW_CACHE", ROOT / "build"))
    work = cache / "axi_upstream" / args.design
    config = upstream_config()
    artifact = untrained_artifact(config)
    array = design_array(config, args.design)
    artifact = dataclasses.replace(artifact, config=dataclasses.replace(config, array=array))
    hw = HardwareParams.from_artifact(artifact)
    times = {}
    t = time.monotonic()
    design = work / "up"
    try:
        info = generate(artifact, design, shell="axi", name="up", force=True)
    except SpinalError as e:       # e.g. a port wider than the AXI4 master takes
        print(f"{args.design}: {e}", file=sys.stderr)
        return 2
    times["generate_s"] = round(time.monotonic() - t, 1)
    print(f"generated {info['top']} in {times['generate_s']} s", flush=True)

    sources = [design / f"{info['top']}.v"]
    t = time.monotonic()
    build(sources, info["top"], simulator="verilator", build_args=["--no-timing"],
          timeout_s=6 * 3600)
    times["verilator_build_s"] = round(time.monotonic() - t, 1)
    print(f"Verilator build in {times['verilator_build_s']} s", flush=True)

    xq = synthetic_words(artifact, args.vectors, args.seed)
    run_dir = work / "run"
    run_dir.mkdir(parents=True, exist_ok=True)
    if not (run_dir / "mem").exists():
        (run_dir / "mem").symlink_to(design / "mem")
    np.save(run_dir / "vectors.npy", xq)
    t = time.monotonic()
    result = run(sources, info["top"], "sim.tests_cocotb.axi_master", simulator="verilator",
                 testcase="weights_over_axi", build_args=["--no-timing"],
                 test_params={"design": str(design), "vectors": str(run_dir / "vectors.npy"),
                              "out": str(run_dir / "out"), "weight_base": WEIGHT_BASE,
                              "stalled_vectors": 0},
                 test_dir=run_dir, timeout_s=6 * 3600)
    result.check()
    times["simulation_s"] = round(time.monotonic() - t, 1)
    with np.load(run_dir / "out" / "weights_over_axi.npz") as npz:
        got = dict(npz)

    ref = GoldenModel(artifact)(xq)
    model = expected_counters(hw, ref, axi_read_latency=AXI_RAM_LATENCY)
    exact = [bool(np.array_equal(got["actions"][i], ref.actions_int[i]))
             for i in range(args.vectors)]
    counters_equal = {name: bool(np.array_equal(got[f"counter_{name}"], values))
                      for name, values in model.items()}
    regs = {r["name"]: r.get("value") for r in
            json.loads((design / "up_regs.json").read_text())["registers"]}
    data = {
        "design": args.design, "array": {k: getattr(hw.array, k) for k in
                                         ("columns", "neuron_share", "external_bus_bits",
                                          "external_latency", "dataflow")},
        "shell": {"top": info["top"], "axi": {k: regs[k] for k in (
            "AXI_DATA_BITS", "AXI_ROW_BYTES", "AXI_MAX_BURST", "AXI_OUTSTANDING")},
            "weight_base": WEIGHT_BASE, "dram_model": "cocotbext-axi AxiRamRead",
            "dram_latency_cycles": AXI_RAM_LATENCY},
        "vectors": args.vectors, "seed": args.seed,
        "bit_exact": int(sum(exact)), "bit_exact_per_vector": exact,
        "cycles_rtl": [int(c) for c in got["counter_cycles"]],
        "cycles_model": [int(c) for c in model["cycles"]],
        "cycles_equal_model": counters_equal["cycles"],
        "counters_equal_model": counters_equal,
        "weight_reads": [int(c) for c in got["counter_weight_reads"]],
        "wall_s": times,
        "verilator": importlib.metadata.version("verilator"),
        "cocotb": importlib.metadata.version("cocotb"),
        "cocotbext_axi": importlib.metadata.version("cocotbext-axi"),
    }
    atomic_file(args.output, lambda tmp: tmp.write_text(json.dumps(data, indent=1) + "\n"))
    print(json.dumps({k: data[k] for k in ("bit_exact", "cycles_rtl", "cycles_model",
                                           "wall_s")}))
    return 0 if all(exact) and all(counters_equal.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
