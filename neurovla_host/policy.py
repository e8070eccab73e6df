"""The whole NeuroVLA policy: cortex -> Q-Former -> cerebellum -> spinal SNN.

:class:`NeuroVLAPolicy` holds the four tiers under upstream's names (REFERENCE section 2, the
``NeuroVLA`` framework module), so its state_dict keys are upstream's: ``layer_qformer.*``
(:class:`~neurovla_host.qformer.LayerwiseQFormer`), ``edit_model.*``
(:class:`~neurovla_host.cerebellum.GRU_GatedFiLModulator`) and ``action_model.model.*`` (the
spinal :class:`~quantize.spinal.SpinalSNN`), so the spinal part of a policy checkpoint
quantises as it is (``spinal-hw quantize POLICY.pt``). The cortex is ``qwen_vl_interface.*``
when it is the Qwen2.5-VL adapter (:class:`~neurovla_host.cortex.QwenVLBackbone`, whose
``model`` gives upstream's ``qwen_vl_interface.model.*``) and ``backbone.*`` for the built-in
:class:`~neurovla_host.cortex.TinyVLEncoder` (or another backbone), which is not Qwen.

:func:`load_policy` reads upstream's names and, through :data:`LEGACY_KEYS`, the names of
checkpoints the project wrote before it used upstream's.

Sizes come from one :class:`~spinal_hw.config.Config`: ``network`` for the spinal SNN
(whose ``timesteps`` and ``d_in`` are the Q-Former's query count and width) and ``policy``
for the host tiers.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import torch
from torch import Tensor, nn

from quantize.spinal import (
    UPSTREAM_PREFIX,
    SpinalSNN,
    check_tensors,
    conform_lif_shapes,
    load_state_dict_file,
)
from spinal_hw.config import Config
from spinal_hw.errors import CheckpointError, ConfigError, InputError
from spinal_hw.fsutil import atomic_save

from .cerebellum import GRU_GatedFiLModulator, Refinement, StateWriteBack, refine
from .cortex import Backbone, QwenVLBackbone, TinyVLConfig, TinyVLEncoder
from .qformer import LayerwiseQFormer

__all__ = ["LEGACY_KEYS", "QWEN_PREFIX", "NeuroVLAPolicy", "build_policy", "load_policy",
           "save_policy", "upstream_key"]

QWEN_PREFIX = "qwen_vl_interface."

#: The one map from the key names of the project's older policy checkpoints (e.g. the
#: committed ``spinal_hw/policies/compact.pt``) to upstream's: old prefix -> upstream prefix. The
#: spinal SNN (``action_model.model.``) and the built-in cortex (``backbone.``) kept theirs.
LEGACY_KEYS: dict[str, str] = {
    "qformer.": "layer_qformer.",
    "cerebellum.gru.": "edit_model.robot_state_encoder.",
    "cerebellum.action_proj.": "edit_model.action_pre_projector.",
    "cerebellum.state_proj.": "edit_model.robot_state_pre_projector.",
    "cerebellum.gate.": "edit_model.gate_projector.0.",
    "cerebellum.gamma_head.": "edit_model.gamma_projector.",
    "cerebellum.beta_head.": "edit_model.beta_projector.",
}


def upstream_key(key: str) -> str:
    """``key`` under upstream's names (:data:`LEGACY_KEYS`); other keys are returned as is."""
    for old, new in LEGACY_KEYS.items():
        if key.startswith(old):
            return new + key[len(old):]
    return key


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
    backbone : Backbone, optional
        The cortex; default the built-in encoder sized by ``config.policy``. A
        :class:`~neurovla_host.cortex.QwenVLBackbone` is held as ``qwen_vl_interface``, any
        other as ``backbone``; the Q-Former reads its width and hidden-state count.

    Use :meth:`cortex` every few control steps (tokens ``[B, K, d_in]``) and :meth:`act`
    every step (the refinement of those tokens against the state history).
    """

    def __init__(self, config: Config, backbone: Backbone | None = None):
        super().__init__()
        net, pol = config.network, config.policy
        if not net.complete:
            raise ConfigError("section 'network' must give d_in, hidden, blocks, integrator "
                              "and d_out to build a policy")
        self.config = config
        if backbone is None:
            backbone = TinyVLEncoder(TinyVLConfig(
                hidden_size=pol.cortex_hidden, num_layers=pol.cortex_layers,
                num_heads=pol.cortex_heads, image_size=pol.image_size,
                patch_size=pol.patch_size, max_text_tokens=pol.max_text_tokens,
                seed=pol.seed))
        if isinstance(backbone, QwenVLBackbone):
            self.qwen_vl_interface = backbone
        else:
            self.backbone = backbone
        try:
            self.layer_qformer = LayerwiseQFormer(
                vlm_hidden=backbone.hidden_size, width=net.d_in, num_queries=net.timesteps,
                layers=pol.qformer_layers, num_hidden_states=backbone.num_hidden_states,
                heads=pol.qformer_heads, dropout=0.0, seed=pol.seed + 1)
        except InputError as err:
            # "layer range '5:2' selects no layer of 3 hidden states" named no key: the
            # range is the config's, checked against this backbone's stack.
            raise ConfigError(f"policy.qformer_layers: {err}") from None
        self.edit_model = GRU_GatedFiLModulator(
            d_state=pol.state_dim, width=net.d_in, gru_hidden=pol.gru_hidden,
            gru_layers=pol.gru_layers, fuse=pol.fuse, head=pol.head, seed=pol.seed + 2)
        with torch.random.fork_rng():
            torch.manual_seed(pol.seed + 3)
            self.action_model = _ActionModel(SpinalSNN(net))

    @property
    def vlm(self) -> Backbone:
        """The cortex backbone, whichever name it is held under."""
        return self.qwen_vl_interface if self.uses_qwen else self.backbone

    @property
    def uses_qwen(self) -> bool:
        """Whether the cortex is the Qwen2.5-VL adapter (keys ``qwen_vl_interface.*``)."""
        return "qwen_vl_interface" in self._modules

    @property
    def spinal(self) -> SpinalSNN:
        """The spinal SNN (the part the accelerator runs)."""
        return self.action_model.model

    def cortex(self, images: Tensor, instructions: Sequence[str]) -> Tensor:
        """Q-Former tokens ``[B, K, d_in]`` for images ``[B, 3, H, W]`` in [0, 1]."""
        out = self.vlm(images, instructions)
        return self.layer_qformer(out.hidden_states, out.mask)

    def act(self, tokens: Tensor, state_history: Tensor,
            spinal: Callable[[Tensor], Tensor] | None = None,
            write_back: Callable[[Tensor, Tensor], Tensor] | None = None) -> Refinement:
        """The cerebellum's refinement passes; ``spinal`` replaces the float SNN (an
        accelerator backend with the same signature)."""
        return refine(self.edit_model, spinal or self.spinal, tokens, state_history,
                      self.config.policy.passes, write_back or StateWriteBack())


def build_policy(config: Config, backbone: Backbone | None = None) -> NeuroVLAPolicy:
    """A freshly initialised policy (seeded by ``policy.seed``)."""
    return NeuroVLAPolicy(config, backbone).eval()


def save_policy(policy: NeuroVLAPolicy, path: str | Path) -> None:
    """``torch.save`` of the state_dict (upstream's names), atomically
    (:func:`spinal_hw.fsutil.atomic_save`)."""
    state = policy.state_dict()
    atomic_save(path, lambda f: torch.save(state, f))


def load_policy(path: str | Path, config: Config,
                backbone: Backbone | None = None) -> NeuroVLAPolicy:
    """Load a policy checkpoint strictly into ``NeuroVLAPolicy(config, backbone)``.

    Keys are upstream's (``layer_qformer.*``, ``edit_model.*``, ``action_model.model.*``,
    ``qwen_vl_interface.*``) or the project's older names (:data:`LEGACY_KEYS`); the spinal
    SNN's decays and thresholds may take any shape
    :func:`~quantize.spinal.conform_lif_shapes` accepts. ``qwen_vl_interface.*`` tensors
    load into a :class:`~neurovla_host.cortex.QwenVLBackbone`; with another cortex they are
    skipped, with one warning, and a cortex whose own keys the file lacks keeps its seeded
    weights. A missing, unexpected or misshapen key is a one-line :class:`CheckpointError`
    naming the file and the key as the file holds it.
    """
    state = load_state_dict_file(path)
    if not isinstance(state, dict) or not state:
        raise CheckpointError(f"{path}: expected a non-empty state_dict (a dict of tensors)")
    policy = NeuroVLAPolicy(config, backbone)
    named: dict[str, str] = {}  # upstream key -> the key as the file holds it
    for key in state:
        new = upstream_key(key)
        if new in named:
            raise CheckpointError(f"{path}: keys '{named[new]}' and '{key}' name the same "
                                  f"tensor (an older and an upstream name)")
        named[new] = key
    tensors = {new: state[key] for new, key in named.items()}
    skip_cortex = False
    if not policy.uses_qwen:
        vlm = [k for k in tensors if k.startswith(QWEN_PREFIX)]
        if vlm:
            for k in vlm:
                del tensors[k]
            skip_cortex = not any(k.startswith("backbone.") for k in tensors)
            cortex = ("the built-in encoder" if isinstance(policy.vlm, TinyVLEncoder)
                      else type(policy.vlm).__name__)
            warnings.warn(f"{path}: skipped {len(vlm)} '{QWEN_PREFIX}*' tensors (upstream's "
                          f"Qwen2.5-VL): this policy's cortex is {cortex}"
                          + (", which keeps its seeded weights" if skip_cortex else ""),
                          stacklevel=2)
    for new, got in tensors.items():
        if not isinstance(got, Tensor):
            raise CheckpointError(f"{path}: key '{named[new]}' is not a tensor")
    spinal = {k[len(UPSTREAM_PREFIX):]: v for k, v in tensors.items()
              if k.startswith(UPSTREAM_PREFIX)}
    conformed = conform_lif_shapes(policy.spinal, spinal, str(path), UPSTREAM_PREFIX)
    tensors.update({UPSTREAM_PREFIX + k: v for k, v in conformed.items()})
    expected = policy.state_dict()
    if skip_cortex:
        tensors.update({k: v for k, v in expected.items() if k.startswith("backbone.")})
    check_tensors(str(path), tensors, expected, shown=lambda key: named.get(key, key),
                  missing_note=" (a policy checkpoint of `spinal-hw init --policy`, "
                               "`spinal-hw train` or upstream)",
                  wanted="the config needs")
    policy.load_state_dict(tensors, strict=True)
    return policy.eval()
