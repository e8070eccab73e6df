"""Accelerator backends at the numerical level: ``float``, ``emulation`` and ``golden``.

Every backend turns float latents ``[N, T, d_in]`` into the same result dictionary, so any
two can be compared with ``spinal-hw compare``. Latents are quantised on the way in by the
one host-side rule of the artifact (:meth:`GoldenModel.quantize_input`); the RTL backends
of ``sim/`` produce the same dictionary.

Result keys (all numpy arrays):

``actions``         float ``[N, T, d_out]`` (dequantised for integer backends)
``actions_int``     int ``[N, T, d_out]`` in the integrator format (float backend: its float
                    actions quantised to that format)
``spike_counts``    int ``[N, spiking layers, T]``
``nonzero_inputs``  int ``[N, layers, T]``: non-zero inputs accumulated per step
``active_inputs``   int ``[N, layers]``: inputs non-zero somewhere in the window
``sat_current``, ``sat_membrane``  int ``[layers]``; ``sat_output``, ``input_clipped`` int
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from spinal_hw.errors import InputError

from .artifact import Artifact
from .emulate import EmulatedSpinalSNN
from .fixed import round_half_up, saturate
from .golden import GoldenModel, GoldenResult
from .quantizer import check_latents

__all__ = ["BACKENDS", "golden_to_result", "run_backend", "run_float_model"]

Result = dict[str, np.ndarray]


def golden_to_result(golden: GoldenModel, res: GoldenResult, clipped: int) -> Result:
    return {
        "actions": golden.dequantize_actions(res.actions_int),
        "actions_int": res.actions_int,
        "spike_counts": res.spike_counts,
        "nonzero_inputs": np.stack([r.nonzero_inputs for r in res.layers], axis=1),
        "active_inputs": np.stack([r.active_inputs for r in res.layers], axis=1),
        "sat_current": np.array([r.sat_z for r in res.layers]),
        "sat_membrane": np.array([r.sat_mem for r in res.layers]),
        "sat_output": np.array(res.sat_out),
        "input_clipped": np.array(clipped),
    }


def _activity(artifact: Artifact, first_input: np.ndarray, spikes: list[np.ndarray]) -> Result:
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


def _golden(artifact: Artifact, latents: np.ndarray) -> Result:
    golden = GoldenModel(artifact)
    xq, clipped = golden.quantize_input(latents)
    return golden_to_result(golden, golden.run_sequences(xq), clipped)


def _emulation(artifact: Artifact, latents: np.ndarray) -> Result:
    golden = GoldenModel(artifact)
    xq, clipped = golden.quantize_input(latents)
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
    return {
        "actions": golden.dequantize_actions(acts),
        "actions_int": acts,
        **_activity(artifact, xq, spikes),
        "sat_current": np.array([sum(p["sat_z"][k] for p in parts)
                                 for k in range(len(artifact.layers))]),
        "sat_membrane": np.array([sum(p["sat_mem"][k] for p in parts)
                                  for k in range(len(artifact.layers))]),
        "sat_output": np.array(sum(p["sat_out"] for p in parts)),
        "input_clipped": np.array(clipped),
    }


def _float(artifact: Artifact, latents: np.ndarray) -> Result:
    return run_float_model(artifact.load_float_model().double(), artifact, latents)


@torch.no_grad()
def run_float_model(model, artifact: Artifact, latents: np.ndarray) -> Result:
    """The ``float`` backend's result for an already loaded float64 ``model`` of
    ``artifact`` (a caller running many batches loads it once)."""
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
    return {
        "actions": actions,
        "actions_int": actions_int,
        **_activity(artifact, np.asarray(latents), spikes),
        "sat_current": zeros, "sat_membrane": zeros.copy(),
        "sat_output": np.array(sat_out), "input_clipped": np.array(0),
    }


BACKENDS: dict[str, Callable[[Artifact, np.ndarray], Result]] = {
    "float": _float,
    "emulation": _emulation,
    "golden": _golden,
}


def run_backend(name: str, artifact: Artifact, latents: np.ndarray) -> Result:
    """Run ``latents`` on backend ``name``.

    Raises
    ------
    InputError
        An unknown backend, or ``latents`` that are not ``[N, network.timesteps, d_in]``
        of the artifact: another ``T`` would run and return results of the wrong shape.
    """
    try:
        backend = BACKENDS[name]
    except KeyError:
        raise InputError(f"unknown backend {name!r} (expected one of {sorted(BACKENDS)})") from None
    check_latents(latents, artifact.layers[0].n_in, artifact.config.network.timesteps)
    return backend(artifact, latents)
