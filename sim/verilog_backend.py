"""Run the generated Verilog on Icarus (cocotb harness) or Verilator (compiled harness).

The design comes from the generator's content-keyed cache
(:func:`spinal_hw.generate.generated`) and the runner caches the simulator build by
content, so a second call with the same design only simulates. Inputs go in as
``vectors.hex``, results come back as ``results.hex`` and ``counters.hex``: nothing
crosses the Python boundary per cycle. Verilator runs the harness under a C++ main
(:mod:`sim.compiled`: no cocotb, no VPI, no ``--timing``, ``-O3 --x-assign fast --x-initial
fast``) through :class:`sim.session.RTLSession`, one request for the batch; Icarus runs it
under cocotb (:mod:`sim.cocotb_bench`), the second opinion.

Those files, the harness and the simulator's log go to a scratch directory
(``$TMPDIR/spinal-rtl-*``) unless the caller gives ``work_dir``; it is removed once the run
succeeded, and kept (and named in the error) when it failed or with ``keep_build=True``.
The content-keyed caches (generated design, simulator build) are not scratch and stay.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quantize.artifact import Artifact
from spinal_hw.config import ArrayConfig
from spinal_hw.errors import SimulatorError
from spinal_hw.generate import TOP, generated

from . import compiled, runner
from .harness import KNOBS, counter_layout, render_harness
from .results import RTLRun

__all__ = ["SCRATCH_PREFIX", "SIMULATORS", "Prepared", "capacity_for", "keep_note", "prepare",
           "read_outputs", "release", "run_verilog", "timeout_cycles", "write_inputs"]

SCRATCH_PREFIX = "spinal-rtl-"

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


def timeout_cycles(info: dict[str, Any], steps: int, n: int, slack: float = 0.0) -> float:
    """A generous bound on the harness's cycles for ``n`` vectors (done never rising is a bug)."""
    par = info["parameters"]
    per_vector = 10 * (steps * (par["token_words"] + par["action_words"]) + 4 * sum(
        layer["tiles"] * (layer["n_in"] + par["rows"] + par["columns"] + 1200)
        for layer in info["layers"]))
    return per_vector * (n + 1) / max(1e-3, 1 - slack)


@dataclass(frozen=True)
class Prepared:
    """The generated design, its harness and the simulator build for one artifact.

    ``scratch`` says that ``work`` is a temporary directory :func:`prepare` made (no
    ``work_dir``), which the caller removes with :func:`release` when done.
    """

    info: dict[str, Any]
    built: runner.Build
    work: Path
    capacity: int
    scratch: bool = False


def keep_note(err: BaseException, work: Path) -> None:
    """Name the scratch directory kept for ``err`` at the end of its message."""
    if err.args and isinstance(err.args[0], str):
        err.args = (f"{err.args[0]} (scratch directory kept: {work})", *err.args[1:])


def release(prep: Prepared, keep_build: bool) -> None:
    """Remove ``prep``'s scratch directory unless ``keep_build`` (a caller's ``work_dir``
    is never removed)."""
    if prep.scratch and not keep_build:
        shutil.rmtree(prep.work, ignore_errors=True)


def prepare(artifact: Artifact, simulator: str, capacity: int, *,
            array: ArrayConfig | None = None, waves: str | None = None,
            timeout_s: float = 600.0, work_dir: str | Path | None = None,
            optimize: bool = True) -> Prepared:
    """Generate the Verilog and a harness for ``capacity`` vectors, and build (or reuse) it.

    Without ``work_dir`` the harness goes to a new scratch directory (``scratch=True``);
    when the build fails it is kept and the error names it.
    """
    if simulator not in SIMULATORS:
        raise SimulatorError(f"unknown simulator {simulator!r} (expected one of {SIMULATORS})")
    # Generation first: a design that cannot be built leaves no scratch directory behind.
    design, info = generated(artifact, array)
    scratch = not work_dir
    work = Path(tempfile.mkdtemp(prefix=SCRATCH_PREFIX)) if scratch else Path(work_dir)
    try:
        gen = work / "rtl"
        gen.mkdir(parents=True, exist_ok=True)
        image = design / "mem" / "weights_ext.hex"
        # Icarus clocks the harness itself (a delay loop); the compiled Verilator harness
        # drives clk from C++, which needs no --timing.
        exe = simulator == "verilator"
        (gen / "spinal_tb.v").write_text(render_harness(info, capacity, str(image.resolve()),
                                                        self_clocked=not exe))
        sources = [design / f"{TOP}.v", gen / "spinal_tb.v"]
        if exe:
            built = compiled.build(sources, "spinal_tb", waves=waves, optimize=optimize,
                                   timeout_s=timeout_s)
        else:
            built = runner.build(sources, "spinal_tb", simulator=simulator,
                                 timeout_s=timeout_s, waves=waves)
    except Exception as err:
        if scratch:
            keep_note(err, work)
        raise
    except BaseException:
        # Interrupted (Ctrl-C): nothing to diagnose, and no message to name the directory in.
        if scratch:
            shutil.rmtree(work, ignore_errors=True)
        raise
    return Prepared(info, built, work, capacity, scratch)


def capacity_for(n: int) -> int:
    """Harness capacity for ``n`` vectors: a power of two, so that nearby sizes share a build."""
    return max(16, 1 << (max(n, 1) - 1).bit_length())


def write_inputs(run_dir: Path, info: dict[str, Any], xq: np.ndarray, *, idle: float = 0.0,
                 backpressure: float = 0.0, seed: int = 1) -> None:
    """``vectors.hex`` and ``knobs.hex`` for the harness, in its working directory."""
    run_dir.mkdir(parents=True, exist_ok=True)
    mask = (1 << info["parameters"]["input_bits"]) - 1
    words = xq.reshape(-1) if xq.size else np.zeros(1, dtype=np.int64)
    # Masked in numpy and formatted from Python ints: a quarter million words per 1000
    # compact vectors, where a numpy scalar per word cost verify 0.2 s.
    masked = (words.astype(np.int64) & mask).tolist()
    knobs = {"vectors": xq.shape[0], "idle": round(256 * idle),
             "backpressure": round(256 * backpressure), "seed": seed}
    for name, text in (("vectors.hex", "\n".join(map("{:x}".format, masked)) + "\n"),
                       ("knobs.hex", "".join(f"{knobs[k]:x}\n" for k in KNOBS))):
        # A new file, not the last request's truncated: ext4 (auto_da_alloc) flushes a file
        # rewritten through truncation when it is closed, 2.2 ms per file here, against
        # 0.13 ms for an unlink and a fresh file; a session writes both on every request.
        # Replaced in place: the harness reads these files only when told to, after they
        # are written (and at time 0, before it connects: sim/cocotb_session.py,
        # sim/bench_model.h), so no reader sees the name missing or the file half written.
        (run_dir / name).unlink(missing_ok=True)
        (run_dir / name).write_text(text)


def read_outputs(run_dir: Path, info: dict[str, Any], n: int, steps: int) -> RTLRun:
    """The actions and counters the harness wrote for ``n`` vectors of ``steps`` steps."""
    par = info["parameters"]
    actions = _signed(np.array(_read_hex(run_dir / "results.hex"), dtype=np.int64),
                      par["membrane_bits"])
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


def run_verilog(artifact: Artifact, xq: np.ndarray, simulator: str, *,
                array: ArrayConfig | None = None, idle: float = 0.0,
                backpressure: float = 0.0, seed: int = 1, reset_at: int | None = None,
                waves: str | Path | None = None, timeout_s: float = 600.0,
                work_dir: str | Path | None = None, optimize: bool = True,
                keep_build: bool = False) -> RTLRun:
    """Run ``xq [N, T, d_in]`` through the Verilog of ``artifact`` on ``simulator``.

    One simulator run for the whole batch (on Verilator a one-request
    :class:`sim.session.RTLSession`, which also keeps one running across batches).
    ``optimize=False`` compiles Verilator's C++ at ``-O0``: quicker to build, slower to run,
    the right trade for many small test designs.

    Without ``work_dir`` the harness, inputs, results and log go to a scratch directory
    that is removed when the run succeeded; ``keep_build=True`` keeps it, and a failed run
    keeps it and names it at the end of the error message.
    """
    n, steps, _ = xq.shape
    if simulator == "verilator":
        from .session import RTLSession

        with RTLSession(artifact, simulator, capacity=capacity_for(n), array=array,
                        timeout_s=timeout_s, work_dir=work_dir, optimize=optimize,
                        keep_build=keep_build, waves=waves) as rtl:
            return rtl.run(xq, idle=idle, backpressure=backpressure, seed=seed,
                           reset_at=reset_at)
    prep = prepare(artifact, simulator, capacity_for(n), array=array,
                   waves=Path(waves).suffix.lstrip(".").lower() if waves else None,
                   timeout_s=timeout_s, work_dir=work_dir, optimize=optimize)
    run_dir = prep.work / f"run-{simulator}"
    try:
        write_inputs(run_dir, prep.info, xq, idle=idle, backpressure=backpressure, seed=seed)
        result = runner.simulate(
            prep.built, "sim.cocotb_bench", test_dir=run_dir, waves=waves,
            timeout_s=timeout_s,
            test_params={"vectors": n, "reset_at": reset_at,
                         "timeout_cycles": timeout_cycles(prep.info, steps, n,
                                                           max(idle, backpressure))})
        result.check()
        out = read_outputs(run_dir, prep.info, n, steps)
    except Exception as err:
        if prep.scratch:
            keep_note(err, prep.work)
        raise
    except BaseException:
        release(prep, keep_build)
        raise
    release(prep, keep_build)
    return out
