"""The one registry of ways to run the spinal network, and the one result they all return.

A backend turns float latents ``[N, T, d_in]`` into a :class:`Result`, so any two can be
compared bit for bit (``spinal-hw compare``, :func:`sim.verify.compare_results`). The integer
backends quantise the latents on the way in by the artifact's one host-side rule
(:meth:`GoldenModel.quantize_input`), as the real host would.

- ``float``: the artifact's float model (its spinal SNN before quantisation);
- ``emulation``: the torch integer emulation;
- ``golden``: the integer golden model; with a ``counter_model`` (the cycle model, which
  equals the RTL's counters) it also gives the accelerator's event counters;
- ``amaranth``, ``icarus``, ``verilator``: the RTL, registered by :mod:`sim.backends` when
  it is imported (this layer sits below the simulators and never imports them: the layers
  that run RTL, the host runtime, the commands and the benches, import ``sim.backends``).

The registry follows hls4ml's: a backend class registers itself with :func:`register_backend`
under its ``name``; :func:`get_backend` fetches it, :func:`backend_names` lists them in
registration order. A backend instance holds its resources (a float model, a simulator
process) until :meth:`Backend.close`; use it as a context manager.

The accelerator's counters are named once, in :data:`COUNTER_TABLE`, in the order of the
core's signature (``spinal_hw.core.SpinalAccelerator``; a test holds the two equal).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from spinal_hw.errors import InputError

from .artifact import Artifact
from .fixed import round_half_up, saturate
from .golden import Activity, GoldenModel, GoldenResult

if TYPE_CHECKING:
    from spinal_hw.config import ArrayConfig

__all__ = ["COUNTERS", "COUNTER_TABLE", "ENERGY_COUNTERS", "EVENT_COUNTERS",
           "SCALAR_COUNTERS", "Backend", "Counter", "Result", "backend_names", "check_latents",
           "get_backend", "golden_to_result", "register_backend", "run_backend",
           "run_float_model"]


@dataclass(frozen=True)
class Counter:
    """One event counter of the accelerator.

    Attributes
    ----------
    name : str
        The core's port, the harness's bundle field and the key of every counter dictionary.
    shape : str
        Per inference: ``""`` (one 32-bit word), ``"layers"`` or ``"spiking layers x T"``.
    event : bool
        A scalar event counter the host reads per inference (:attr:`Result.counters`).
    energy : bool
        Read by the energy model (:func:`spinal_hw.energy.energy_per_inference`).
    """

    name: str
    shape: str = ""
    event: bool = False
    energy: bool = False


#: The accelerator's counters in the order of its signature (LSB first in the harness's
#: bundle, :func:`sim.harness.counter_layout`).
COUNTER_TABLE: tuple[Counter, ...] = (
    Counter("cycles", event=True, energy=True),
    Counter("weight_reads", event=True, energy=True),
    Counter("accumulates", event=True, energy=True),
    Counter("skipped_inputs", event=True),
    Counter("spike_counts", "spiking layers x T", energy=True),
    Counter("sat_current", "layers"),
    Counter("sat_membrane", "layers"),
    Counter("sat_output"),
)
#: Every counter name, in signature order.
COUNTERS = tuple(c.name for c in COUNTER_TABLE)
#: The one-word counters (a simulator reads them as plain integers).
SCALAR_COUNTERS = tuple(c.name for c in COUNTER_TABLE if not c.shape)
#: The event counters of :attr:`Result.counters`.
EVENT_COUNTERS = tuple(c.name for c in COUNTER_TABLE if c.event)
#: The counters the energy model reads.
ENERGY_COUNTERS = tuple(c.name for c in COUNTER_TABLE if c.energy)


@dataclass
class Result:
    """What one batch of ``N`` inferences gave, on any backend.

    Attributes
    ----------
    actions : ndarray
        Float ``[N, T, d_out]`` (dequantised for the integer backends).
    actions_int : ndarray
        Integer ``[N, T, d_out]`` in the integrator format (float: its actions rounded to it).
    spike_counts : ndarray
        ``[N, spiking layers, T]``.
    counters : dict of str to ndarray
        :data:`EVENT_COUNTERS` ``[N]`` where the backend counts them (RTL, and golden with a
        counter model); empty otherwise.
    input_clipped : int
        Latent elements the input quantiser clipped.
    sat_current, sat_membrane : ndarray or None
        ``[layers]``: saturations of the synaptic current and of the membrane, over the batch.
    sat_output : int
        Saturations of the output (integrator) words.
    nonzero_inputs : ndarray or None
        ``[N, layers, T]``: non-zero inputs accumulated per step (numerical backends).
    active_inputs : ndarray or None
        ``[N, layers]``: inputs non-zero somewhere in the window (numerical backends).
    """

    actions: np.ndarray
    actions_int: np.ndarray
    spike_counts: np.ndarray
    counters: dict[str, np.ndarray] = field(default_factory=dict)
    input_clipped: int = 0
    sat_current: np.ndarray | None = None
    sat_membrane: np.ndarray | None = None
    sat_output: int = 0
    nonzero_inputs: np.ndarray | None = None
    active_inputs: np.ndarray | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of a run result file (``spinal-hw run -o X.npz``), absent ones left out."""
        out = {"actions": self.actions, "actions_int": self.actions_int,
               "spike_counts": self.spike_counts}
        for key in ("nonzero_inputs", "active_inputs"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        out.update(self.counters)
        for key in ("sat_current", "sat_membrane"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        out["sat_output"] = np.array(self.sat_output)
        out["input_clipped"] = np.array(self.input_clipped)
        return out


def check_latents(latents: np.ndarray, d_in: int, timesteps: int, what: str = "latents"
                  ) -> None:
    """:func:`quantize.quantizer.check_latents`, imported only for an array it refuses:
    that module imports torch (4-5 s), which `verify` on a well-formed batch never needs."""
    shape = np.shape(latents)
    if len(shape) == 3 and shape[0] > 0 and shape[1:] == (timesteps, d_in):
        return
    from .quantizer import check_latents as check

    check(latents, d_in, timesteps, what)


class Backend:
    """One way to run the spinal network for one artifact; see the module docstring.

    Parameters
    ----------
    artifact : Artifact
        The quantised network.
    array : ArrayConfig, optional
        The array parameters of the RTL (default: the artifact's); the numerical backends
        ignore it.
    counter_model : callable, optional
        ``Activity -> {counter: [N]}``, the accelerator's counters predicted from the
        golden model's :class:`~quantize.golden.Activity`; used by backends with
        :attr:`counted_by_model`.
    **options
        Backend-specific options (:class:`sim.backends.RTLBackend`'s session knobs); a
        backend without options refuses none, so one call can open any of them.
    """

    #: The name it registers under.
    name: ClassVar[str] = "base"
    #: Whether it simulates the generated hardware (RTL).
    rtl: ClassVar[bool] = False
    #: Whether it takes its event counters from a ``counter_model``.
    counted_by_model: ClassVar[bool] = False

    def __init__(self, artifact: Artifact, *, array: ArrayConfig | None = None,
                 counter_model: Callable[[Activity], dict[str, np.ndarray]] | None = None,
                 **options):
        self.artifact = artifact
        self.array = array
        self.counter_model = counter_model
        self.golden = GoldenModel(artifact)

    def infer(self, latents: np.ndarray) -> Result:
        """Float latents ``[N, network.timesteps, d_in]`` in, a :class:`Result` out.

        Raises
        ------
        InputError
            Latents of another shape: another ``T`` would run and return results of the
            wrong shape, or feed the RTL misaligned words.
        """
        check_latents(latents, self.artifact.layers[0].n_in,
                      self.artifact.config.network.timesteps)
        return self._infer(latents)

    def _infer(self, latents: np.ndarray) -> Result:
        raise NotImplementedError

    def close(self) -> None:
        """Release the backend's resources (a simulator process)."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_REGISTRY: dict[str, type[Backend]] = {}


def register_backend(cls: type[Backend]) -> type[Backend]:
    """Register ``cls`` under ``cls.name`` (a class decorator); a second class under a taken
    name is a bug, refused."""
    if _REGISTRY.get(cls.name, cls) is not cls:
        raise ValueError(f"backend {cls.name!r} is already registered by "
                         f"{_REGISTRY[cls.name].__module__}")
    _REGISTRY[cls.name] = cls
    return cls


def backend_names(*, rtl: bool | None = None) -> tuple[str, ...]:
    """The registered names in registration order; ``rtl`` keeps only the RTL backends
    (``True``) or only the numerical ones (``False``)."""
    return tuple(n for n, c in _REGISTRY.items() if rtl is None or c.rtl == rtl)


def get_backend(name: str) -> type[Backend]:
    """The backend class registered as ``name``.

    Raises
    ------
    InputError
        An unknown name, naming the registered ones.
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise InputError(f"unknown backend {name!r} (expected one of "
                         f"{', '.join(backend_names())})") from None


def run_backend(name: str, artifact: Artifact, latents: np.ndarray, **options) -> Result:
    """Open backend ``name`` for ``artifact``, run ``latents`` on it and close it.

    Raises
    ------
    InputError
        An unknown backend, or latents that are not ``[N, network.timesteps, d_in]``.
    """
    cls = get_backend(name)
    # Checked before the backend opens: refused latents should not cost a model load.
    check_latents(latents, artifact.layers[0].n_in, artifact.config.network.timesteps)
    with cls(artifact, **options) as backend:
        return backend.infer(latents)


def golden_to_result(golden: GoldenModel, res: GoldenResult, clipped: int,
                     counters: dict[str, np.ndarray] | None = None) -> Result:
    """The :class:`Result` of a golden-model run ``res`` (``clipped`` input elements)."""
    act = res.activity
    return Result(
        actions=golden.dequantize_actions(res.actions_int),
        actions_int=res.actions_int,
        spike_counts=act.spike_counts,
        counters=counters or {},
        input_clipped=int(clipped),
        sat_current=np.array([r.sat_z for r in res.layers]),
        sat_membrane=np.array([r.sat_mem for r in res.layers]),
        sat_output=int(res.sat_out),
        nonzero_inputs=act.nonzero_inputs,
        active_inputs=act.active_inputs,
    )


def _activity(artifact: Artifact, first_input: np.ndarray, spikes: list[np.ndarray]
              ) -> dict[str, np.ndarray]:
    """Spike counts and input activity of a network from its spike trains (network order)."""
    inputs, stream = [first_input], None
    for s in spikes:
        stream = s if stream is None or not artifact.config.network.residual else stream + s
        inputs.append(stream)
    nonzero = [y != 0 for y in inputs[:len(artifact.layers)]]
    return {
        "spike_counts": np.stack([s.sum(-1) for s in spikes], axis=1),
        "nonzero_inputs": np.stack([z.sum(-1) for z in nonzero], axis=1),
        "active_inputs": np.stack([z.any(1).sum(-1) for z in nonzero], axis=1),
    }


@register_backend
class FloatBackend(Backend):
    """The artifact's float model, loaded once when the backend opens."""

    name = "float"

    def __init__(self, artifact: Artifact, **options):
        super().__init__(artifact, **options)
        self.model = artifact.load_float_model().double().eval()

    def _infer(self, latents: np.ndarray) -> Result:
        return run_float_model(self.model, self.artifact, latents)


@register_backend
class EmulationBackend(Backend):
    """The torch integer emulation (:class:`quantize.emulate.EmulatedSpinalSNN`)."""

    name = "emulation"

    def _infer(self, latents: np.ndarray) -> Result:
        import torch

        from .emulate import EmulatedSpinalSNN

        artifact = self.artifact
        xq, clipped = self.golden.quantize_input(latents)
        emu = EmulatedSpinalSNN(artifact)
        x = torch.from_numpy(xq)
        if artifact.config.network.persistent_state:
            parts, state = [], None
            for n in range(len(x)):
                part = emu(x[n:n + 1], state)
                state = part["state"]
                parts.append(part)
        else:
            parts = [emu(x)]

        def cat(values):
            return torch.cat(values).numpy().astype(np.int64)

        acts = cat([p["actions_int"] for p in parts])
        spikes = [cat([p["spk"][k] for p in parts]) for k in range(len(parts[0]["spk"]))]
        layers = range(len(artifact.layers))
        return Result(
            actions=self.golden.dequantize_actions(acts), actions_int=acts,
            **_activity(artifact, xq, spikes), input_clipped=int(clipped),
            sat_current=np.array([sum(p["sat_z"][k] for p in parts) for k in layers]),
            sat_membrane=np.array([sum(p["sat_mem"][k] for p in parts) for k in layers]),
            sat_output=int(sum(p["sat_out"] for p in parts)))


@register_backend
class GoldenBackend(Backend):
    """The integer golden model; its event counters from the ``counter_model`` if given."""

    name = "golden"
    counted_by_model = True

    def _infer(self, latents: np.ndarray) -> Result:
        xq, clipped = self.golden.quantize_input(latents)
        res = self.golden.run_sequences(xq)
        counters = None
        if self.counter_model is not None:
            predicted = self.counter_model(res.activity)
            counters = {k: predicted[k] for k in EVENT_COUNTERS}
        return golden_to_result(self.golden, res, clipped, counters)


def run_float_model(model, artifact: Artifact, latents: np.ndarray) -> Result:
    """The ``float`` backend's result for an already loaded float64 ``model`` of
    ``artifact`` (a caller running many batches loads it once)."""
    import torch

    with torch.no_grad():
        x = torch.from_numpy(np.asarray(latents, dtype=np.float64))
        if artifact.config.network.persistent_state:
            traces = [model.trace(x[n:n + 1]) for n in range(len(x))]
        else:
            traces = [model.trace(x)]
    actions = torch.cat([t.actions for t in traces]).numpy()
    spikes = [torch.cat([t.spk[k] for t in traces]).numpy().astype(np.int64)
              for k in range(len(traces[0].spk))]
    scale = artifact.integrator.scale
    actions_int, sat_out = saturate(round_half_up(actions / scale),
                                    artifact.config.numerics.membrane_bits)
    zeros = np.zeros(len(artifact.layers), dtype=np.int64)
    return Result(actions=actions, actions_int=actions_int,
                  **_activity(artifact, np.asarray(latents), spikes),
                  sat_current=zeros, sat_membrane=zeros.copy(), sat_output=int(sat_out))
