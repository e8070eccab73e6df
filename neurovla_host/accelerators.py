"""The host runtime's accelerators: any backend of the one registry, opened for a control loop.

Every way to run the spinal network (float, emulation, golden, amaranth, icarus, verilator,
verilator-axi) is a :class:`~quantize.backends.Backend` of :mod:`quantize.backends` (the RTL
ones registered by :mod:`sim.backends`, imported here); each turns float latents
``[n, T, d_in]`` into a :class:`~quantize.backends.Result`. What the runtime adds when it opens one:

- ``golden`` counts the accelerator's events with the cycle model on its activity
  (:func:`~spinal_hw.cycle_model.expected_counters`, which equals the RTL's);
- ``icarus`` and ``verilator`` keep one simulator process alive across calls
  (:class:`sim.session.RTLSession`); ``verilator-axi`` always does (the AXI shell's compiled
  bench, driven by the host driver, :mod:`sim.axi_backend`).
"""

from __future__ import annotations

import sim.backends  # noqa: F401  (registers the RTL backends)
from quantize.artifact import Artifact
from quantize.backends import Backend, backend_names, get_backend
from spinal_hw.config import ArrayConfig

__all__ = ["ACCELERATORS", "make_accelerator"]

#: Every registered backend, numerical ones first.
ACCELERATORS = backend_names()


def make_accelerator(name: str, artifact: Artifact, *, array: ArrayConfig | None = None,
                     capacity: int = 16, timeout_s: float = 600.0, work_dir=None,
                     optimize: bool = True) -> Backend:
    """The backend ``name`` (one of :data:`ACCELERATORS`) for ``artifact``.

    ``capacity``, ``timeout_s``, ``work_dir`` and ``optimize`` are those of
    :class:`sim.session.RTLSession` (icarus and verilator; ``timeout_s``, ``work_dir`` and
    ``optimize`` also those of :class:`sim.axi_backend.AxiSession`).

    Raises
    ------
    InputError
        An unknown name, naming the registered ones.
    """
    cls = get_backend(name)
    if cls.rtl:
        return cls(artifact, array=array, persistent=True, capacity=capacity,
                   timeout_s=timeout_s, work_dir=work_dir, optimize=optimize)
    counter_model = None
    if cls.counted_by_model:
        from spinal_hw.cycle_model import expected_counters
        from spinal_hw.params import HardwareParams

        hw = HardwareParams.from_artifact(artifact, array)

        def counter_model(activity):
            return expected_counters(hw, activity)

    return cls(artifact, array=array, counter_model=counter_model)
