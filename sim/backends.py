"""RTL backends of ``spinal-hw run``: ``amaranth``, ``icarus``, ``verilator``.

They return the result dictionary of :mod:`quantize.backends` (``actions``, ``actions_int``,
``spike_counts``, saturation counters) plus the accelerator's own counters per inference:
``cycles``, ``weight_reads``, ``accumulates``, ``skipped_inputs``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from quantize.artifact import Artifact
from quantize.golden import GoldenModel
from spinal_hw.config import ArrayConfig

from .results import RTLRun
from .verilog_backend import run_verilog

if TYPE_CHECKING:
    # quantize.backends imports torch (4-5 s): a type is no reason for `verify` to pay it.
    from quantize.backends import Result

__all__ = ["RTL_BACKENDS", "rtl_result", "run_rtl"]


def check_latents(latents: np.ndarray, d_in: int, timesteps: int, what: str = "latents"
                  ) -> None:
    """:func:`quantize.quantizer.check_latents`, imported only for an array it refuses:
    that module imports torch (4-5 s), which `verify` on a well-formed batch never needs."""
    shape = np.shape(latents)
    if len(shape) == 3 and shape[0] > 0 and shape[1:] == (timesteps, d_in):
        return
    from quantize.quantizer import check_latents as check

    check(latents, d_in, timesteps, what)

RTL_BACKENDS = ("amaranth", "icarus", "verilator")


def run_rtl(name: str, artifact: Artifact, xq: np.ndarray, array: ArrayConfig | None = None,
            *, keep_build: bool = False, **knobs) -> RTLRun:
    """Run input words ``xq`` on RTL backend ``name``.

    ``xq`` must be ``[N, network.timesteps, d_in]`` of the artifact (an ``InputError``
    otherwise): the RTL reads exactly ``T`` words per input, so another ``T`` would
    simulate misaligned words. ``keep_build`` keeps Icarus' and Verilator's scratch
    directory (:func:`sim.verilog_backend.run_verilog`); Amaranth simulates in memory.
    """
    check_latents(xq, artifact.layers[0].n_in, artifact.config.network.timesteps,
                  "input words")
    if name == "amaranth":
        # Imported here: Amaranth costs `verify --sim verilator` half a second for nothing.
        from spinal_hw.params import HardwareParams

        from .amaranth_backend import run_amaranth

        return run_amaranth(HardwareParams.from_artifact(artifact, array), xq, **knobs)
    return run_verilog(artifact, xq, name, array=array, keep_build=keep_build, **knobs)


def rtl_result(name: str, artifact: Artifact, latents: np.ndarray,
               array: ArrayConfig | None = None, *, keep_build: bool = False) -> Result:
    """Float latents in, the common result dictionary out (see the module docstring);
    ``keep_build`` as for :func:`run_rtl`."""
    check_latents(latents, artifact.layers[0].n_in, artifact.config.network.timesteps)
    golden = GoldenModel(artifact)
    xq, clipped = golden.quantize_input(latents)
    run = run_rtl(name, artifact, xq, array, keep_build=keep_build)
    c = run.counters
    return {
        "actions": golden.dequantize_actions(run.actions_int),
        "actions_int": run.actions_int,
        "spike_counts": c["spike_counts"],
        "cycles": c["cycles"], "weight_reads": c["weight_reads"],
        "accumulates": c["accumulates"], "skipped_inputs": c["skipped_inputs"],
        "sat_current": c["sat_current"].sum(axis=0),
        "sat_membrane": c["sat_membrane"].sum(axis=0),
        "sat_output": np.array(int(c["sat_output"].sum())),
        "input_clipped": np.array(clipped),
    }
