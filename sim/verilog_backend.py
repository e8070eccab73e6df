"""Run the generated Verilog on Icarus or Verilator through the cocotb harness.

The design and the harness are regenerated from the artifact on every call (cheap); the
runner caches the simulator build by content, so a second call with the same design only
simulates. Inputs go in as ``vectors.hex``, results come back as ``results.hex`` and
``counters.hex``: nothing crosses the Python boundary per cycle.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from quantize.artifact import Artifact
from spinal_hw.config import ArrayConfig
from spinal_hw.errors import SimulatorError
from spinal_hw.generate import TOP, generate

from . import runner
from .harness import KNOBS, counter_layout, render_harness
from .results import RTLRun

__all__ = ["SIMULATORS", "run_verilog"]

SIMULATORS = ("icarus", "verilator")


def _signed(words: np.ndarray, bits: int) -> np.ndarray:
    return np.where(words >= 1 << (bits - 1), words - (1 << bits), words)


def _read_hex(path: Path) -> list[int]:
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        raise SimulatorError(f"{path}: the harness wrote no results") from None
    # $writememh may add "// 0x<address>" comment lines.
    return [int(line, 16) for line in (ln.strip() for ln in lines)
            if line and not line.startswith("//")]


def run_verilog(artifact: Artifact, xq: np.ndarray, simulator: str, *,
                array: ArrayConfig | None = None, idle: float = 0.0,
                backpressure: float = 0.0, seed: int = 1, reset_at: int | None = None,
                waves: str | Path | None = None, timeout_s: float = 600.0,
                work_dir: str | Path | None = None, optimize: bool = True) -> RTLRun:
    """Run ``xq [N, T, d_in]`` through the Verilog of ``artifact`` on ``simulator``.

    ``optimize=False`` compiles Verilator's C++ at ``-O0``: quicker to build, slower to run,
    the right trade for many small test designs.
    """
    if simulator not in SIMULATORS:
        raise SimulatorError(f"unknown simulator {simulator!r} (expected one of {SIMULATORS})")
    n, steps, _ = xq.shape
    work = Path(work_dir) if work_dir else Path(tempfile.mkdtemp(prefix="spinal-rtl-"))
    gen = work / "rtl"
    info = generate(artifact, gen, array)
    par = info["parameters"]
    capacity = max(16, 1 << (n - 1).bit_length())
    (gen / "spinal_tb.v").write_text(render_harness(info, capacity))
    # The harness clocks itself with a delay loop, which Verilator runs in --timing mode.
    extra = ("--timing",) if simulator == "verilator" else ()
    if simulator == "verilator" and not optimize:
        extra += ("-CFLAGS", "-O0")
    built = runner.build([gen / f"{TOP}.v", gen / "spinal_tb.v"], "spinal_tb",
                         simulator=simulator, timeout_s=timeout_s, build_args=extra,
                         waves=Path(waves).suffix.lstrip(".").lower() if waves else None)
    run_dir = work / f"run-{simulator}"
    run_dir.mkdir(parents=True, exist_ok=True)
    ib, mb = par["input_bits"], par["membrane_bits"]
    mask = (1 << ib) - 1
    (run_dir / "vectors.hex").write_text(
        "".join(f"{int(w) & mask:x}\n" for w in xq.reshape(-1)))
    knobs = {"vectors": n, "idle": round(256 * idle), "backpressure": round(256 * backpressure),
             "seed": seed}
    (run_dir / "knobs.hex").write_text("".join(f"{knobs[k]:x}\n" for k in KNOBS))
    # Generous: the harness's own cycle count is bounded by the work per vector.
    per_vector = 10 * (steps * (par["token_words"] + par["action_words"]) + 4 * sum(
        layer["tiles"] * (layer["n_in"] + par["rows"] + par["columns"] + 1200)
        for layer in info["layers"]))
    result = runner.simulate(
        built, "sim.cocotb_bench", test_dir=run_dir, waves=waves, timeout_s=timeout_s,
        test_params={"vectors": n, "reset_at": reset_at,
                     "timeout_cycles": per_vector * (n + 1) / max(1e-3, 1 - max(idle,
                                                                             backpressure))})
    result.check()
    actions = _signed(np.array(_read_hex(run_dir / "results.hex"), dtype=np.int64), mb)
    d_out = par["action_words"] // steps
    counters: dict[str, np.ndarray] = {}
    bundle = _read_hex(run_dir / "counters.hex")
    if len(bundle) != n or actions.size != n * steps * d_out:
        raise SimulatorError(f"{run_dir}: the harness returned {len(bundle)} inferences, "
                             f"expected {n}")
    offset = 0
    for name, width in counter_layout(info):
        fields = [(word >> offset) & ((1 << width) - 1) for word in bundle]
        offset += width
        if width == 32:
            counters[name] = np.array(fields, dtype=np.int64)
        else:
            lanes = width // 32
            counters[name] = np.array([[(f >> (32 * k)) & 0xFFFFFFFF for k in range(lanes)]
                                       for f in fields], dtype=np.int64)
    counters["spike_counts"] = counters["spike_counts"].reshape(n, -1, steps)
    return RTLRun(actions.reshape(n, steps, d_out), counters)
