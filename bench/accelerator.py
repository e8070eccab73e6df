"""Accelerator benchmark: cycles, latency, utilisation and roofline per config, plus the
co-simulation speed of the Verilator backend.

Usage: ``.venv/bin/python bench/accelerator.py [--vectors 64] [--cosim-vectors 1000]
[--json OUT]``.

Cycles come from the cycle model on the golden model's activity (the tests hold the cycle
model equal to the RTL's counter on every vector); the compact config is also run on
Verilator, which confirms its cycles and measures inferences per second. Networks are the
upstream initialisation (seed 0) fed synthetic latents (seed 1).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from _record import emit

from quantize.golden import GoldenModel
from quantize.latents import synthetic_latents
from quantize.quantizer import quantize_model
from quantize.spinal import build_model
from sim.session import RTLSession
from sim.verify import check_rtl, synthetic_words
from sim.verilog_backend import capacity_for
from spinal_hw.config import DATAFLOWS, load_config
from spinal_hw.cycle_model import performance, read_ports
from spinal_hw.params import HardwareParams

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "spinal_hw" / "configs" / "compact.yaml"
LIBERO = ROOT / "spinal_hw" / "configs" / "neurovla_libero.yaml"
PAPER_MS = 2.19


#: External-weight points of the upstream topology: the on-chip budget of an Artix-7 100T's
#: block RAM (135 x 36 kbit), latency 8 cycles, port widths from one DDR3 x16 beat up.
EXTERNAL = {"weight_budget_kbit": 4860, "external_latency": 8, "buses": [64, 256, 1024],
            "columns": [64, 128]}


def activity(config_path: Path, vectors: int):
    """``(config, artifact, xq, ref, active, nonzero)``: the upstream-initialised network of
    a config quantised, and the golden model's activity on synthetic vectors."""
    config = load_config(config_path)
    net = config.network
    artifact = quantize_model(build_model(net, 0), config,
                              synthetic_latents(64, net.timesteps, net.d_in, 0))
    xq = synthetic_words(artifact, vectors, 1)
    ref = GoldenModel(artifact)(xq)
    act = ref.activity
    return config, artifact, xq, ref, act.active_inputs, act.nonzero_inputs


def external_points(config_path: Path, act) -> list[dict]:
    config, artifact, _, _, active, nonzero = act
    rows = []
    for c in EXTERNAL["columns"]:
        for bus in EXTERNAL["buses"]:
            hw = HardwareParams.from_artifact(artifact, dataclasses.replace(
                config.array, columns=c, weight_budget_kbit=EXTERNAL["weight_budget_kbit"],
                external_bus_bits=bus, external_latency=EXTERNAL["external_latency"]))
            perf = performance(hw, active, nonzero)
            rows.append({"config": config_path.name, "columns": c, "external_bus_bits": bus,
                         "external_weights": hw.external_weights,
                         "weight_bits_total": hw.weight_bits_total,
                         "beats_per_row": hw.beats_per_row, **perf,
                         "below_paper_2_19_ms": perf["latency_ms_at_clock"] < PAPER_MS})
    return rows


def design_point(config_path: Path, columns: list[int], act) -> list[dict]:
    config, artifact, _, ref, active, nonzero = act
    rows = []
    for dataflow in DATAFLOWS:
        for c in columns:
            hw = HardwareParams.from_artifact(artifact, dataclasses.replace(
                config.array, columns=c, dataflow=dataflow))
            perf = performance(hw, active, nonzero)
            rows.append({"config": config_path.name, "dataflow": dataflow, "columns": c,
                         "rows": hw.rows, "weight_read_ports": read_ports(hw), **perf,
                         "below_paper_2_19_ms": perf["latency_ms_at_clock"] < PAPER_MS,
                         "spike_rate": [float(r.spk.mean()) for r in ref.layers
                                        if r.spk is not None]})
    return rows


def cosim_speed(artifact, xq) -> dict:
    """Inferences per second of one Verilator session, as a co-simulation keeps it: a first
    request builds and warms it off the clock, the second is timed; ``simulator_real_s`` is
    the harness's own time (its C++ main's clock) of that request."""
    work = ROOT / "build" / "bench" / "cosim"
    with RTLSession(artifact, "verilator", capacity=capacity_for(len(xq)),
                    work_dir=work) as rtl:
        rtl.run(xq)
        before = rtl.sim_seconds
        t0 = time.perf_counter()
        run = rtl.run(xq)
        wall = time.perf_counter() - t0
        sim_real = rtl.sim_seconds - before
    agree = check_rtl(artifact, xq, run).agreement()
    return {"vectors": len(xq), "bit_exact": agree["bit_exact"],
            "cycle_model_exact": agree["cycle_model_exact"],
            "wall_s": wall, "inferences_per_s": len(xq) / wall,
            "simulator_real_s": sim_real,
            "share_outside_simulator": (wall - sim_real) / wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vectors", type=int, default=64,
                        help="vectors for the activity of each design point")
    parser.add_argument("--cosim-vectors", type=int, default=1000,
                        help="vectors of the timed Verilator co-simulation")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    compact_act = activity(CONFIG, args.vectors)
    libero_act = activity(LIBERO, min(args.vectors, 32))
    compact = design_point(CONFIG, [8, 16, 32], compact_act)
    libero = design_point(LIBERO, [64, 128, 256, 512], libero_act)
    artifact = compact_act[1]
    xq_c = synthetic_words(artifact, args.cosim_vectors, 2)
    external = external_points(LIBERO, libero_act)
    record = {"benchmark": "accelerator", "compact": compact, "neurovla_libero": libero,
              "neurovla_libero_external_weights": external,
              "external_assumptions": EXTERNAL,
              "cosim_verilator_compact": cosim_speed(artifact, xq_c),
              "config": str(CONFIG.relative_to(ROOT))}
    emit(record, args.json)


if __name__ == "__main__":
    main()
