"""Trained float spinal weights -> integer :class:`~quantize.artifact.Artifact`.

What is folded, and why it is exact (``docs/numerics.md`` section 2):

* The input LayerNorm's normalisation runs on the host in float (its output is what gets
  quantised to ``input_bits``); its affine ``gamma``/``beta`` fold into ``fc1``.
* A LayerNorm on spikes folds into ``D = N A - S1 R`` (exact integers) times a gain
  ``G ~= 1 / sqrt(N^2 var + eps N^2)`` indexed by the spike count; ``gamma`` folds into the
  weights and ``beta`` into the bias.
* Per-row weight scales fold into each neuron's membrane scale: thresholds, biases and
  membranes of neuron ``i`` are all in units of ``scale[i]``, which leaves every spike
  unchanged because the LIF update is homogeneous in ``(mem, cur, threshold)``.
* The tail ``LN -> fc2 -> li_out -> fc3`` is linear with a scalar decay, so it folds into one
  ``d_out x hidden`` matrix ``fc3.W fc2.W diag(gamma2)`` feeding a leaky integrator per
  action; ``fc3.b`` is added at the output.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np
import torch

from quantize.spinal import SpinalSNN
from spinal_hw.config import Config, not_seekable
from spinal_hw.errors import InputError, QuantizationError, one_line

from .artifact import NPY_MAGIC, Artifact, LayerQ, npy_holds_objects
from .fixed import gain, gain_shift_for, round_half_up, rsqrt_eps, signed_range, symmetric_scale
from .golden import normalise_latents

__all__ = [
    "FloatLayer",
    "check_latents",
    "float_layers",
    "float_trace",
    "load_latents",
    "quantize_model",
]


@dataclass
class FloatLayer:
    """One layer of the float network in folded form: ``cur = W' ln_hat(y) + C``."""

    name: str
    kind: str
    source: str
    norm: bool
    weight: np.ndarray
    bias: np.ndarray
    beta: np.ndarray
    threshold: np.ndarray
    out_bias: np.ndarray


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().to(torch.float64).cpu().numpy()


def _affine(ln: torch.nn.Module, lin: torch.nn.Linear) -> tuple[np.ndarray, np.ndarray]:
    w, b = _np(lin.weight), _np(lin.bias)
    if isinstance(ln, torch.nn.LayerNorm):
        return w * _np(ln.weight)[None, :], w @ _np(ln.bias) + b
    return w, b


def float_layers(model: SpinalSNN, where: str = "", key_prefix: str = "") -> list[FloatLayer]:
    """The float network in the folded form the integer datapath implements (``where`` and
    ``key_prefix`` name the checkpoint file and its key prefix in errors)."""
    net = model.net
    layers = []
    w, c = _affine(model.layer_norm1, model.fc1)
    h = net.hidden

    def per_neuron(t: torch.Tensor, n: int) -> np.ndarray:
        return np.broadcast_to(_np(t), (n,)).copy()

    layers.append(FloatLayer("lif_in", "lif", "input", False, w, c,
                             per_neuron(model.lif_in.beta.clamp(0, 1), h),
                             per_neuron(model.lif_in.threshold, h), np.zeros(0)))
    for k, block in enumerate(model.mlp_resnet_blocks):
        ln, lin, lif = block.ffn
        w, c = _affine(ln, lin)
        source = "counts" if net.residual and k > 0 else "spikes"
        layers.append(FloatLayer(f"mlp_resnet_blocks.{k}.ffn.2", "lif", source,
                                 bool(net.layer_norm), w, c, per_neuron(lif.beta.clamp(0, 1), h),
                                 per_neuron(lif.threshold, h), np.zeros(0)))
    if model.li_out.beta.numel() != 1:  # upstream's [1], or [] of older checkpoints
        raise QuantizationError(f"{where}key '{key_prefix}li_out.beta' must be a scalar: the "
                                "folded integrator shares one decay across actions")
    w2, c2 = _affine(model.layer_norm2, model.fc2)
    w3, b3 = _np(model.fc3.weight), _np(model.fc3.bias)
    d_out = net.d_out
    source = "counts" if net.residual and net.blocks > 0 else "spikes"
    layers.append(FloatLayer("li_out", "integrator", source, bool(net.layer_norm), w3 @ w2,
                             w3 @ c2, per_neuron(model.li_out.beta.clamp(0, 1), d_out),
                             np.zeros(d_out), b3))
    return layers


@torch.no_grad()
def float_trace(model: SpinalSNN, latents: np.ndarray):
    """Float64 trace of ``model`` on ``latents`` (the model itself is left untouched)."""
    import copy

    m = copy.deepcopy(model).double()
    m.reset_state()
    return m.trace(torch.from_numpy(np.asarray(latents, dtype=np.float64)))


def _load_npy_latents(f: IO[bytes], path: Path, want: str) -> np.ndarray:
    """The array of the open ``.npy`` file ``f`` (``path``), refusing what np.load would take
    for something else or name in its own words."""
    magic = f.read(len(NPY_MAGIC))
    # np.load raises EOFError on an empty file and returns a lazy NpzFile for a zip
    # archive whatever the file is called: both are named here instead.
    if not magic:
        raise InputError(f"{path}: empty file, expected a .npy array of latents {want}")
    if magic.startswith(b"PK"):
        raise InputError(f"{path}: a zip archive (an .npz, a torch checkpoint), expected a "
                         f".npy array of latents {want}")
    # np.load takes any file without the .npy magic for a pickle, and its refusal then
    # suggests unpickling it (allow_pickle=), which no input of this tool needs.
    if magic != NPY_MAGIC:
        raise InputError(f"{path}: not a .npy file (no .npy header), expected a .npy array of "
                         f"latents {want}")
    # An object array is named here: np.load's refusal of one points at allow_pickle=,
    # which no option of this tool sets.
    f.seek(0)
    if npy_holds_objects(f):
        raise InputError(f"{path}: latents must be floating point, not object (Python "
                         "objects, which are never unpickled)")
    f.seek(0)
    return np.load(f, allow_pickle=False)


def load_latents(path: str | Path, d_in: int, timesteps: int | None = None) -> np.ndarray:
    """Read float latents ``[N, T, d_in]`` from a ``.npy`` file.

    Parameters
    ----------
    path : str or Path
        A ``.npy`` file (``np.save``), never pickled.
    d_in : int
        Latent width the network reads.
    timesteps : int, optional
        The network's ``T`` (``network.timesteps``): every sequence is one inference of
        that many steps, so any other ``T`` is refused. ``None`` accepts any ``T``.

    Raises
    ------
    InputError
        A missing, empty or unreadable file, a FIFO, device or socket, a zip archive
        (``.npz``, a torch checkpoint) or any other file without the ``.npy`` header, or an
        array of another shape, a non-float dtype or non-finite values; one line naming the
        file.
    """
    path = Path(path)
    want = f"[N, {timesteps if timesteps is not None else 'T'}, {d_in}]"
    refusal = not_seekable(path, f"a .npy array of latents {want}")
    if refusal:
        raise InputError(refusal)
    # One open file for every check and the load: a file replaced between two opens would
    # be checked as one file and loaded as another.
    try:
        f = open(path, "rb")
    except FileNotFoundError:
        raise InputError(f"{path}: no such latents file") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read latents ({err.strerror})") from None
    with f:
        try:
            x = _load_npy_latents(f, path, want)
        except (OSError, ValueError, EOFError) as err:
            raise InputError(f"{path}: not a readable .npy array ({one_line(err)})") from None
    if not isinstance(x, np.ndarray):
        raise InputError(f"{path}: not a .npy array, expected latents {want}")
    check_latents(x, d_in, timesteps, f"{path}: latents")
    if not np.issubdtype(x.dtype, np.floating):
        raise InputError(f"{path}: latents must be floating point, not {x.dtype}")
    if not np.isfinite(x).all():
        raise InputError(f"{path}: latents hold NaN or Inf values")
    return x


def _timesteps_note(timesteps: int | None) -> str:
    return "" if timesteps is None else f" (T = network.timesteps = {timesteps})"


def check_latents(latents: np.ndarray, d_in: int, timesteps: int | None,
                  what: str = "latents") -> None:
    """Refuse a latent array that is not ``[N, timesteps, d_in]`` (``N``, ``T`` >= 1).

    The one shape check of latents: :func:`load_latents` applies it to a file's array, and
    callers that pass arrays (``run_backend``, ``rtl_result``) to theirs, since a wrong
    ``T`` would otherwise run, giving wrong-shaped results or misaligned input words on the
    RTL. ``timesteps=None`` accepts any ``T``.

    Raises
    ------
    InputError
        Naming ``what`` and the expected shape.
    """
    shape = list(np.shape(latents))
    if (len(shape) != 3 or shape[0] == 0 or shape[1] == 0 or shape[2] != d_in
            or (timesteps is not None and shape[1] != timesteps)):
        want = f"[N, {timesteps if timesteps is not None else 'T'}, {d_in}]"
        raise InputError(f"{what} must be {want}{_timesteps_note(timesteps)}, not {shape}")


def _bits_signed(magnitude: int) -> int:
    """Signed width that holds every integer in ``[-magnitude, magnitude]``."""
    return max(int(magnitude).bit_length(), 1) + 1


def quantize_model(model: SpinalSNN, config: Config, calib: np.ndarray,
                   provenance: dict | None = None, *, source: str | None = None,
                   key_prefix: str = "", calib_source: str | None = None) -> Artifact:
    """Quantise ``model`` with the formats of ``config``, calibrated on ``calib`` latents.

    Parameters
    ----------
    model : SpinalSNN
    config : Config
    calib : ndarray
        ``[N, network.timesteps, d_in]`` float calibration latents.
    provenance : dict, optional
        Merged into the artifact's provenance.
    source : str, optional
        The checkpoint file ``model`` was read from, named in every error.
    key_prefix : str
        Prefix of the spinal keys in that file (``action_model.model.`` for a whole
        policy), so an error names the key exactly as the file holds it.
    calib_source : str, optional
        The file ``calib`` was read from (``quantize --calib``), named when the latents
        themselves cannot set the input scale; else ``source`` is.

    Raises
    ------
    InputError
        ``calib`` is not ``[N, network.timesteps, d_in]``.
    QuantizationError
        A trained value the configured formats cannot hold, naming ``source`` and the
        state_dict key it comes from.
    """
    num = config.numerics
    net = model.net
    config = config.with_network(net)
    check_latents(calib, net.d_in, net.timesteps, "calibration latents")
    where = f"{source}: " if source else ""
    trace = float_trace(model, calib)
    flayers = float_layers(model, where, key_prefix)

    x_hat = normalise_latents(calib, bool(net.layer_norm), net.ln_eps)
    in_max = (1 << (num.input_bits - 1)) - 1
    clip = float(np.percentile(np.abs(x_hat), num.input_clip_percentile))
    if not clip > 0 and net.layer_norm and net.d_in == 1:
        # A LayerNorm over one latent element outputs its bias whatever the latent (fc1
        # holds it, folded): x_hat is 0 by construction, so is every input word, and any
        # input scale serves.
        clip = 1.0
    if not clip > 0:
        # The latents' fault, not the checkpoint's (which `where` names).
        who = f"{calib_source}: " if calib_source else where
        raise QuantizationError(f"{who}calibration latents are all zero after "
                                "normalisation: cannot set the input scale")
    input_scale = float(symmetric_scale(clip, num.input_bits))

    # Calibrated membrane magnitudes, per neuron, in float units.
    mem_max = [np.abs(_np(m)).max(axis=(0, 1)) for m in trace.mem]
    w3 = _np(model.fc3.weight)
    v = _np(trace.mem_out) @ w3.T
    mem_max.append(np.maximum(np.abs(v).max(axis=(0, 1)),
                              np.abs(v + _np(model.fc3.bias)).max(axis=(0, 1))))

    limit = float(1 << (num.membrane_bits - 1 - num.membrane_headroom_bits))
    y_max = {"input": in_max + 1, "spikes": 1, "counts": net.blocks + 1}
    layers = []
    for fl, m_abs in zip(flayers, mem_max, strict=True):
        row_max = np.abs(fl.weight).max(axis=1)
        w_scale = symmetric_scale(row_max, num.weight_bits)
        wq = round_half_up(fl.weight / w_scale[:, None])
        n_in = fl.weight.shape[1]
        in_scale = input_scale if fl.source == "input" else 1.0
        if fl.norm:
            eps_int = rsqrt_eps(n_in, net.ln_eps, num.rsqrt_frac_bits)
            gs = gain_shift_for(n_in, frac_bits=num.rsqrt_frac_bits, eps_int=eps_int,
                                bits=num.gain_bits)
        else:
            eps_int, gs = 0, 0
        need = np.maximum.reduce([m_abs, np.abs(fl.threshold), np.abs(fl.bias),
                                  np.abs(fl.out_bias) if fl.out_bias.size else 0 * m_abs])
        ratio = float(np.max(need / (w_scale * in_scale * 2.0 ** -gs))) / limit
        ps = max(0, math.ceil(math.log2(ratio))) if ratio > 0 else 0
        scale = w_scale * in_scale * 2.0 ** (ps - gs)

        amax = n_in * (1 << (num.weight_bits - 1)) * y_max[fl.source]
        acc_bits = _bits_signed(amax)
        d_bits = _bits_signed(2 * n_in * amax) if fl.norm else acc_bits
        p_bits = d_bits + num.gain_bits if fl.norm else acc_bits
        if p_bits > 53:
            raise QuantizationError(
                f"{where}layer {fl.name}: the product D*G needs {p_bits} bits, more than the "
                f"53 the contract allows; lower numerics.weight_bits or numerics.gain_bits")
        root_bits = (n_in * n_in * y_max[fl.source] ** 2 << 2 * num.rsqrt_frac_bits).bit_length()
        if fl.norm and fl.source == "counts" and root_bits > 52:
            raise QuantizationError(
                f"{where}layer {fl.name}: the gain's square-root argument needs {root_bits} bits, "
                f"more than the 52 the contract allows; lower numerics.rsqrt_frac_bits")
        if fl.norm and fl.source == "spikes":
            c = np.arange(n_in + 1, dtype=np.int64)
            table = gain(c * (n_in - c), shift=gs, frac_bits=num.rsqrt_frac_bits,
                         eps_int=eps_int, bits=num.gain_bits)
        else:
            table = np.zeros(0, dtype=np.int64)
        layer = LayerQ(
            name=fl.name, kind=fl.kind, source=fl.source, norm=fl.norm,
            weight=wq,
            rowsum=wq.sum(axis=1) if fl.norm else np.zeros(0, dtype=np.int64),
            bias=_to_membrane(fl.bias / scale, num.membrane_bits, fl.name, "bias",
                              where, key_prefix),
            beta=round_half_up(fl.beta * (1 << num.beta_frac_bits)),
            threshold=(_to_membrane(fl.threshold / scale, num.membrane_bits, fl.name,
                                    "threshold", where, key_prefix,
                                    finer=_finer_scale(num, fl, ps)) if fl.kind == "lif"
                       else np.zeros(0, dtype=np.int64)),
            gain_table=table,
            out_bias=(_to_membrane(fl.out_bias / scale, num.membrane_bits, fl.name, "out_bias",
                                   where, key_prefix)
                      if fl.out_bias.size else np.zeros(0, dtype=np.int64)),
            scale=scale, gain_shift=gs, prod_shift=ps, eps_int=eps_int,
            acc_bits=acc_bits, d_bits=d_bits, p_bits=p_bits,
        )
        layers.append(layer)
    prov = {"calibration_sequences": int(calib.shape[0]), "calibration_steps": int(calib.shape[1]),
            "calibration_sha256": hashlib.sha256(np.ascontiguousarray(calib).tobytes()).hexdigest(),
            "input_clip_value": clip}
    prov.update(provenance or {})
    return Artifact(config=config, input_scale=input_scale, layers=tuple(layers),
                    provenance=prov)


def state_dict_key(layer: str, name: str) -> str:
    """The float state_dict key a folded membrane-format array of ``layer`` comes from.

    Biases fold the preceding LayerNorm's ``bias`` in (and the integrator's bias passes
    through ``fc3``), but the Linear's own bias is the tensor a user can inspect or
    retrain, so that is the key named.
    """
    if name == "out_bias":
        return "fc3.bias"
    if layer == "lif_in":
        return "fc1.bias" if name == "bias" else "lif_in.threshold"
    if layer == "li_out":
        return "fc2.bias"
    block = layer.rsplit(".", 1)[0]  # mlp_resnet_blocks.k.ffn
    return f"{block}.1.bias" if name == "bias" else f"{layer}.threshold"


def _finer_scale(num, fl, prod_shift: int) -> str:
    """What makes a layer's membrane LSB finer, for the error of a threshold lost to it.

    A wider membrane (or less headroom) lowers the product shift only while it is above 0;
    at 0 the LSB is one accumulate LSB (``w_scale x input scale x 2^-gain_shift``), which
    only finer weights, inputs or gains make smaller.
    """
    if prod_shift > 0:
        return "raise numerics.membrane_bits or lower numerics.membrane_headroom_bits"
    knobs = ["numerics.weight_bits"]
    if fl.source == "input":
        knobs.append("numerics.input_bits")
    if fl.norm:
        knobs.append("numerics.gain_bits")
    return (f"raise {' or '.join(knobs)} (its membrane LSB is one accumulate LSB, which no "
            f"membrane width makes finer)")


def _to_membrane(values: np.ndarray, bits: int, layer: str, name: str, where: str = "",
                 key_prefix: str = "", *,
                 finer: str = "raise numerics.membrane_bits or lower "
                              "numerics.membrane_headroom_bits") -> np.ndarray:
    q = round_half_up(values)
    lo, hi = signed_range(bits)
    bad = (q < lo) | (q > hi)
    key = f"{key_prefix}{state_dict_key(layer, name)}"
    if bad.any():
        i = int(np.argmax(bad))
        raise QuantizationError(
            f"{where}key '{key}' (layer {layer} {name}, neuron {i}) needs {int(q[i])} "
            f"membrane LSBs, outside the {bits}-bit range; raise numerics.membrane_bits")
    lost = (q == 0) & (values != 0) if name == "threshold" else np.zeros(q.shape, bool)
    if lost.any():
        i = int(np.argmax(lost))
        raise QuantizationError(
            f"{where}key '{key}' (layer {layer} threshold, neuron {i}) rounds to 0 LSBs at "
            f"numerics.membrane_bits = {bits}; {finer}")
    return q
