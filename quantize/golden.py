"""Integer golden model: ``docs/numerics.md`` made executable (numpy, integer arithmetic only).

It mirrors the RTL stage by stage (accumulate ``A``, LayerNorm numerator ``D``, gain ``G``,
product shift, bias, leak, reset, saturate, fire) and uses snnTorch's names (``mem``,
``spk``, ``beta``, ``threshold``, ``reset_mechanism``), so its per-layer outputs compare
one to one with the torch model, the emulation and the RTL. It is vectorised over the batch
and the neurons; only the time steps of one layer run in a Python loop, because step ``t``
needs step ``t - 1``'s membrane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from spinal_hw.errors import InputError

from .artifact import Artifact, LayerQ
from .fixed import gain, out_of_range, round_half_up, rshift_round, saturate, signed_range

__all__ = ["Activity", "GoldenModel", "GoldenResult", "LayerResult", "normalise_latents"]


@dataclass
class LayerResult:
    """One layer's integer trace for a batch ``[B, T, n_out]``.

    ``spike_counts[b, t]`` counts spikes, ``nonzero_inputs[b, t]`` the non-zero inputs the
    array accumulated at step ``t``, ``active_inputs[b]`` the inputs non-zero anywhere in
    the window (what the spike-detection unit lets through). ``sat_z`` and ``sat_mem``
    count saturations of the synaptic current and of the membrane.
    """

    name: str
    mem: np.ndarray
    spk: np.ndarray | None
    spike_counts: np.ndarray | None
    nonzero_inputs: np.ndarray
    active_inputs: np.ndarray
    sat_z: int
    sat_mem: int


@dataclass(frozen=True)
class Activity:
    """How active the network is per inference: what the accelerator's cycles and event
    counters follow (:func:`spinal_hw.cycle_model.expected_counters`), and through them its
    energy (:mod:`spinal_hw.energy`) and the array sizing (:mod:`spinal_hw.size`).

    From the golden model (:attr:`GoldenResult.activity`, :meth:`from_latents`), the worst
    case (:meth:`worst`) or an independent spike rate (:meth:`at_rate`).

    Attributes
    ----------
    active_inputs : ndarray
        ``[N, layers]``: inputs non-zero somewhere in the window (what the spike-detection
        unit lets through).
    nonzero_inputs : ndarray
        ``[N, layers, T]``: non-zero inputs the array accumulates at each step.
    spike_counts : ndarray
        ``[N, spiking layers, T]``: spikes per step.
    """

    active_inputs: np.ndarray
    nonzero_inputs: np.ndarray
    spike_counts: np.ndarray

    def __len__(self) -> int:
        return len(self.active_inputs)

    @classmethod
    def from_latents(cls, artifact: Artifact, latents: np.ndarray) -> Activity:
        """The golden model's activity on float ``latents [N, T, d_in]``."""
        golden = GoldenModel(artifact)
        xq, _ = golden.quantize_input(latents)
        return golden(xq).activity

    @classmethod
    def worst(cls, artifact: Artifact) -> Activity:
        """Every input active and non-zero at every step, every neuron spiking (one
        inference)."""
        return cls.at_rate(artifact, 1.0)

    @classmethod
    def at_rate(cls, artifact: Artifact, spike_rate: float) -> Activity:
        """One inference whose neurons spike independently with probability ``spike_rate``
        per step: a layer fed by spikes has ``ceil(n_in x rate)`` non-zero inputs per step
        and ``ceil(n_in x (1 - (1 - rate)^T))`` active in the window; the input layer is
        dense.

        Raises
        ------
        InputError
            A rate outside ``(0, 1]``.
        """
        if spike_rate is None or not 0 < spike_rate <= 1:
            raise InputError(f"--spike-rate must be in (0, 1], not {spike_rate!r}")
        p = float(spike_rate)
        T = artifact.config.network.timesteps
        active, nonzero = [], []
        for k, q in enumerate(artifact.layers):
            if k == 0:
                active.append(q.n_in)
                nonzero.append(q.n_in)
            else:
                active.append(math.ceil(q.n_in * (1 - (1 - p) ** T)))
                nonzero.append(math.ceil(q.n_in * p))
        spikes = [[math.ceil(q.n_out * p)] * T for q in artifact.layers if q.kind == "lif"]
        return cls(active_inputs=np.array([active]),
                   nonzero_inputs=np.repeat(np.array(nonzero)[None, :, None], T, axis=2),
                   spike_counts=np.array([spikes]).reshape(1, len(spikes), T))


@dataclass
class GoldenResult:
    """Outputs of :meth:`GoldenModel.__call__`.

    ``actions_int`` is ``[B, T, d_out]`` in each action's integrator format; ``state`` is
    the last membrane of every layer (for ``persistent_state``).
    """

    actions_int: np.ndarray
    layers: list[LayerResult]
    sat_out: int
    state: list[np.ndarray]

    @property
    def spike_counts(self) -> np.ndarray:
        """``[B, spiking layers, T]``, spiking layers in network order."""
        return np.stack([r.spike_counts for r in self.layers if r.spk is not None], axis=1)

    @property
    def activity(self) -> Activity:
        """The :class:`Activity` of these inferences."""
        return Activity(active_inputs=np.stack([r.active_inputs for r in self.layers], axis=1),
                        nonzero_inputs=np.stack([r.nonzero_inputs for r in self.layers], axis=1),
                        spike_counts=self.spike_counts)


def normalise_latents(x: np.ndarray, layer_norm: bool, eps: float) -> np.ndarray:
    """The host-side half of the input LayerNorm: ``(x - mean) / sqrt(var + eps)``.

    Its affine part (gamma, beta) is folded into ``fc1`` by the quantiser.
    """
    x = np.asarray(x, dtype=np.float64)
    if not layer_norm:
        return x
    mean = x.mean(axis=-1, keepdims=True)
    var = x.var(axis=-1, keepdims=True)
    return (x - mean) / np.sqrt(var + eps)


class GoldenModel:
    """The bit-exact reference of the accelerator for one :class:`Artifact`.

    Parameters
    ----------
    artifact : Artifact
        Integer parameters and the config they were quantised with.

    Examples
    --------
    >>> golden = GoldenModel(artifact)               # doctest: +SKIP
    >>> xq, clipped = golden.quantize_input(latents)  # doctest: +SKIP
    >>> result = golden(xq)                           # doctest: +SKIP
    """

    def __init__(self, artifact: Artifact):
        self.artifact = artifact
        self.num = artifact.config.numerics
        self.net = artifact.config.network

    # -- host side ------------------------------------------------------------------------
    def quantize_input(self, latents: np.ndarray) -> tuple[np.ndarray, int]:
        """Float latents ``[B, T, d_in]`` to input words; returns ``(xq, clipped count)``."""
        return saturate(self._input_words(latents), self.num.input_bits)

    def input_clipped(self, latents: np.ndarray) -> np.ndarray:
        """``[B]``: the latent elements of each sequence that :meth:`quantize_input` clips."""
        out = out_of_range(self._input_words(latents), self.num.input_bits)
        return out.reshape(len(out), -1).sum(axis=1)

    def _input_words(self, latents: np.ndarray) -> np.ndarray:
        """The input words of float latents ``[B, T, d_in]`` before they are clipped."""
        d_in = self.artifact.layers[0].n_in
        x = np.asarray(latents)
        if x.ndim != 3 or x.shape[-1] != d_in:
            raise InputError(f"latents must be [N, T, {d_in}], not {list(x.shape)}")
        if not np.isfinite(x).all():
            raise InputError("latents hold NaN or Inf values")
        x_hat = normalise_latents(x, bool(self.net.layer_norm), self.net.ln_eps)
        return round_half_up(x_hat / self.artifact.input_scale)

    def dequantize_actions(self, actions_int: np.ndarray) -> np.ndarray:
        return actions_int.astype(np.float64) * self.artifact.integrator.scale

    # -- datapath -------------------------------------------------------------------------
    def initial_state(self, batch: int) -> list[np.ndarray]:
        return [np.zeros((batch, layer.n_out), dtype=np.int64) for layer in self.artifact.layers]

    def check_state(self, state: list[np.ndarray], batch: int) -> list[np.ndarray]:
        """``state`` as :meth:`initial_state` gives it: one integer membrane ``[batch,
        n_out]`` per layer. A short list would fail inside a layer, and a long one would have
        its extra membranes ignored."""
        want = [[batch, layer.n_out] for layer in self.artifact.layers]
        arrays = [np.asarray(s) for s in state]
        got = [list(a.shape) for a in arrays]
        if got != want or not all(np.issubdtype(a.dtype, np.integer) for a in arrays):
            raise InputError(f"state must be one integer membrane per layer, {want}, not "
                             f"{', '.join(f'{a.dtype} {list(a.shape)}' for a in arrays)}")
        return [a.astype(np.int64, copy=False) for a in arrays]

    def check_input(self, xq: np.ndarray) -> np.ndarray:
        d_in = self.artifact.layers[0].n_in
        xq = np.asarray(xq)
        if xq.ndim != 3 or xq.shape[-1] != d_in or not np.issubdtype(xq.dtype, np.integer):
            raise InputError(f"input words must be integer [N, T, {d_in}], not "
                             f"{xq.dtype} {list(xq.shape)}")
        lo, hi = signed_range(self.num.input_bits)
        if xq.size and (xq.min() < lo or xq.max() > hi):
            raise InputError(f"input words must lie in [{lo}, {hi}] "
                             f"(numerics.input_bits = {self.num.input_bits})")
        return xq.astype(np.int64)

    def synaptic_current(self, layer: LayerQ, y: np.ndarray) -> tuple[np.ndarray, int]:
        """Stages 1-4 of a layer for all steps at once: ``z[B, T, n_out]`` and saturations."""
        acc = y @ layer.weight.T
        if layer.norm:
            n = np.int64(layer.n_in)
            s1 = y.sum(axis=-1)
            if layer.source == "counts":
                v = n * (y * y).sum(axis=-1) - s1 * s1
                g = gain(v, shift=layer.gain_shift, frac_bits=self.num.rsqrt_frac_bits,
                         eps_int=layer.eps_int, bits=self.num.gain_bits)
            else:
                g = layer.gain_table[s1]
            d = n * acc - s1[..., None] * layer.rowsum
            p = d * g[..., None]
        else:
            p = acc
        return saturate(rshift_round(p, layer.prod_shift) + layer.bias, self.num.membrane_bits)

    def run_layer(self, layer: LayerQ, y: np.ndarray, mem: np.ndarray
                  ) -> tuple[LayerResult, np.ndarray]:
        """One layer over the window: returns its trace and its output to the next layer."""
        z, sat_z = self.synaptic_current(layer, y)
        lif = layer.kind == "lif"
        steps = y.shape[1]
        mems = np.empty(z.shape, dtype=np.int64)
        sat_mem = 0
        for t in range(steps):
            leak = rshift_round(layer.beta * mem, self.num.beta_frac_bits)
            # Subtractive reset by the previous step's spike: snnTorch's H(mem[t-1] - thr).
            reset = np.where(mem > layer.threshold, layer.threshold, 0) if lif else 0
            mem, clamped = saturate(leak + z[:, t] - reset, self.num.membrane_bits)
            sat_mem += clamped
            mems[:, t] = mem
        nonzero = y != 0
        spk = (mems > layer.threshold).astype(np.int64) if lif else None
        result = LayerResult(
            name=layer.name, mem=mems, spk=spk,
            spike_counts=spk.sum(axis=-1) if lif else None,
            nonzero_inputs=nonzero.sum(axis=-1),
            active_inputs=nonzero.any(axis=1).sum(axis=-1),
            sat_z=sat_z, sat_mem=sat_mem,
        )
        return result, mem

    def __call__(self, xq: np.ndarray, state: list[np.ndarray] | None = None) -> GoldenResult:
        """Run input words ``xq[B, T, d_in]`` through the network.

        ``state`` (the membranes of a previous call) is used when given; otherwise every
        membrane starts at zero, as in the upstream code.
        """
        xq = self.check_input(xq)
        state = (self.initial_state(xq.shape[0]) if state is None
                 else self.check_state(state, xq.shape[0]))
        residual = self.net.residual
        results, new_state = [], []
        y = xq
        stream = None
        for k, layer in enumerate(self.artifact.layers):
            result, last = self.run_layer(layer, y, state[k])
            results.append(result)
            new_state.append(last)
            if result.spk is not None:
                # The residual stream sums the spike planes of the input layer and every block.
                stream = result.spk if (stream is None or not residual) else stream + result.spk
                y = stream
        out = self.artifact.integrator
        actions, sat_out = saturate(results[-1].mem + out.out_bias, self.num.membrane_bits)
        return GoldenResult(actions_int=actions, layers=results, sat_out=sat_out,
                            state=new_state)

    def run_sequences(self, xq: np.ndarray) -> GoldenResult:
        """Run ``N`` inferences; with ``persistent_state`` they are consecutive calls."""
        if not self.net.persistent_state:
            return self(xq)
        parts, state = [], None
        for n in range(xq.shape[0]):
            part = self(xq[n:n + 1], state)
            state = part.state
            parts.append(part)
        return concat_results(parts)


def concat_results(parts: list[GoldenResult]) -> GoldenResult:
    """Join per-call results along the batch axis (state: the last call's)."""
    layers = []
    for i, first in enumerate(parts[0].layers):
        rows = [p.layers[i] for p in parts]

        def cat(attr, rows=rows):
            values = [getattr(r, attr) for r in rows]
            return None if values[0] is None else np.concatenate(values)

        layers.append(LayerResult(
            name=first.name, mem=cat("mem"), spk=cat("spk"), spike_counts=cat("spike_counts"),
            nonzero_inputs=cat("nonzero_inputs"), active_inputs=cat("active_inputs"),
            sat_z=sum(r.sat_z for r in rows), sat_mem=sum(r.sat_mem for r in rows)))
    return GoldenResult(actions_int=np.concatenate([p.actions_int for p in parts]),
                        layers=layers, sat_out=sum(p.sat_out for p in parts),
                        state=parts[-1].state)
