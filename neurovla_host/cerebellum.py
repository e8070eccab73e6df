"""The cerebellum: a GRU over the robot-state history that FiLM-modulates the cortex tokens.

``GRU_GatedFiLModulator`` (REFERENCE section 2, about 0.98 M parameters at the upstream
widths)::

    state_history [B, H, d_state] --robot_state_encoder (GRU, 2 layers)--> last output g
    tokens x [B, K, width]
    a = action_pre_projector(mean_K(x))           LN(width) -> Linear(width, fuse) -> ReLU
    s = robot_state_pre_projector(g)              LN(gru_hidden) -> Linear(gru_hidden, fuse)
                                                  -> ReLU
    gate = gate_projector(s)                      Linear(fuse, fuse) -> Sigmoid
    fused = concat(a * gate, s)                   [B, 2 fuse]
    gamma = gamma_projector(fused), beta = beta_projector(fused)
                                                  LN(2 fuse) -> Linear(2 fuse, head) -> ReLU
                                                  -> Linear(head, width)
    out = x * (1 + gamma[:, None]) + beta[:, None]          [B, K, width]

Submodule names and ``nn.Sequential`` indices are upstream's, so its state_dict (under
``edit_model.`` in a whole-policy checkpoint) loads strictly: ``robot_state_encoder.
{weight,bias}_{ih,hh}_l{0,1}``, ``action_pre_projector.{0: LN, 1: Linear}``,
``robot_state_pre_projector.{0: LN, 1: Linear}``, ``gate_projector.0`` (Linear),
``gamma_projector.{0: LN, 1: Linear, 3: Linear}``, ``beta_projector`` (same layout).
The project's older names are mapped in :data:`neurovla_host.policy.LEGACY_KEYS`.

:func:`refine` runs the iterative refinement: the tokens are modulated and sent through
the spinal module, the predicted actions are written back into the state history by a
:class:`StateWriteBack` rule, and a second pass starts from the original tokens with the
updated history.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from spinal_hw.errors import InputError

__all__ = ["GRU_GatedFiLModulator", "Refinement", "StateWriteBack", "refine"]


def _film_projector(fused: int, head: int, width: int) -> nn.Sequential:
    return nn.Sequential(nn.LayerNorm(fused), nn.Linear(fused, head), nn.ReLU(),
                         nn.Linear(head, width))


def _pre_projector(width: int, fuse: int) -> nn.Sequential:
    return nn.Sequential(nn.LayerNorm(width), nn.Linear(width, fuse), nn.ReLU())


class GRU_GatedFiLModulator(nn.Module):  # upstream class name, kept for checkpoints
    """State-conditioned, gated FiLM of the Q-Former tokens; see the module docstring.

    Parameters
    ----------
    d_state : int
        Robot-state width (8 on LIBERO: eef position 3, axis-angle 3, gripper 2).
    width : int
        Token width (768).
    gru_hidden : int
        GRU hidden width (64).
    gru_layers : int
        GRU layers (2).
    fuse : int
        Width of the action and state paths (256); the fused vector is ``2 * fuse``.
    head : int
        Hidden width of the gamma and beta heads (256).
    seed : int or None
        Initialise from this seed without touching the global RNG.

    Inputs: ``tokens [B, K, width]``, ``state_history [B, H, d_state]`` (oldest first, not
    normalised). Output: modulated tokens ``[B, K, width]``.
    """

    def __init__(self, d_state: int = 8, width: int = 768, gru_hidden: int = 64,
                 gru_layers: int = 2, fuse: int = 256, head: int = 256,
                 seed: int | None = None):
        super().__init__()
        self.d_state, self.width = d_state, width
        with torch.random.fork_rng(enabled=seed is not None):
            if seed is not None:
                torch.manual_seed(seed)
            # creation order as before the renaming, so that a seed gives the same weights
            self.robot_state_encoder = nn.GRU(d_state, gru_hidden, num_layers=gru_layers,
                                              batch_first=True)
            self.action_pre_projector = _pre_projector(width, fuse)
            self.robot_state_pre_projector = _pre_projector(gru_hidden, fuse)
            self.gate_projector = nn.Sequential(nn.Linear(fuse, fuse), nn.Sigmoid())
            self.gamma_projector = _film_projector(2 * fuse, head, width)
            self.beta_projector = _film_projector(2 * fuse, head, width)

    def film(self, tokens: Tensor, state_history: Tensor) -> tuple[Tensor, Tensor]:
        """``(gamma, beta)``, each ``[B, width]``, for one batch."""
        if tokens.ndim != 3 or tokens.shape[-1] != self.width:
            raise InputError(f"tokens must be [B, K, {self.width}], not {tuple(tokens.shape)}")
        if (state_history.ndim != 3 or state_history.shape[-1] != self.d_state
                or state_history.shape[0] != tokens.shape[0]):
            raise InputError(f"state history must be [{tokens.shape[0]}, H, {self.d_state}], "
                             f"not {tuple(state_history.shape)}")
        out, _ = self.robot_state_encoder(state_history.to(tokens.dtype))
        s = self.robot_state_pre_projector(out[:, -1])
        a = self.action_pre_projector(tokens.mean(dim=1))
        fused = torch.cat([a * self.gate_projector(s), s], dim=-1)
        return self.gamma_projector(fused), self.beta_projector(fused)

    def forward(self, tokens: Tensor, state_history: Tensor) -> Tensor:
        gamma, beta = self.film(tokens, state_history)
        return tokens * (1 + gamma.unsqueeze(1)) + beta.unsqueeze(1)


@dataclass(frozen=True)
class StateWriteBack:
    """How predicted actions become robot states in the history between refinement passes.

    The ``K`` actions of a pass are taken as executed one after another from the newest
    state ``s_0 = history[:, -1]``: ``s_k = s_{k-1}`` except ``s_k[state_dims[j]] =
    s_{k-1}[state_dims[j]] + scale[j] * a_k[action_dims[j]]`` (a delta action integrated into
    the state it changes; axis-angle deltas are added componentwise, the small-step
    approximation). State entries named in no pair (the gripper finger positions, whose map
    from the open/close command is not linear) keep the newest recorded value. The history
    then rolls: the oldest ``K`` entries are dropped and ``s_1 .. s_K`` appended, so it keeps
    length ``H`` (if ``K >= H`` it becomes the last ``H`` predicted states).

    Attributes
    ----------
    state_dims, action_dims : tuple of int
        Paired indices; default: state ``0..5`` (eef position, axis-angle) += action
        ``0..5`` (delta eef position, delta rotation), the LIBERO layout.
    scale : tuple of float or None
        Per-pair factor from the action's units to the state's (e.g. the un-normalisation of
        q99-normalised actions); ``None``: 1.
    """

    state_dims: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    action_dims: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    scale: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if len(self.state_dims) != len(self.action_dims):
            raise InputError(f"state_dims {self.state_dims} and action_dims "
                             f"{self.action_dims} must pair up (same length)")
        if self.scale is not None and len(self.scale) != len(self.state_dims):
            raise InputError(f"scale needs {len(self.state_dims)} entries, not "
                             f"{len(self.scale)}")

    def predicted_states(self, last_state: Tensor, actions: Tensor) -> Tensor:
        """``[B, K, d_state]`` states after each of the ``K`` actions ``[B, K, d_action]``."""
        _check_pairs(self.state_dims, last_state.shape[-1], "state")
        _check_pairs(self.action_dims, actions.shape[-1], "action")
        k = actions.shape[1]
        states = last_state.unsqueeze(1).expand(-1, k, -1).clone()
        scale = torch.ones(len(self.state_dims), dtype=actions.dtype, device=actions.device)
        if self.scale is not None:
            scale = torch.tensor(self.scale, dtype=actions.dtype, device=actions.device)
        deltas = actions[..., list(self.action_dims)] * scale
        states[..., list(self.state_dims)] += torch.cumsum(deltas, dim=1).to(states.dtype)
        return states

    def __call__(self, history: Tensor, actions: Tensor) -> Tensor:
        """The rolled history ``[B, H, d_state]`` with the predicted states appended."""
        h = history.shape[1]
        new = self.predicted_states(history[:, -1], actions)
        return torch.cat([history, new], dim=1)[:, -h:]


@dataclass
class Refinement:
    """Result of :func:`refine`.

    Attributes
    ----------
    actions : list of Tensor
        Each pass's actions ``[B, K, d_action]``; the last is the policy's output.
    histories : list of Tensor
        The state history each pass was conditioned on ``[B, H, d_state]``.
    tokens : list of Tensor
        Each pass's modulated tokens ``[B, K, width]`` (the spinal module's input).
    """

    actions: list[Tensor]
    histories: list[Tensor]
    tokens: list[Tensor]

    @property
    def all_actions(self) -> Tensor:
        """``[B, passes * K, d_action]``: the concatenation the upstream L1 loss is taken on."""
        return torch.cat(self.actions, dim=1)


def refine(cerebellum: GRU_GatedFiLModulator, spinal: Callable[[Tensor], Tensor],
           tokens: Tensor, state_history: Tensor, passes: int = 2,
           write_back: StateWriteBack | Callable[[Tensor, Tensor], Tensor] | None = None
           ) -> Refinement:
    """Iterative refinement: modulate, act, write the actions back, repeat.

    Parameters
    ----------
    cerebellum : GRU_GatedFiLModulator
    spinal : callable
        ``tokens [B, K, width] -> actions [B, K, d_action]`` (the spinal SNN, or any
        backend wrapped to that signature).
    tokens : Tensor
        Q-Former tokens ``[B, K, width]``; every pass modulates these same tokens.
    state_history : Tensor
        ``[B, H, d_state]``, oldest first.
    passes : int
        Number of passes (2 upstream).
    write_back : StateWriteBack or callable, optional
        ``(history, actions) -> history`` between passes; default :class:`StateWriteBack`.

    Returns
    -------
    Refinement
    """
    if passes < 1:
        raise InputError(f"refinement needs at least one pass, not {passes}")
    write_back = write_back or StateWriteBack()
    history = state_history
    result = Refinement([], [], [])
    for p in range(passes):
        modulated = cerebellum(tokens, history)
        actions = spinal(modulated)
        result.tokens.append(modulated)
        result.histories.append(history)
        result.actions.append(actions)
        if p + 1 < passes:
            history = write_back(history, actions)
    return result


def _check_pairs(pairs: Sequence[int], width: int, what: str) -> None:
    bad = [i for i in pairs if not 0 <= i < width]
    if bad:
        raise InputError(f"{what} index {bad[0]} is outside 0..{width - 1}")
