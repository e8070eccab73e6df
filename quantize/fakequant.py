"""Fake quantisation of the spinal SNN for quantisation-aware training (``--qat``).

:class:`FakeQuantSpinal` runs a :class:`~quantize.spinal.SpinalSNN` in the folded form
the integer datapath implements (``docs/numerics.md`` sections 2 and 7,
:func:`quantize.quantizer.float_layers`) with its parameters, in float and differentiable:

* the input LayerNorm's normalisation ``x_hat`` is quantised to ``numerics.input_bits``
  words with the calibration clip (``percentile(|x_hat|, input_clip_percentile)`` maps to
  full scale, taken on each batch) and saturated, as
  :meth:`quantize.golden.GoldenModel.quantize_input` does;
* every folded weight matrix (a LayerNorm's gamma folded into the Linear after it; the tail
  ``LN -> fc2 -> li_out -> fc3`` folded into one ``d_out x hidden`` matrix) is rounded per
  row, symmetric, to ``numerics.weight_bits``, as :func:`quantize.quantizer.quantize_model`
  does.

Rounding, saturation and scales are the quantiser's own helpers (:mod:`quantize.fixed`),
applied to detached numpy copies; the gradient passes straight through (the identity for the
weights, and for the inputs inside the clip range; a saturated input word has no gradient,
as the clamp it is). Membrane, bias and gain rounding are left out: they are far below one
weight step (the quantisation report's "integrator on the float spikes" line).

:func:`export_quantized` writes the trained result back in the upstream state_dict layout
with every spiking layer's folded weights on the quantiser's grid (LayerNorm affine folded
into the Linear: gamma 1, beta 0, an exact reparametrisation), so that ``spinal-hw quantize``
reproduces those weights exactly and the float model is the network QAT trained.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from quantize.spinal import SpinalSNN
from spinal_hw.config import NumericsConfig
from spinal_hw.errors import ConfigError

from .fixed import round_half_up, saturate, signed_range, symmetric_scale

__all__ = ["FakeQuantSpinal", "export_quantized", "fake_quant_input", "fake_quant_rows",
           "folded_affine"]


def fake_quant_rows(weight: Tensor, bits: int) -> Tensor:
    """``weight [n_out, n_in]`` rounded per row to ``bits``-bit symmetric words, in float.

    Forward: ``round_half_up(W / s_i) * s_i`` with ``s_i = max_j |W_ij| / (2^(bits-1) - 1)``;
    backward: the identity (straight-through).
    """
    w = weight.detach().to(torch.float64).cpu().numpy()
    scale = symmetric_scale(np.abs(w).max(axis=1), bits)[:, None]
    snapped = torch.from_numpy(round_half_up(w / scale) * scale).to(weight)
    return weight + (snapped - weight).detach()


def fake_quant_input(x_hat: Tensor, numerics: NumericsConfig) -> Tensor:
    """Normalised latents ``x_hat`` as the accelerator's input words see them, in float.

    The clip is ``percentile(|x_hat|, numerics.input_clip_percentile)`` over this batch (the
    quantiser takes it over its calibration latents); words beyond the ``input_bits`` range
    saturate and pass no gradient, the others pass it straight through.
    """
    x = x_hat.detach().to(torch.float64).cpu().numpy()
    clip = float(np.percentile(np.abs(x), numerics.input_clip_percentile))
    scale = float(symmetric_scale(clip, numerics.input_bits))
    words = round_half_up(x / scale)
    lo, hi = signed_range(numerics.input_bits)
    inside = torch.from_numpy((words >= lo) & (words <= hi)).to(x_hat.device)
    snapped = torch.from_numpy(saturate(words, numerics.input_bits)[0] * scale).to(x_hat)
    return snapped + (x_hat - x_hat.detach()) * inside


def folded_affine(ln: nn.Module, lin: nn.Linear) -> tuple[Tensor, Tensor]:
    """``(W', C)`` with ``lin(ln(y)) = W' ln_hat(y) + C``: a LayerNorm's gamma folded into the
    weights and its beta into the bias (``ln`` may be ``nn.Identity``)."""
    if isinstance(ln, nn.LayerNorm):
        return lin.weight * ln.weight[None, :], lin.weight @ ln.bias + lin.bias
    return lin.weight, lin.bias


def _normalise(ln: nn.Module, y: Tensor) -> Tensor:
    """The LayerNorm without its affine part (what the datapath's ``D * G`` computes)."""
    if isinstance(ln, nn.LayerNorm):
        return F.layer_norm(y, ln.normalized_shape, eps=ln.eps)
    return y


class FakeQuantSpinal(nn.Module):
    """The spinal SNN with fake-quantised inputs and weights; see the module docstring.

    Parameters
    ----------
    model : SpinalSNN
        Trained in place: this module holds no parameters of its own.
    numerics : NumericsConfig
        The formats to train for.

    Input ``x [B, T, d_in]``, output actions ``[B, T, d_out]``, as ``model(x)``.
    """

    def __init__(self, model: SpinalSNN, numerics: NumericsConfig):
        super().__init__()
        if model.net.persistent_state:
            raise ConfigError("network.persistent_state must be false for quantisation-aware "
                              "training (each batch starts from zero membranes)")
        if model.li_out.beta.numel() != 1:
            raise ConfigError("li_out.beta must be a scalar to fold the integrator tail")
        self.model = model
        self.numerics = numerics

    def _layer(self, lif, cur: Tensor) -> Tensor:
        spk, _, _ = self.model._run_lif(lif, cur, cur.new_zeros(cur.shape[0], cur.shape[-1]))
        return spk

    def forward(self, x: Tensor) -> Tensor:
        m, bits = self.model, self.numerics.weight_bits
        w, c = folded_affine(m.layer_norm1, m.fc1)
        xq = fake_quant_input(_normalise(m.layer_norm1, x), self.numerics)
        y = self._layer(m.lif_in, xq @ fake_quant_rows(w, bits).T + c)
        for block in m.mlp_resnet_blocks:
            ln, lin, lif = block.ffn
            w, c = folded_affine(ln, lin)
            spk = self._layer(lif, _normalise(ln, y) @ fake_quant_rows(w, bits).T + c)
            y = y + spk if m.net.residual else spk
        # The tail is linear with a scalar decay: one integrator per action on the folded
        # current, as the accelerator runs it.
        w2, c2 = folded_affine(m.layer_norm2, m.fc2)
        w_tail = fake_quant_rows(m.fc3.weight @ w2, bits)
        cur = _normalise(m.layer_norm2, y) @ w_tail.T + m.fc3.weight @ c2
        _, mem, _ = m._run_lif(m.li_out, cur, cur.new_zeros(cur.shape[0], cur.shape[-1]))
        return mem + m.fc3.bias


@torch.no_grad()
def export_quantized(model: SpinalSNN, numerics: NumericsConfig) -> SpinalSNN:
    """A copy of ``model`` whose spiking layers carry their fake-quantised folded weights.

    Each ``LayerNorm -> Linear`` pair is rewritten as ``LayerNorm(gamma 1, beta 0) ->
    Linear(W' on the grid, C)``, the same function up to the weight rounding QAT trained
    with. The tail keeps its float weights: its folded matrix is a product that the
    quantiser rounds by the same rule as :class:`FakeQuantSpinal`.
    """
    out = copy.deepcopy(model)
    pairs = [(out.layer_norm1, out.fc1)] + [(b.ffn[0], b.ffn[1]) for b in out.mlp_resnet_blocks]
    for ln, lin in pairs:
        w, c = folded_affine(ln, lin)
        lin.weight.copy_(fake_quant_rows(w, numerics.weight_bits))
        lin.bias.copy_(c)
        if isinstance(ln, nn.LayerNorm):
            ln.weight.fill_(1.0)
            ln.bias.zero_()
    return out
