"""Emulation mode of the torch model: the integer datapath as torch modules.

:class:`EmulatedSpinalSNN` walks the network like :class:`quantize.spinal.SpinalSNN`
(layer-major, snnTorch names) but computes with the artifact's integer words. It is an
independent implementation of ``docs/numerics.md``: integers are held exactly in float64
tensors (every intermediate stays below 2^53, which the quantiser checks), shifts are
``floor`` of exact power-of-two divisions, and the integer square root is computed without
numpy. Tests require it to equal the numpy golden model bit for bit, so a slip in either
shows up as a mismatch. Being torch, it is also the forward of quantisation-aware training.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .artifact import Artifact, LayerQ

__all__ = ["EmulatedSpinalSNN", "EmulationTrace"]


def _shift(x: Tensor, k: int) -> Tensor:
    if k == 0:
        return x
    return torch.floor((x + 2.0 ** (k - 1)) / 2.0 ** k)


def _isqrt(x: Tensor) -> Tensor:
    """Exact floor square root of non-negative integers below 2^52."""
    q = torch.floor(torch.sqrt(x))
    q = torch.where(q * q > x, q - 1, q)
    return torch.where((q + 1) * (q + 1) <= x, q + 1, q)


class _Saturate:
    """Clamp to a signed register and count how often it bites."""

    def __init__(self, bits: int):
        self.lo, self.hi = -(2.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1

    def __call__(self, x: Tensor) -> tuple[Tensor, int]:
        return x.clamp(self.lo, self.hi), int(((x < self.lo) | (x > self.hi)).sum())


class EmuLayer(nn.Module):
    """One integer layer: synaptic current (``A``, ``D``, ``G``, shift, bias) and neurons."""

    def __init__(self, layer: LayerQ, artifact: Artifact):
        super().__init__()
        num = artifact.config.numerics
        self.name, self.kind, self.source, self.norm = (layer.name, layer.kind, layer.source,
                                                        layer.norm)
        for field in ("weight", "rowsum", "bias", "beta", "threshold", "gain_table"):
            self.register_buffer(field, torch.from_numpy(getattr(layer, field)).double())
        self.n_in = layer.n_in
        self.prod_shift, self.gain_shift, self.eps_int = (layer.prod_shift, layer.gain_shift,
                                                          layer.eps_int)
        self.beta_frac_bits = num.beta_frac_bits
        self.rsqrt_frac_bits = num.rsqrt_frac_bits
        self.g_max = 2.0 ** num.gain_bits - 1
        self.sat = _Saturate(num.membrane_bits)

    def gain(self, s1: Tensor, s2: Tensor) -> Tensor:
        if self.source != "counts":
            return self.gain_table[s1.long()]
        v = self.n_in * s2 - s1 * s1
        q = _isqrt(v * 4.0 ** self.rsqrt_frac_bits + self.eps_int)
        g = torch.floor((2.0 ** (self.gain_shift + self.rsqrt_frac_bits)
                         + torch.floor(q / 2)) / q.clamp(min=1))
        return torch.where(q == 0, torch.full_like(g, self.g_max), g.clamp(max=self.g_max))

    def current(self, y: Tensor) -> tuple[Tensor, int]:
        acc = y @ self.weight.T
        if self.norm:
            s1 = y.sum(-1)
            g = self.gain(s1, (y * y).sum(-1))
            acc = (self.n_in * acc - s1[..., None] * self.rowsum) * g[..., None]
        return self.sat(_shift(acc, self.prod_shift) + self.bias)

    def forward(self, y: Tensor, mem: Tensor) -> tuple[Tensor, Tensor, Tensor, int, int]:
        """Returns ``(spk or None, mems[B, T, n], last mem, sat_z, sat_mem)``."""
        cur, sat_z = self.current(y)
        mems, sat_mem = [], 0
        for t in range(y.shape[1]):
            mem_new = _shift(self.beta * mem, self.beta_frac_bits) + cur[:, t]
            if self.kind == "lif":
                mem_new = mem_new - (mem > self.threshold).double() * self.threshold
            mem, clamped = self.sat(mem_new)
            sat_mem += clamped
            mems.append(mem)
        mems_t = torch.stack(mems, 1)
        spk = (mems_t > self.threshold).double() if self.kind == "lif" else None
        return spk, mems_t, mem, sat_z, sat_mem


class EmulationTrace(dict):
    """``actions_int``, ``spk`` and ``mem`` lists (network order), saturation counts."""


class EmulatedSpinalSNN(nn.Module):
    """The spinal network in integer arithmetic, built from an :class:`Artifact`."""

    def __init__(self, artifact: Artifact):
        super().__init__()
        self.residual = artifact.config.network.residual
        self.layers = nn.ModuleList(EmuLayer(layer, artifact) for layer in artifact.layers)
        self.register_buffer("out_bias",
                             torch.from_numpy(artifact.integrator.out_bias).double())
        self.sat = _Saturate(artifact.config.numerics.membrane_bits)

    @torch.no_grad()
    def forward(self, xq: Tensor, state: list[Tensor] | None = None) -> EmulationTrace:
        y = xq.double()
        batch = y.shape[0]
        if state is None:
            state = [y.new_zeros(batch, layer.weight.shape[0]) for layer in self.layers]
        spks, mems, new_state, sat_z, sat_mem = [], [], [], [], []
        stream = None
        for layer, mem0 in zip(self.layers, state, strict=True):
            spk, mem, last, sz, sm = layer(y, mem0)
            mems.append(mem)
            new_state.append(last)
            sat_z.append(sz)
            sat_mem.append(sm)
            if spk is not None:
                spks.append(spk)
                stream = spk if stream is None or not self.residual else stream + spk
                y = stream
        actions, sat_out = self.sat(mems[-1] + self.out_bias)
        return EmulationTrace(actions_int=actions, spk=spks, mem=mems, state=new_state,
                              sat_z=sat_z, sat_mem=sat_mem, sat_out=sat_out)
