"""The RTL backends: ``amaranth``, ``icarus``, ``verilator`` and ``verilator-axi``, registered
on import.

Importing this module registers them in the one backend registry
(:func:`quantize.backends.register_backend`); the layers that run RTL (the host runtime, the
commands, the benches) import it, since ``quantize`` sits below the simulators. Each returns
the common :class:`~quantize.backends.Result`: the actions, the spike counts, the
saturation counters over the batch and the accelerator's event counters per inference.
``verilator-axi`` (:mod:`sim.axi_backend`, which registers it; imported at the end of this
module) runs the AXI shell through the host driver instead of the bare core.

Two ways to drive a simulator: :func:`run_rtl` runs one batch of input words in one
simulator run (what ``run``, ``verify`` and ``size`` need), an :class:`RTLBackend` opened
with ``persistent=True`` keeps one Icarus or Verilator process alive across calls
(:class:`sim.session.RTLSession`, what a co-simulation streaming step after step needs).
"""

from __future__ import annotations

import numpy as np

from quantize.artifact import Artifact
from quantize.backends import EVENT_COUNTERS, Backend, Result, check_latents, register_backend
from spinal_hw.config import ArrayConfig

from .results import RTLRun

__all__ = ["RTLBackend", "rtl_result", "run_rtl"]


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
    if name == "verilator-axi":
        from .axi_backend import run_axi

        return run_axi(artifact, xq, array, keep_build=keep_build, **knobs)
    if name == "amaranth":
        # Imported here: Amaranth costs `verify --sim verilator` half a second for nothing.
        from spinal_hw.params import HardwareParams

        from .amaranth_backend import run_amaranth

        return run_amaranth(HardwareParams.from_artifact(artifact, array), xq, **knobs)
    # Imported here too: the command line lists these backends at every start, and the
    # generator (Amaranth) behind the Verilog flow would double its start-up time.
    from .verilog_backend import run_verilog

    return run_verilog(artifact, xq, name, array=array, keep_build=keep_build, **knobs)


class RTLBackend(Backend):
    """The generated hardware in a simulator (the subclasses name which).

    Parameters
    ----------
    artifact, array
        As for :class:`~quantize.backends.Backend`.
    persistent : bool
        Keep one simulator process across :meth:`infer` calls
        (:class:`sim.session.RTLSession`; Icarus and Verilator); otherwise one run each.
    capacity, timeout_s, work_dir, optimize
        Those of :class:`sim.session.RTLSession` (``persistent`` only).
    keep_build : bool
        Keep the scratch directory of a one-run simulation (:func:`run_rtl`).
    """

    rtl = True

    def __init__(self, artifact: Artifact, *, array: ArrayConfig | None = None,
                 persistent: bool = False, capacity: int = 16, timeout_s: float = 600.0,
                 work_dir=None, optimize: bool = True, keep_build: bool = False, **options):
        super().__init__(artifact, array=array, **options)
        self.keep_build = keep_build
        self.session = None
        if persistent and self.name != "amaranth":
            from .session import RTLSession

            self.session = RTLSession(artifact, self.name, capacity=capacity, array=array,
                                      timeout_s=timeout_s, work_dir=work_dir,
                                      optimize=optimize)

    def _infer(self, latents: np.ndarray) -> Result:
        xq, clipped = self.golden.quantize_input(latents)
        if self.session is not None:
            runs = [self.session.run(xq[i:i + self.session.capacity])
                    for i in range(0, len(xq), self.session.capacity)]
        else:
            runs = [run_rtl(self.name, self.artifact, xq, self.array,
                            keep_build=self.keep_build)]
        return _result(self.golden, runs, clipped)

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None


def _result(golden, runs: list[RTLRun], clipped: int) -> Result:
    """The common result of the simulator readouts ``runs`` (consecutive batches)."""
    def cat(key):
        return np.concatenate([r.counters[key] for r in runs])

    acts = np.concatenate([r.actions_int for r in runs])
    return Result(actions=golden.dequantize_actions(acts), actions_int=acts,
                  spike_counts=cat("spike_counts"),
                  counters={k: cat(k) for k in EVENT_COUNTERS}, input_clipped=int(clipped),
                  sat_current=cat("sat_current").sum(axis=0),
                  sat_membrane=cat("sat_membrane").sum(axis=0),
                  sat_output=int(cat("sat_output").sum()))


@register_backend
class AmaranthBackend(RTLBackend):
    """The RTL in Amaranth's simulator, in this process."""

    name = "amaranth"


@register_backend
class IcarusBackend(RTLBackend):
    """The generated Verilog on Icarus Verilog under cocotb."""

    name = "icarus"


@register_backend
class VerilatorBackend(RTLBackend):
    """The generated Verilog compiled by Verilator under a C++ main."""

    name = "verilator"


def rtl_result(name: str, artifact: Artifact, latents: np.ndarray,
               array: ArrayConfig | None = None, *, keep_build: bool = False) -> Result:
    """Float latents in, the common :class:`~quantize.backends.Result` out, one simulator
    run; ``keep_build`` as for :func:`run_rtl`."""
    from quantize.backends import run_backend

    return run_backend(name, artifact, latents, array=array, keep_build=keep_build)


# Last: sim.axi_backend builds on RTLBackend's result (``_result``) and registers itself.
from . import axi_backend  # noqa: E402, F401
