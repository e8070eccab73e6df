"""Verification as library functions: the golden model against the RTL, and run results
against each other.

The procedure of ``spinal-hw verify`` (synthetic latents, quantised by the host rule, through
the golden model and one RTL simulator; every action, every spike count and every event
counter compared, the counters against the cycle model's prediction), the cycle check of
``spinal-hw size`` and the element-wise comparison of ``spinal-hw compare`` live here, so
the commands, the benches and the tests run the same code.
"""

from __future__ import annotations

import contextlib
import os
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from quantize.artifact import NPY_MAGIC, Artifact, check_outside, npy_holds_objects
from quantize.golden import GoldenModel, GoldenResult
from spinal_hw.config import ArrayConfig, not_seekable
from spinal_hw.errors import InputError, OutputError, SpinalError, one_line
from spinal_hw.params import HardwareParams

from .backends import run_rtl
from .results import RTLRun

__all__ = ["COMPARED", "GoldenRTL", "check_rtl", "compare_results", "confirm_cycles",
           "golden_vs_rtl", "is_waveform", "load_result", "synthetic_words", "verify"]


def synthetic_words(artifact: Artifact, vectors: int, seed: int) -> np.ndarray:
    """Input words ``[vectors, T, d_in]``: synthetic latents (``seed``) quantised by the
    artifact's host rule, the vectors ``verify --vectors N --seed S`` simulates."""
    from quantize.latents import synthetic_latents

    xq, _ = GoldenModel(artifact).quantize_input(synthetic_latents(
        vectors, artifact.config.network.timesteps, artifact.layers[0].n_in, seed))
    return xq


@dataclass
class GoldenRTL:
    """One batch of input words through the golden model and an RTL simulator.

    Attributes
    ----------
    hw : HardwareParams
        The simulated design.
    golden : GoldenResult
        The golden model's result.
    rtl : RTLRun
        The simulator's readout.
    expected : dict of str to ndarray
        The counters the cycle model predicts from the golden activity
        (:func:`spinal_hw.cycle_model.expected_counters`).
    rtl_s : float
        Wall seconds of the RTL run (its build included unless cached), when known.
    """

    hw: HardwareParams
    golden: GoldenResult
    rtl: RTLRun
    expected: dict[str, np.ndarray]
    rtl_s: float = 0.0

    def agreement(self) -> dict[str, Any]:
        """Mismatch counts and verdicts (plain data): ``bit_exact`` (every action and spike
        count), ``counters_exact`` (every counter the cycle model predicts) and
        ``cycle_model_exact`` (the cycles alone)."""
        actions = int(np.count_nonzero(self.rtl.actions_int != self.golden.actions_int))
        spikes = int(np.count_nonzero(self.rtl.counters["spike_counts"]
                                      != self.golden.spike_counts))
        return {
            "bit_exact": actions == 0 and spikes == 0,
            "mismatches": actions + spikes,
            "action_mismatches": actions, "spike_count_mismatches": spikes,
            "counters_exact": all(np.array_equal(self.rtl.counters[k], v)
                                  for k, v in self.expected.items()),
            "cycle_model_exact": bool(np.array_equal(self.rtl.counters["cycles"],
                                                     self.expected["cycles"])),
        }


def golden_vs_rtl(artifact: Artifact, sim: str, xq: np.ndarray,
                  array: ArrayConfig | None = None, **run_options) -> GoldenRTL:
    """Run input words ``xq`` through the golden model and RTL backend ``sim``
    (``run_options`` as for :func:`sim.backends.run_rtl`: ``waves``, ``keep_build``,
    ``work_dir``, ...)."""
    start = time.perf_counter()
    run = run_rtl(sim, artifact, xq, array, **run_options)
    return check_rtl(artifact, xq, run, array, rtl_s=time.perf_counter() - start)


def check_rtl(artifact: Artifact, xq: np.ndarray, run: RTLRun,
              array: ArrayConfig | None = None, *, rtl_s: float = 0.0) -> GoldenRTL:
    """An RTL readout ``run`` of input words ``xq`` (simulated by the caller, in a session of
    its own, say) beside the golden model's result and the cycle model's counters."""
    from spinal_hw.cycle_model import expected_counters

    hw = HardwareParams.from_artifact(artifact, array)
    ref = GoldenModel(artifact)(xq)
    return GoldenRTL(hw, ref, run, expected_counters(hw, ref.activity), rtl_s)


def is_waveform(path: str | Path) -> bool:
    """Whether the file ``path`` is a waveform, what ``--waves`` may replace: an FST (its
    first block is the header, block type 0), a VCD (text opening with a ``$`` keyword), or
    empty (nothing to lose)."""
    with open(path, "rb") as f:
        head = f.read(64)
    if not head:
        return True
    if Path(path).suffix.lower() == ".fst":
        return head[:1] == b"\x00"
    return head.lstrip().startswith(b"$")


def _check_waves(waves: str, sim: str) -> None:
    """Refuse, before the simulation, a ``--waves`` path whose existing file (or, on
    ``verilator-axi``, GTKWave save file beside it) is something else: the simulators
    write straight to the path they are given."""
    from spinal_hw.fsutil import resolve_output

    from .gtkw import save_file_path

    # The format is the suffix's; otherwise the runner refuses it only once the design is
    # built and simulated (an internal error), and Amaranth writes VCD whatever the name.
    formats = (".vcd",) if sim == "amaranth" else (".vcd", ".fst")
    if Path(waves).suffix.lower() not in formats:
        raise OutputError(f"--waves: {waves} must end in {' or '.join(formats)} (the "
                          f"waveform formats {sim} writes)")
    targets = [(Path(waves), is_waveform, "a waveform (VCD or FST)")]
    if sim == "verilator-axi":
        targets.append((save_file_path(waves),
                        lambda p: Path(p).read_bytes()[:3] in (b"", b"[*]"),
                        "a GTKWave save file"))
    for path, owned, what in targets:
        # A link loop, or a dangling link into a missing folder (which the simulators
        # would create), is refused as for any output.
        real = resolve_output(path)
        if real.is_dir():
            raise OutputError(f"--waves: {path} is a directory (give a file path)")
        if not real.exists():
            continue
        try:
            ours = real.is_file() and owned(real)
        except OSError:
            ours = False
        if not ours:
            raise OutputError(f"--waves: {path} exists and is not {what}; refusing to "
                              f"replace it (remove it or give another path)")


@contextlib.contextmanager
def _hidden_waveform(waves: str | None, sim: str):
    """The path the simulator is to write waveform ``waves`` to: its hidden sibling
    (:func:`spinal_hw.fsutil.tmp_sibling`, so a killed run's is removed by the next; the
    suffix keeps the format), renamed onto ``waves`` once the
    simulation returned. The simulators open their path when they start, so a failed or
    interrupted run would otherwise leave a partial waveform over the earlier one; its
    sibling is removed instead. ``None`` without ``waves``."""
    if not waves:
        yield None
        return
    from spinal_hw.fsutil import remove_stale, resolve_output, tmp_sibling

    real = resolve_output(waves)
    remove_stale(real)
    tmp = tmp_sibling(real)
    try:
        yield tmp
        if not tmp.is_file():
            raise RuntimeError(f"the {sim} simulation wrote no waveform to {tmp}")
        _check_waves(waves, sim)  # something may have appeared there meanwhile
        os.replace(tmp, real)
    finally:
        tmp.unlink(missing_ok=True)


def verify(artifact: Artifact, sim: str, *, vectors: int = 100, seed: int = 0,
           array: ArrayConfig | None = None, waves: str | None = None, vector: int = 0,
           family: str = "xilinx7", synthesize: bool = False, keep_build: bool = False
           ) -> dict[str, Any]:
    """The RTL of ``artifact`` against the golden model and the cycle model on ``vectors``
    synthetic vectors (``seed``): the summary of ``spinal-hw verify`` (plain data).

    With ``waves`` only vector ``vector`` runs, recording a waveform (the view a designer
    opens in GTKWave or Surfer); on ``verilator-axi`` also a GTKWave save file beside it
    (``gtkw`` in the summary: the streams, the register bus, the sequencer state). The
    summary also holds the cycles, the utilisation and roofline, the energy per inference
    of the RTL's own counters (``family`` and every summary family) and the design's LUT,
    FF, BRAM and DSP (the analytic model, or Yosys with ``synthesize``).

    Raises
    ------
    SpinalError
        ``vector`` outside the vectors, with ``waves``.
    OutputError
        ``waves`` (or its save file) is a directory or an existing file that is not a
        waveform (save file): refused before anything runs.
    """
    from spinal_hw.cycle_model import performance
    from spinal_hw.energy import energy_per_family, energy_per_inference
    from spinal_hw.resources import SUMMARY_FAMILIES, design_resources

    array = array if array is not None else artifact.config.array
    xq = synthetic_words(artifact, vectors, seed)
    if waves:
        if not 0 <= vector < vectors:
            raise SpinalError(f"--vector must be in [0, {vectors - 1}], not {vector}")
        _check_waves(waves, sim)
        check_outside(waves, artifact.path)
        xq = xq[vector:vector + 1]
    with _hidden_waveform(waves, sim) as written:
        check = golden_vs_rtl(artifact, sim, xq, array, waves=written and str(written),
                              keep_build=keep_build)
    hw, ref, counters = check.hw, check.golden, check.rtl.counters
    cycles = counters["cycles"]
    act = ref.activity
    perf = performance(hw, act.active_inputs, act.nonzero_inputs)
    agree = check.agreement()
    out: dict[str, Any] = {
        "sim": sim, "vectors": len(xq),
        **{k: agree[k] for k in ("bit_exact", "mismatches", "action_mismatches",
                                 "spike_count_mismatches", "counters_exact",
                                 "cycle_model_exact")},
        "cycles_min": int(cycles.min()), "cycles_mean": float(cycles.mean()),
        "cycles_max": int(cycles.max()),
        "latency_ms_at_clock": float(cycles.mean() / (array.clock_mhz * 1e3)),
        "clock_mhz": array.clock_mhz,
        "pes": perf["pes"], "utilisation": perf["utilisation"],
        "utilisation_spiking_layers": perf["utilisation_spiking_layers"],
        "cycles_over_roofline": perf["cycles_over_roofline"],
        "waves": waves,
    }
    if waves and sim == "verilator-axi":
        # The shell's session wrote a GTKWave save file beside the waveform (sim.gtkw).
        from .gtkw import save_file_path

        out["gtkw"] = str(save_file_path(waves))
    # Energy of the RTL's own event counters (equal to the golden model's, checked above).
    out["energy"] = energy_per_inference(hw, counters, family)
    out["energy_uj"] = out["energy"]["energy_uj"]
    out["energy_per_family"] = energy_per_family(hw, counters, SUMMARY_FAMILIES)
    out.update(design_resources(hw, synthesize=synthesize))
    return out


def confirm_cycles(artifact: Artifact, sim: str, array: ArrayConfig, vectors: int, seed: int,
                   *, keep_build: bool = False) -> dict[str, Any]:
    """The RTL's cycles against the cycle model's on ``vectors`` synthetic vectors: the
    ``rtl_check`` of ``spinal-hw size`` (plain data)."""
    check = golden_vs_rtl(artifact, sim, synthetic_words(artifact, vectors, seed), array,
                          keep_build=keep_build)
    rtl, model = check.rtl.counters["cycles"], check.expected["cycles"]
    return {"sim": sim, "vectors": len(rtl), "rtl_cycles": rtl.tolist(),
            "model_cycles": model.tolist(), "cycles_equal": bool(np.array_equal(rtl, model))}


#: Arrays ``compare`` checks for equality, in order.
COMPARED = ("actions_int", "spike_counts")


def load_result(path: str) -> dict[str, np.ndarray]:
    """A run result (``spinal-hw run -o X.npz``), its arrays' types and shapes checked.

    Raises
    ------
    InputError
        A missing, unreadable or foreign file, a FIFO, device or socket, naming it and the
        array at fault.
    """
    refusal = not_seekable(path, "a run result")
    if refusal:
        raise InputError(refusal)
    try:
        # One open file for the checks and the load: a file replaced between two opens would
        # be checked as one file and loaded as another.
        f = open(path, "rb")
    except FileNotFoundError:
        raise InputError(f"{path}: no such result file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: a directory, not an .npz result file") from None
    except OSError as err:
        raise InputError(f"{path}: not a readable .npz result ({one_line(err)})") from None
    with f:
        return _load_result(f, path)


def _load_result(f: IO[bytes], path: str) -> dict[str, np.ndarray]:
    """:func:`load_result` of the open file ``f``."""
    try:
        magic = f.read(len(NPY_MAGIC))
        # np.load takes any other file for a pickle, and its refusal then suggests
        # unpickling it (allow_pickle=), which no result of spinal-hw run needs.
        if magic and not magic.startswith(b"PK") and magic != NPY_MAGIC:
            raise InputError(f"{path}: not an .npz run result of `spinal-hw run` (no .npz "
                             "header)")
        # Named from the header, unread: np.load of an object .npy would refuse it first,
        # pointing at allow_pickle=.
        if magic == NPY_MAGIC:
            raise InputError(f"{path}: a plain array, not an .npz run result of "
                             "`spinal-hw run`")
        f.seek(0)
        data = np.load(f, allow_pickle=False)
        with data:
            arrays = {}
            # Only the .npy members are arrays (np.load gives any other's bytes).
            for member in data.zip.namelist():
                if not member.endswith(".npy"):
                    continue
                key = member[:-len(".npy")]
                with data.zip.open(member) as m:
                    if npy_holds_objects(m):
                        raise InputError(f"{path}: array '{key}' holds Python objects (never "
                                         "unpickled), not a run result's numbers")
                arrays[key] = data[key]
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise InputError(f"{path}: not a readable .npz result ({one_line(err)})") from None
    for key in (*COMPARED, "actions"):
        if key not in arrays:
            raise InputError(f"{path}: missing array '{key}' (not a spinal-hw run result)")
    for key in COMPARED:
        if not np.issubdtype(arrays[key].dtype, np.integer):
            raise InputError(f"{path}: array '{key}' must hold integers, not "
                             f"{arrays[key].dtype}")
    if not np.issubdtype(arrays["actions"].dtype, np.floating):
        raise InputError(f"{path}: array 'actions' must be floating point, not "
                         f"{arrays['actions'].dtype}")
    if arrays["actions_int"].size == 0:
        raise InputError(f"{path}: array 'actions_int' is empty (no inference to compare)")
    if not np.isfinite(arrays["actions"]).all():
        raise InputError(f"{path}: array 'actions' holds NaN or Inf values")
    return arrays


def compare_results(a: dict[str, np.ndarray], b: dict[str, np.ndarray], name_a: str,
                    name_b: str) -> dict[str, Any]:
    """Element-wise comparison of two run results (``actions_int`` and ``spike_counts``).

    Raises
    ------
    InputError
        Arrays of different shapes, naming ``name_b`` and the array.
    """
    out: dict[str, Any] = {"a": name_a, "b": name_b}
    mismatches = 0
    for key in (*COMPARED, "actions"):
        if a[key].shape != b[key].shape:
            raise InputError(f"{name_b}: array '{key}' has shape {list(b[key].shape)}, but "
                             f"{name_a} has {list(a[key].shape)}")
    for key in COMPARED:
        diff = int(np.count_nonzero(a[key] != b[key]))
        out[f"{key}_mismatches"] = diff
        mismatches += diff
    first = np.argwhere(a["actions_int"] != b["actions_int"])
    err = a["actions"].astype(np.float64) - b["actions"].astype(np.float64)
    out.update({
        "bit_exact": mismatches == 0,
        "mismatches": mismatches,
        "elements": int(sum(a[k].size for k in COMPARED)),
        "first_mismatch": first[0].tolist() if len(first) else None,
        "actions_rmse": float(np.sqrt(np.mean(err ** 2))),
        "actions_max_abs": float(np.abs(err).max()),
    })
    return out
