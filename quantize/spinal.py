"""The NeuroVLA spinal SNN in torch (float reference, trainable).

Topology and semantics follow the public NeuroVLA code (REFERENCE section 2); parameter
names follow its state_dict so that upstream checkpoints load strictly::

    x[B, T, d_in] --layer_norm1--fc1--> lif_in                 (spikes s0, per-neuron beta/thr)
                  --mlp_resnet_blocks.k.ffn = LN, Linear, Leaky  (spikes s_k; optional residual)
                  --layer_norm2--fc2--> li_out                  (leaky integrator, no reset)
                  --fc3(li_out.mem)--> actions[B, T, d_out]

The T tokens are T time steps of one inference. LIF semantics equal snnTorch ``Leaky`` with
``reset_delay=True``: ``reset = H(mem[t-1] - thr)``, ``mem = clamp(beta, 0, 1) * mem + cur -
reset * thr``, ``spk = H(mem - thr)`` with ``H(x) = x > 0`` and a fast-sigmoid surrogate
gradient of slope 25.

Upstream's own ``MLPResNet.forward`` applies each ``Leaky`` once to the whole ``[B, K, H]``
current, so on a fresh module every token is a one-step inference of its own (this model on
``x.reshape(B * K, 1, d_in)``); stepping its layers token by token is what equals this model
on ``[B, K, d_in]``. Under snnTorch 1.0.0 its per-call "reset" only detaches the membranes
(``Leaky`` has no ``reset_state``), so ``lif_in`` and the blocks carry them into the next
call of the same shape; ``li_out`` is zeroed every call.

Tensor shapes are upstream's (REFERENCE section 2): ``lif_in.{beta,threshold}`` ``[H]``, block
``ffn.2.beta`` ``[H]`` and ``ffn.2.threshold`` ``[]``, ``li_out.beta`` ``[1]`` and
``li_out.threshold`` ``[]``. A checkpoint may hold any shape snnTorch accepts for a decay or a
threshold, one value for the layer (``[]`` or ``[1]``) or one per neuron (``[n]``): the model
takes the checkpoint's choice, and writes a one-value tensor in upstream's shape where upstream
has one value (the project's older checkpoints hold ``li_out.beta`` as ``[]``).
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import torch
from torch import Tensor, nn

from spinal_hw.config import NetworkConfig, not_seekable
from spinal_hw.errors import CheckpointError

__all__ = ["UPSTREAM_PREFIX", "Leaky", "SpinalSNN", "SpinalTrace", "check_tensors",
           "conform_lif_shapes", "load_state_dict_file"]

UPSTREAM_PREFIX = "action_model.model."
RESET_SUBTRACT = 0
RESET_NONE = 2
SURROGATE_SLOPE = 25.0


class _FastSigmoidSpike(torch.autograd.Function):
    """Heaviside forward, ``1 / (slope |x| + 1)^2`` backward (snnTorch ``fast_sigmoid``)."""

    @staticmethod
    def forward(ctx, x: Tensor) -> Tensor:
        ctx.save_for_backward(x)
        return (x > 0).to(x.dtype)

    @staticmethod
    def backward(ctx, grad: Tensor) -> Tensor:
        (x,) = ctx.saved_tensors
        return grad / (SURROGATE_SLOPE * x.abs() + 1.0) ** 2


spike_fn = _FastSigmoidSpike.apply


class Leaky(nn.Module):
    """Leaky integrate-and-fire neuron with snnTorch ``Leaky``'s state_dict layout.

    Parameters
    ----------
    beta : Tensor
        Decay, scalar or per neuron; clamped to [0, 1] when used.
    threshold : Tensor
        Firing threshold, scalar or per neuron (a buffer, as upstream).
    learn_beta : bool
        Register ``beta`` as a parameter (``lif_in``, ``li_out``) or a buffer (blocks).
    reset : {"subtract", "none"}
        Subtractive reset by the previous step's spike, or a pure leaky integrator.
    """

    def __init__(self, beta: Tensor, threshold: Tensor, learn_beta: bool, reset: str):
        super().__init__()
        beta = torch.as_tensor(beta, dtype=torch.float32)
        if learn_beta:
            self.beta = nn.Parameter(beta)
        else:
            self.register_buffer("beta", beta)
        self.register_buffer("threshold", torch.as_tensor(threshold, dtype=torch.float32))
        self.register_buffer("graded_spikes_factor", torch.tensor(1.0))
        mechanism = {"subtract": RESET_SUBTRACT, "none": RESET_NONE}[reset]
        self.register_buffer("reset_mechanism_val", torch.tensor(mechanism, dtype=torch.int64))

    def reshape_(self, name: str, shape: tuple[int, ...]) -> None:
        """Give ``beta`` or ``threshold`` another shape (values to be loaded), keeping it a
        parameter or a buffer as it was."""
        old = getattr(self, name)
        new = old.detach().new_zeros(shape)
        if isinstance(old, nn.Parameter):
            setattr(self, name, nn.Parameter(new, requires_grad=old.requires_grad))
        else:
            setattr(self, name, new)

    @property
    def resets(self) -> bool:
        return int(self.reset_mechanism_val) == RESET_SUBTRACT

    def forward(self, cur: Tensor, mem: Tensor) -> tuple[Tensor, Tensor]:
        """One time step: returns ``(spk, mem)``."""
        thr = self.threshold
        mem_new = self.beta.clamp(0, 1) * mem + cur
        if self.resets:
            reset = (mem - thr > 0).to(mem.dtype).detach()
            mem_new = mem_new - reset * thr
        return spike_fn(mem_new - thr), mem_new


@dataclass
class SpinalTrace:
    """Everything one forward pass computed, layer by layer, with snnTorch's names.

    ``spk[l]`` and ``mem[l]`` are ``[B, T, width]`` for the spiking layers in network order
    (``lif_in``, then each block); ``mem_out`` is the integrator membrane ``[B, T, integrator]``
    and ``actions`` is ``[B, T, d_out]``.
    """

    spk: list[Tensor]
    mem: list[Tensor]
    mem_out: Tensor
    actions: Tensor


def _ln(width: int, enabled: bool, eps: float) -> nn.Module:
    return nn.LayerNorm(width, eps=eps) if enabled else nn.Identity()


class SpinalSNN(nn.Module):
    """The spinal network; see the module docstring.

    Parameters
    ----------
    net : NetworkConfig
        A complete network description (every dimension known).

    A new model has upstream's tensor shapes and initialisation (``rand`` decays, ``rand``
    thresholds for ``lif_in``, threshold 1.0 elsewhere); :meth:`from_state_dict` adopts a
    checkpoint's shapes.
    """

    def __init__(self, net: NetworkConfig):
        super().__init__()
        if not net.complete:
            raise CheckpointError("network dimensions are unknown: give a checkpoint or a "
                                  "config with d_in, hidden, blocks, integrator and d_out")
        ln = net.layer_norm is not False
        self.net = net = replace(net, layer_norm=ln)
        h = net.hidden
        self.layer_norm1 = _ln(net.d_in, ln, net.ln_eps)
        self.fc1 = nn.Linear(net.d_in, h)
        self.lif_in = Leaky(torch.rand(h), torch.rand(h), True, "subtract")
        self.mlp_resnet_blocks = nn.ModuleList()
        for _ in range(net.blocks):
            block = nn.Module()
            block.ffn = nn.Sequential(
                _ln(h, ln, net.ln_eps), nn.Linear(h, h),
                Leaky(torch.rand(h), torch.tensor(1.0), False, "subtract"),
            )
            self.mlp_resnet_blocks.append(block)
        self.layer_norm2 = _ln(h, ln, net.ln_eps)
        self.fc2 = nn.Linear(h, net.integrator)
        self.li_out = Leaky(torch.rand(1), torch.tensor(1.0), True, "none")
        self.fc3 = nn.Linear(net.integrator, net.d_out)
        self._state: list[Tensor] | None = None

    # -- state ----------------------------------------------------------------------------
    def reset_state(self) -> None:
        """Forget the membranes kept by ``persistent_state``."""
        self._state = None

    def _initial_state(self, batch: int, ref: Tensor) -> list[Tensor]:
        widths = [self.net.hidden] * (1 + self.net.blocks) + [self.net.integrator]
        zeros = [ref.new_zeros(batch, w) for w in widths]
        if not self.net.persistent_state or self._state is None:
            return zeros
        if self._state[0].shape[0] != batch:
            raise ValueError(f"persistent state holds batch {self._state[0].shape[0]}, "
                             f"not {batch}; call reset_state() first")
        return self._state

    # -- forward --------------------------------------------------------------------------
    @property
    def spiking_layers(self) -> list[Leaky]:
        return [self.lif_in] + [b.ffn[2] for b in self.mlp_resnet_blocks]

    def _run_lif(self, lif: Leaky, cur: Tensor, mem: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        spk_t, mem_t = [], []
        for t in range(cur.shape[1]):
            spk, mem = lif(cur[:, t], mem)
            spk_t.append(spk)
            mem_t.append(mem)
        return torch.stack(spk_t, 1), torch.stack(mem_t, 1), mem

    def trace(self, x: Tensor) -> SpinalTrace:
        """Run ``x[B, T, d_in]`` layer by layer (layer-major, as the hardware does)."""
        if x.dim() != 3 or x.shape[-1] != self.net.d_in:
            raise ValueError(f"latents must be [B, T, {self.net.d_in}], not {list(x.shape)}")
        state = self._initial_state(x.shape[0], x)
        new_state = []
        spks, mems = [], []
        spk, mem, last = self._run_lif(self.lif_in, self.fc1(self.layer_norm1(x)), state[0])
        spks.append(spk)
        mems.append(mem)
        new_state.append(last)
        y = spk
        for k, block in enumerate(self.mlp_resnet_blocks):
            ln, lin, lif = block.ffn
            spk, mem, last = self._run_lif(lif, lin(ln(y)), state[1 + k])
            spks.append(spk)
            mems.append(mem)
            new_state.append(last)
            y = y + spk if self.net.residual else spk
        _, mem_out, last = self._run_lif(self.li_out, self.fc2(self.layer_norm2(y)), state[-1])
        new_state.append(last)
        if self.net.persistent_state:
            self._state = [s.detach() for s in new_state]
        return SpinalTrace(spks, mems, mem_out, self.fc3(mem_out))

    def forward(self, x: Tensor) -> Tensor:
        return self.trace(x).actions

    # -- checkpoints ----------------------------------------------------------------------
    @classmethod
    def from_state_dict(cls, state: dict[str, Tensor], net: NetworkConfig,
                        source: str = "state_dict") -> SpinalSNN:
        """Build a model whose shapes match ``state`` and load it strictly.

        Keys may carry the upstream ``action_model.model.`` prefix (a whole-policy
        checkpoint: other tiers' keys are ignored) or none. Dimensions are inferred from the
        tensors and reconciled with ``net`` (a contradiction is an error); decay and threshold
        shapes follow :func:`conform_lif_shapes`.
        """
        state = select_spinal_keys(state, source)
        net = net.reconcile(infer_dims(state, source), source)
        model = cls(net)
        load_strict(model, conform_lif_shapes(model, state, source), source)
        return model


def conform_lif_shapes(model: SpinalSNN, state: dict[str, Tensor], source: str,
                       key_prefix: str = "") -> dict[str, Tensor]:
    """Fit ``model``'s decays and thresholds to those of ``state`` (unprefixed keys).

    Each ``beta`` and ``threshold`` of ``state`` may be ``[]``, ``[1]`` (one value for the
    layer) or ``[n]`` (one per neuron). A one-value tensor where the model holds one value is
    reshaped to the model's (upstream's) shape in the returned copy; any other shape is
    adopted by the model. Another shape is a :class:`CheckpointError` naming the key (after
    ``key_prefix``, the prefix the file's keys carry).
    """
    out = dict(state)
    for lif, _, name in _lif_names(model):
        width = model.net.integrator if lif is model.li_out else model.net.hidden
        for attr in ("beta", "threshold"):
            key = f"{name}.{attr}"
            got, ref = state.get(key), getattr(lif, attr)
            if not isinstance(got, Tensor):
                continue  # load_strict names a missing key or a non-tensor
            shape = tuple(got.shape)
            if shape not in ((), (1,), (width,)):
                raise CheckpointError(f"{source}: key '{key_prefix}{key}' has shape "
                                      f"{list(shape)}, expected [], [1] or [{width}]")
            if got.numel() == 1 and ref.numel() == 1:
                out[key] = got.reshape(ref.shape)
            elif shape != tuple(ref.shape):
                lif.reshape_(attr, shape)
    return out


def select_spinal_keys(state: dict[str, Tensor], source: str) -> dict[str, Tensor]:
    """The spinal module's tensors, without the upstream prefix."""
    if not isinstance(state, dict) or not state:
        raise CheckpointError(f"{source}: expected a non-empty state_dict (a dict of tensors)")
    prefixed = {k[len(UPSTREAM_PREFIX):]: v for k, v in state.items()
                if k.startswith(UPSTREAM_PREFIX)}
    selected = prefixed or dict(state)
    for key, value in selected.items():
        if not isinstance(value, Tensor):
            raise CheckpointError(f"{source}: key '{key}' is not a tensor")
    return selected


def infer_dims(state: dict[str, Tensor], source: str) -> dict[str, object]:
    """Network dimensions and the LayerNorm flag read off the tensors."""
    for key in ("fc1.weight", "fc2.weight", "fc3.weight"):
        if key not in state:
            raise CheckpointError(f"{source}: missing key '{key}'")
        if state[key].dim() != 2:
            raise CheckpointError(f"{source}: key '{key}' must be 2-d, not "
                                  f"{list(state[key].shape)}")
    blocks = set()
    for key in state:
        if key.startswith("mlp_resnet_blocks."):
            index = key.split(".")[1]
            if not index.isdigit():
                raise CheckpointError(f"{source}: unexpected key '{key}'")
            blocks.add(int(index))
    if blocks and blocks != set(range(len(blocks))):
        raise CheckpointError(f"{source}: mlp_resnet_blocks indices {sorted(blocks)} are not "
                              f"0..{len(blocks) - 1}")
    return {
        "d_in": int(state["fc1.weight"].shape[1]),
        "hidden": int(state["fc1.weight"].shape[0]),
        "blocks": len(blocks),
        "integrator": int(state["fc2.weight"].shape[0]),
        "d_out": int(state["fc3.weight"].shape[0]),
        "layer_norm": "layer_norm1.weight" in state,
    }


def check_tensors(source: str, state: dict[str, Tensor], expected: dict[str, Tensor], *,
                  shown: Callable[[str], str] = str, missing_note: str = "",
                  wanted: str = "expected") -> None:
    """Refuse ``state`` unless it holds exactly ``expected``'s keys, in its shapes, finite.

    Parameters
    ----------
    source : str
        The file (or module) named first in every message.
    shown : callable, optional
        The name a message gives a key (e.g. the name the checkpoint used for it).
    missing_note, wanted : str, optional
        Appended to "missing key 'K'", and the word before the wanted shape.

    Raises
    ------
    CheckpointError
        One line naming the first missing or unexpected key, wrong shape or NaN/Inf tensor.
    """
    for key in sorted(set(expected) - set(state)):
        raise CheckpointError(f"{source}: missing key '{key}'{missing_note}")
    for key in sorted(set(state) - set(expected)):
        raise CheckpointError(f"{source}: unexpected key '{shown(key)}'")
    for key, ref in expected.items():
        got = state[key]
        if tuple(got.shape) != tuple(ref.shape):
            raise CheckpointError(f"{source}: key '{shown(key)}' has shape "
                                  f"{list(got.shape)}, {wanted} {list(ref.shape)}")
        if got.is_floating_point() and not torch.isfinite(got).all():
            raise CheckpointError(f"{source}: key '{shown(key)}' holds NaN or Inf values")


def load_strict(model: nn.Module, state: dict[str, Tensor], source: str) -> None:
    """``load_state_dict(strict=True)`` with one-line errors naming the key."""
    check_tensors(source, state, model.state_dict())
    for _, mechanism, name in _lif_names(model):
        got = int(state[f"{name}.reset_mechanism_val"])
        if got != mechanism:
            raise CheckpointError(f"{source}: key '{name}.reset_mechanism_val' is {got}, "
                                  f"expected {mechanism}")
        if float(state[f"{name}.graded_spikes_factor"]) != 1.0:
            raise CheckpointError(f"{source}: key '{name}.graded_spikes_factor' must be 1.0 "
                                  f"(graded spikes are not supported)")
    model.load_state_dict(state, strict=True)


def _lif_names(model: SpinalSNN):
    yield model.lif_in, RESET_SUBTRACT, "lif_in"
    for k, block in enumerate(model.mlp_resnet_blocks):
        yield block.ffn[2], RESET_SUBTRACT, f"mlp_resnet_blocks.{k}.ffn.2"
    yield model.li_out, RESET_NONE, "li_out"


def load_state_dict_file(path: str | Path) -> dict[str, Tensor]:
    """Read a ``torch.save(state_dict)`` file (tensors only, never pickled code).

    torch's own warnings while loading (e.g. "Detected pickle protocol 3") are not shown:
    a readable file needs none, and an unreadable one is one :class:`CheckpointError` line,
    which names the pickle protocol when torch's weights-only reader cannot take it (4 and
    5: ``torch.save(..., pickle_protocol=4)``). A FIFO, device or socket is refused
    unread.
    """
    path = Path(path)
    refusal = not_seekable(path, "a checkpoint")
    if refusal:
        raise CheckpointError(refusal)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except FileNotFoundError:
            raise CheckpointError(f"{path}: no such checkpoint file") from None
        except Exception as err:  # torch raises many types for a corrupt file
            # torch's warning is the one place that names the protocol it could not read
            protocol = next((m.group(1) for w in caught
                             if (m := re.search(r"pickle protocol (\d+)", str(w.message)))
                             and int(m.group(1)) >= 4), None)
            why = (f"; pickle protocol {protocol}, which torch's weights-only loader does not "
                   f"read: save it with torch.save's default protocol" if protocol else "")
            raise CheckpointError(f"{path}: not a readable torch state_dict "
                                  f"({type(err).__name__}{why})") from None
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"],
                                                                      dict):
        state = state["state_dict"]
    return state


def build_model(net: NetworkConfig, seed: int) -> SpinalSNN:
    """A freshly initialised model (upstream initialisation) for a complete ``net``."""
    torch.manual_seed(seed)
    return SpinalSNN(net)
