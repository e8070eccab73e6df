"""One interface over every way to run the spinal network: float, emulation, golden, RTL.

An :class:`Accelerator` turns float latents ``[n, T, d_in]`` into an :class:`Inference`:
the actions, the spike counts and, where the backend has them, the accelerator's event
counters. The integer backends quantise the latents with the artifact's one host-side rule
(:meth:`~quantize.golden.GoldenModel.quantize_input`), as the real host would.

- ``float``: the artifact's float model (its spinal SNN before quantisation); no counters.
- ``emulation``: the torch integer emulation; no counters.
- ``golden``: the integer golden model; counters from the cycle model on its activity
  (:func:`~spinal_hw.cycle_model.expected_counters`, which equals the RTL's).
- ``amaranth``: the RTL in Amaranth's simulator, in this process.
- ``icarus``, ``verilator``: the generated Verilog in one simulator process kept alive
  across calls (:class:`sim.session.RTLSession`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quantize.artifact import Artifact
from quantize.backends import run_backend, run_float_model
from quantize.golden import GoldenModel
from spinal_hw.config import ArrayConfig
from spinal_hw.errors import InputError

__all__ = ["ACCELERATORS", "Accelerator", "Inference", "make_accelerator"]

ACCELERATORS = ("float", "emulation", "golden", "amaranth", "icarus", "verilator")


@dataclass
class Inference:
    """What one batch of inferences gave.

    Attributes
    ----------
    actions : ndarray
        Float ``[n, T, d_out]`` (dequantised for the integer backends).
    actions_int : ndarray
        Integer ``[n, T, d_out]`` in the integrator format (float: rounded to it).
    spike_counts : ndarray
        ``[n, spiking layers, T]``.
    counters : dict of str to ndarray
        ``cycles``, ``weight_reads``, ``accumulates``, ``skipped_inputs`` ``[n]`` where the
        backend counts them (golden and RTL); empty otherwise.
    input_clipped : int
        Latent elements the input quantiser clipped.
    """

    actions: np.ndarray
    actions_int: np.ndarray
    spike_counts: np.ndarray
    counters: dict[str, np.ndarray] = field(default_factory=dict)
    input_clipped: int = 0


_COUNTERS = ("cycles", "weight_reads", "accumulates", "skipped_inputs")


class Accelerator:
    """A spinal backend; see the module docstring. Use as a context manager or
    :meth:`close` it (RTL backends hold a simulator process)."""

    name = "base"

    def __init__(self, artifact: Artifact):
        self.artifact = artifact
        self.golden = GoldenModel(artifact)

    def infer(self, latents: np.ndarray) -> Inference:
        raise NotImplementedError

    def close(self) -> None:
        """Release the backend's resources (a simulator process)."""

    def __enter__(self) -> Accelerator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Numerical(Accelerator):
    def __init__(self, artifact: Artifact, name: str):
        super().__init__(artifact)
        self.name = name

    def infer(self, latents: np.ndarray) -> Inference:
        r = run_backend(self.name, self.artifact, latents)
        return Inference(r["actions"], r["actions_int"], r["spike_counts"],
                         input_clipped=int(r["input_clipped"]))


class _Float(Accelerator):
    """The artifact's float model, loaded once (the numerical backend reloads it per call)."""

    name = "float"

    def __init__(self, artifact: Artifact):
        super().__init__(artifact)
        self.model = artifact.load_float_model().double().eval()

    def infer(self, latents: np.ndarray) -> Inference:
        r = run_float_model(self.model, self.artifact, latents)
        return Inference(r["actions"], r["actions_int"], r["spike_counts"],
                         input_clipped=int(r["input_clipped"]))


class _Golden(Accelerator):
    name = "golden"

    def __init__(self, artifact: Artifact, array: ArrayConfig | None):
        super().__init__(artifact)
        from spinal_hw.params import HardwareParams

        self.hw = HardwareParams.from_artifact(artifact, array)

    def infer(self, latents: np.ndarray) -> Inference:
        from spinal_hw.cycle_model import expected_counters

        xq, clipped = self.golden.quantize_input(latents)
        res = self.golden(xq)
        counters = expected_counters(self.hw, res)
        return Inference(self.golden.dequantize_actions(res.actions_int), res.actions_int,
                         res.spike_counts, {k: counters[k] for k in _COUNTERS}, clipped)


class _RTL(Accelerator):
    def __init__(self, artifact: Artifact, name: str, array: ArrayConfig | None,
                 capacity: int, timeout_s: float, work_dir, optimize: bool):
        super().__init__(artifact)
        self.name, self.array = name, array
        self.session = None
        if name != "amaranth":
            from sim.session import RTLSession

            self.session = RTLSession(artifact, name, capacity=capacity, array=array,
                                      timeout_s=timeout_s, work_dir=work_dir,
                                      optimize=optimize)

    def infer(self, latents: np.ndarray) -> Inference:
        xq, clipped = self.golden.quantize_input(latents)
        if self.session is not None:
            runs = [self.session.run(xq[i:i + self.session.capacity])
                    for i in range(0, len(xq), self.session.capacity)]
        else:
            from sim.backends import run_rtl

            runs = [run_rtl("amaranth", self.artifact, xq, self.array)]
        acts = np.concatenate([r.actions_int for r in runs])
        return Inference(
            self.golden.dequantize_actions(acts), acts,
            np.concatenate([r.counters["spike_counts"] for r in runs]),
            {k: np.concatenate([r.counters[k] for r in runs]) for k in _COUNTERS}, clipped)

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None


def make_accelerator(name: str, artifact: Artifact, *, array: ArrayConfig | None = None,
                     capacity: int = 16, timeout_s: float = 600.0, work_dir=None,
                     optimize: bool = True) -> Accelerator:
    """The backend ``name`` (one of :data:`ACCELERATORS`) for ``artifact``.

    ``capacity``, ``timeout_s``, ``work_dir`` and ``optimize`` are those of
    :class:`sim.session.RTLSession` (icarus and verilator only).
    """
    if name == "float":
        return _Float(artifact)
    if name == "emulation":
        return _Numerical(artifact, name)
    if name == "golden":
        return _Golden(artifact, array)
    if name in ("amaranth", "icarus", "verilator"):
        return _RTL(artifact, name, array, capacity, timeout_s, work_dir, optimize)
    raise InputError(f"unknown backend {name!r} (expected one of {', '.join(ACCELERATORS)})")
