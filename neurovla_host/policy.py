"""The whole NeuroVLA policy: cortex -> Q-Former -> cerebellum -> spinal SNN.

:class:`NeuroVLAPolicy` holds the four tiers under the names its state_dict keys carry:
``backbone.*`` (the built-in :class:`~neurovla_host.cortex.TinyVLEncoder`), ``qformer.*``
(:class:`~neurovla_host.qformer.LayerwiseQFormer`), ``cerebellum.*``
(:class:`~neurovla_host.cerebellum.GRU_GatedFiLModulator`) and ``action_model.model.*``
(the spinal :class:`~neurovla_host.spinal.SpinalSNN`, upstream's prefix), so the spinal
part of a policy checkpoint quantises as it is (``spinal-hw quantize POLICY.pt``).

Sizes come from one :class:`~spinal_hw.config.Config`: ``network`` for the spinal SNN
(whose ``timesteps`` and ``d_in`` are the Q-Former's query count and width) and ``policy``
for the host tiers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import torch
from torch import Tensor, nn

from spinal_hw.config import Config
from spinal_hw.errors import CheckpointError, ConfigError

from .cerebellum import GRU_GatedFiLModulator, Refinement, StateWriteBack, refine
from .cortex import TinyVLConfig, TinyVLEncoder
from .qformer import LayerwiseQFormer
from .spinal import SpinalSNN, load_state_dict_file

__all__ = ["NeuroVLAPolicy", "build_policy", "load_policy", "save_policy"]


class _ActionModel(nn.Module):
    """Holds the spinal SNN as ``model``, so that its keys carry upstream's prefix."""

    def __init__(self, model: SpinalSNN):
        super().__init__()
        self.model = model


class NeuroVLAPolicy(nn.Module):
    """Cortex, Q-Former, cerebellum and spinal SNN of one config; see the module docstring.

    Parameters
    ----------
    config : Config
        ``network`` must be complete (every dimension given).

    Use :meth:`cortex` every few control steps (tokens ``[B, K, d_in]``) and :meth:`act`
    every step (the refinement of those tokens against the state history).
    """

    def __init__(self, config: Config):
        super().__init__()
        net, pol = config.network, config.policy
        if not net.complete:
            raise ConfigError("section 'network' must give d_in, hidden, blocks, integrator "
                              "and d_out to build a policy")
        self.config = config
        self.backbone = TinyVLEncoder(TinyVLConfig(
            hidden_size=pol.cortex_hidden, num_layers=pol.cortex_layers,
            num_heads=pol.cortex_heads, image_size=pol.image_size, patch_size=pol.patch_size,
            max_text_tokens=pol.max_text_tokens, seed=pol.seed))
        self.qformer = LayerwiseQFormer(
            vlm_hidden=pol.cortex_hidden, width=net.d_in, num_queries=net.timesteps,
            layers=pol.qformer_layers, num_hidden_states=pol.cortex_layers + 1,
            heads=pol.qformer_heads, dropout=0.0, seed=pol.seed + 1)
        self.cerebellum = GRU_GatedFiLModulator(
            d_state=pol.state_dim, width=net.d_in, gru_hidden=pol.gru_hidden,
            gru_layers=pol.gru_layers, fuse=pol.fuse, head=pol.head, seed=pol.seed + 2)
        with torch.random.fork_rng():
            torch.manual_seed(pol.seed + 3)
            self.action_model = _ActionModel(SpinalSNN(net))

    @property
    def spinal(self) -> SpinalSNN:
        """The spinal SNN (the part the accelerator runs)."""
        return self.action_model.model

    def cortex(self, images: Tensor, instructions: Sequence[str]) -> Tensor:
        """Q-Former tokens ``[B, K, d_in]`` for images ``[B, 3, H, W]`` in [0, 1]."""
        out = self.backbone(images, instructions)
        return self.qformer(out.hidden_states, out.mask)

    def act(self, tokens: Tensor, state_history: Tensor,
            spinal: Callable[[Tensor], Tensor] | None = None,
            write_back: Callable[[Tensor, Tensor], Tensor] | None = None) -> Refinement:
        """The cerebellum's refinement passes; ``spinal`` replaces the float SNN (an
        accelerator backend with the same signature)."""
        return refine(self.cerebellum, spinal or self.spinal, tokens, state_history,
                      self.config.policy.passes, write_back or StateWriteBack())


def build_policy(config: Config) -> NeuroVLAPolicy:
    """A freshly initialised policy (seeded by ``policy.seed``)."""
    return NeuroVLAPolicy(config).eval()


def save_policy(policy: NeuroVLAPolicy, path: str | Path) -> None:
    """``torch.save`` of the state_dict, through a temporary file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(policy.state_dict(), tmp)
    tmp.replace(path)


def load_policy(path: str | Path, config: Config) -> NeuroVLAPolicy:
    """Load a policy checkpoint strictly: a missing, unexpected or misshapen key is a
    one-line :class:`CheckpointError` naming the file and the key."""
    state = load_state_dict_file(path)
    policy = NeuroVLAPolicy(config)
    expected = policy.state_dict()
    for key in sorted(set(expected) - set(state)):
        raise CheckpointError(f"{path}: missing key '{key}' (a policy checkpoint of "
                              f"`spinal-hw init --policy` or `spinal-hw train`)")
    for key in sorted(set(state) - set(expected)):
        raise CheckpointError(f"{path}: unexpected key '{key}'")
    for key, ref in expected.items():
        got = state[key]
        if not isinstance(got, Tensor):
            raise CheckpointError(f"{path}: key '{key}' is not a tensor")
        if tuple(got.shape) != tuple(ref.shape):
            raise CheckpointError(f"{path}: key '{key}' has shape {list(got.shape)}, the "
                                  f"config needs {list(ref.shape)}")
        if got.is_floating_point() and not torch.isfinite(got).all():
            raise CheckpointError(f"{path}: key '{key}' holds NaN or Inf values")
    policy.load_state_dict(state, strict=True)
    return policy.eval()
