"""The cortex: a vision-language backbone that returns its per-layer hidden states.

Every backbone follows one interface, :class:`Backbone`: ``backbone(images, instructions)``
with ``images [B, 3, H, W]`` float in [0, 1] and ``B`` instruction strings returns a
:class:`BackboneOutput` whose ``hidden_states`` is the Hugging Face-style stack of
``num_layers + 1`` tensors ``[B, L_tokens, hidden]`` (index 0 the embedding output, index
``i`` the output of layer ``i``), and whose ``mask [B, L_tokens]`` marks real tokens (false
on padding). The Q-Former's layer range (``"36:37"``, ``"-6:-1"``) indexes that stack.

Two implementations:

- :class:`TinyVLEncoder`, built in and CPU-sized: a ViT-style patch embedding of the image
  and a byte-level embedding of the instruction (UTF-8 bytes, no tokenizer file), joined
  into one sequence ``[image patches, text bytes]`` and run through a few pre-LN transformer
  layers. Deterministic given its seed. It stands in for the VLM until a trained one is
  used: widths and depth are configurable, the weights are random.
- :class:`QwenVLBackbone`, an adapter around a ``transformers`` Qwen2.5-VL model object
  (optional extra ``vlm``); it builds the model inputs from raw images (the Qwen2-VL patch
  layout, reimplemented in torch) and a caller-supplied tokenizer, or takes ready inputs
  from a Hugging Face processor (:meth:`QwenVLBackbone.from_inputs`).
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from spinal_hw.errors import InputError

__all__ = [
    "Backbone",
    "BackboneOutput",
    "QwenVLBackbone",
    "TinyVLConfig",
    "TinyVLEncoder",
    "qwen_patchify",
]

# CLIP normalisation constants, used by the Qwen2-VL image processor.
QWEN_IMAGE_MEAN = (0.48145466, 0.4578275, 0.40821073)
QWEN_IMAGE_STD = (0.26862954, 0.26130258, 0.27577711)


@dataclass
class BackboneOutput:
    """What a backbone returns.

    Attributes
    ----------
    hidden_states : tuple of Tensor
        ``num_layers + 1`` tensors ``[B, L_tokens, hidden]``: the embedding output, then
        every layer's output.
    mask : Tensor
        ``[B, L_tokens]`` bool, true for real tokens, false for padding.
    """

    hidden_states: tuple[Tensor, ...]
    mask: Tensor


def _check_batch(images: Tensor, instructions: Sequence[str]) -> None:
    if not isinstance(images, Tensor) or images.ndim != 4 or images.shape[1] != 3:
        shape = tuple(images.shape) if isinstance(images, Tensor) else type(images).__name__
        raise InputError(f"images must be a [B, 3, H, W] tensor, not {shape}")
    if isinstance(instructions, str) or len(instructions) != images.shape[0]:
        raise InputError(f"expected {images.shape[0]} instruction strings (one per image), "
                         f"got {instructions!r}")


class Backbone(nn.Module, abc.ABC):
    """Interface of every cortex backbone; see the module docstring.

    Inputs: ``images [B, 3, H, W]`` float in [0, 1], ``instructions``: ``B`` strings.
    Output: :class:`BackboneOutput` (``num_layers + 1`` hidden states ``[B, L, hidden]`` and
    the token mask ``[B, L]``).
    """

    hidden_size: int
    num_layers: int

    @property
    def num_hidden_states(self) -> int:
        """Length of the hidden-state stack (layers + the embedding output)."""
        return self.num_layers + 1

    @abc.abstractmethod
    def forward(self, images: Tensor, instructions: Sequence[str]) -> BackboneOutput:
        """Per-layer hidden states of one batch of (image, instruction) pairs."""


@dataclass(frozen=True)
class TinyVLConfig:
    """Sizes of the built-in :class:`TinyVLEncoder`.

    Attributes
    ----------
    hidden_size : int
        Token width.
    num_layers : int
        Transformer layers.
    num_heads : int
        Attention heads; must divide ``hidden_size``.
    image_size : int
        Images are resized to ``image_size x image_size`` (224 upstream).
    patch_size : int
        Square patch side; must divide ``image_size``.
    max_text_tokens : int
        Instruction bytes kept (longer ones are truncated).
    mlp_ratio : float
        MLP width over ``hidden_size``.
    seed : int
        Seed of the random initialisation.
    """

    hidden_size: int = 256
    num_layers: int = 4
    num_heads: int = 4
    image_size: int = 224
    patch_size: int = 16
    max_text_tokens: int = 64
    mlp_ratio: float = 4.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.hidden_size % self.num_heads:
            raise InputError(f"hidden_size {self.hidden_size} is not a multiple of num_heads "
                             f"{self.num_heads}")
        if self.image_size % self.patch_size:
            raise InputError(f"image_size {self.image_size} is not a multiple of patch_size "
                             f"{self.patch_size}")


# Byte values 0..255, then the specials.
_PAD, _BOS = 256, 257
_VOCAB = 258


def byte_tokens(instructions: Sequence[str], max_tokens: int) -> tuple[Tensor, Tensor]:
    """``(ids [B, L], mask [B, L])``: ``BOS`` then the UTF-8 bytes, right-padded."""
    rows = [[_BOS, *s.encode("utf-8")][:max_tokens] for s in instructions]
    length = max(len(r) for r in rows)
    ids = torch.full((len(rows), length), _PAD, dtype=torch.long)
    mask = torch.zeros((len(rows), length), dtype=torch.bool)
    for b, row in enumerate(rows):
        ids[b, : len(row)] = torch.tensor(row)
        mask[b, : len(row)] = True
    return ids, mask


class TinyVLEncoder(Backbone):
    """Built-in CPU vision-language encoder (random weights); see the module docstring.

    Parameters
    ----------
    config : TinyVLConfig
        Sizes and seed.

    Inputs: ``images [B, 3, H, W]`` float in [0, 1] (resized to ``image_size``),
    ``instructions``: ``B`` strings. Output: :class:`BackboneOutput` with ``num_layers + 1``
    hidden states ``[B, P + T, hidden_size]``, ``P = (image_size / patch_size)^2`` image
    tokens first, then ``T`` text tokens (the longest instruction's bytes + 1, capped at
    ``max_text_tokens``); the mask is false on the padding of shorter instructions.
    """

    def __init__(self, config: TinyVLConfig | None = None):
        super().__init__()
        self.config = cfg = config or TinyVLConfig()
        self.hidden_size = cfg.hidden_size
        self.num_layers = cfg.num_layers
        num_patches = (cfg.image_size // cfg.patch_size) ** 2
        with torch.random.fork_rng():
            torch.manual_seed(cfg.seed)
            self.patch_embed = nn.Conv2d(3, cfg.hidden_size, cfg.patch_size, cfg.patch_size)
            self.image_pos = nn.Parameter(0.02 * torch.randn(num_patches, cfg.hidden_size))
            self.text_embed = nn.Embedding(_VOCAB, cfg.hidden_size)
            self.text_pos = nn.Parameter(0.02 * torch.randn(cfg.max_text_tokens,
                                                            cfg.hidden_size))
            # segment embedding: lets attention tell image tokens from text tokens
            self.segment = nn.Parameter(0.02 * torch.randn(2, cfg.hidden_size))
            self.layers = nn.ModuleList(
                nn.TransformerEncoderLayer(cfg.hidden_size, cfg.num_heads,
                                           int(cfg.hidden_size * cfg.mlp_ratio), dropout=0.0,
                                           activation="gelu", batch_first=True,
                                           norm_first=True)
                for _ in range(cfg.num_layers))
            self.final_norm = nn.LayerNorm(cfg.hidden_size)

    def forward(self, images: Tensor, instructions: Sequence[str]) -> BackboneOutput:
        _check_batch(images, instructions)
        cfg = self.config
        x = images.to(torch.float32)
        if x.shape[-2:] != (cfg.image_size, cfg.image_size):
            x = F.interpolate(x, size=(cfg.image_size, cfg.image_size), mode="bilinear",
                              align_corners=False)
        # centre [0, 1] pixels so that a zero image is not a large constant input
        patches = self.patch_embed(2.0 * x - 1.0).flatten(2).transpose(1, 2)
        patches = patches + self.image_pos + self.segment[0]
        ids, text_mask = byte_tokens(instructions, cfg.max_text_tokens)
        ids, text_mask = ids.to(x.device), text_mask.to(x.device)
        text = self.text_embed(ids) + self.text_pos[: ids.shape[1]] + self.segment[1]
        h = torch.cat([patches, text], dim=1)
        image_mask = torch.ones(patches.shape[:2], dtype=torch.bool, device=x.device)
        mask = torch.cat([image_mask, text_mask], dim=1)
        states = [h]
        for i, layer in enumerate(self.layers):
            h = layer(h, src_key_padding_mask=~mask)
            # the last state is normalised, as a Hugging Face decoder's last hidden state is
            states.append(self.final_norm(h) if i == len(self.layers) - 1 else h)
        return BackboneOutput(tuple(states), mask)


def qwen_patchify(images: Tensor, patch_size: int = 14, merge_size: int = 2,
                  temporal_patch_size: int = 2) -> tuple[Tensor, Tensor]:
    """Qwen2-VL ``pixel_values`` and ``image_grid_thw`` from normalised images.

    The same patch order as ``transformers``' ``Qwen2VLImageProcessor`` (patches grouped
    by ``merge_size x merge_size`` windows, each image repeated ``temporal_patch_size``
    times along time), without its PIL resize.

    Parameters
    ----------
    images : Tensor
        ``[B, 3, H, W]``, already normalised; ``H`` and ``W`` multiples of
        ``patch_size * merge_size``.

    Returns
    -------
    pixel_values : Tensor
        ``[B * gh * gw, 3 * temporal_patch_size * patch_size^2]``.
    image_grid_thw : Tensor
        ``[B, 3]`` int64 rows ``(1, gh, gw)``.
    """
    b, c, height, width = images.shape
    factor = patch_size * merge_size
    if height % factor or width % factor:
        raise InputError(f"image size {height}x{width} is not a multiple of {factor}")
    gh, gw = height // patch_size, width // patch_size
    x = images.unsqueeze(1).expand(b, temporal_patch_size, c, height, width)
    x = x.reshape(b, 1, temporal_patch_size, c, gh // merge_size, merge_size, patch_size,
                  gw // merge_size, merge_size, patch_size)
    # axes: b, t, tp, c, bh, mh, ph, bw, mw, pw -> b, t, bh, bw, mh, mw, c, tp, ph, pw
    x = x.permute(0, 1, 4, 7, 5, 8, 3, 2, 6, 9)
    pixel_values = x.reshape(b * gh * gw, c * temporal_patch_size * patch_size * patch_size)
    grid = torch.tensor([[1, gh, gw]] * b, dtype=torch.long)
    return pixel_values, grid


class QwenVLBackbone(Backbone):
    """Adapter: a ``transformers`` Qwen2.5-VL model as a :class:`Backbone`.

    Parameters
    ----------
    model : transformers.Qwen2_5_VLForConditionalGeneration or Qwen2_5_VLModel
        The model object (loaded or randomly initialised by the caller; nothing is
        downloaded here).
    tokenizer : callable, optional
        ``str -> list[int]`` for the instruction text, without special tokens (for the real
        model: ``lambda s: tok.encode(s, add_special_tokens=False)``). Needed only by
        :meth:`forward`; :meth:`from_inputs` takes ready token ids.
    image_size : int
        Images are resized to ``image_size x image_size`` (224 upstream; a multiple of
        ``patch_size * spatial_merge_size``).

    Inputs of :meth:`forward`: ``images [B, 3, H, W]`` float in [0, 1], ``B`` strings; the
    prompt of each sample is ``<|vision_start|> <|image_pad|> x n <|vision_end|>
    instruction`` with ``n = (image_size / (patch_size * merge))^2``, right-padded. Output:
    :class:`BackboneOutput` with ``num_hidden_layers + 1`` states ``[B, L, hidden]``.
    """

    def __init__(self, model: nn.Module, tokenizer: Callable[[str], list[int]] | None = None,
                 image_size: int = 224):
        super().__init__()
        self.model = model
        self.tokenizer = tokenizer
        self.image_size = image_size
        cfg = model.config
        self.text_config = getattr(cfg, "text_config", cfg)
        self.vision_config = cfg.vision_config
        self.hidden_size = int(self.text_config.hidden_size)
        self.num_layers = int(self.text_config.num_hidden_layers)
        self.image_token_id = int(cfg.image_token_id)
        self.vision_start_id = int(cfg.vision_start_token_id)
        self.vision_end_id = int(cfg.vision_end_token_id)
        pad = getattr(self.text_config, "pad_token_id", None)
        self.pad_token_id = int(pad) if pad is not None else 0
        v = self.vision_config
        factor = v.patch_size * v.spatial_merge_size
        if image_size % factor:
            raise InputError(f"image_size {image_size} is not a multiple of {factor} "
                             f"(patch_size x spatial_merge_size)")

    @property
    def image_tokens(self) -> int:
        """Language-model tokens one image becomes (after the 2 x 2 patch merge)."""
        v = self.vision_config
        side = self.image_size // (v.patch_size * v.spatial_merge_size)
        return side * side

    def build_inputs(self, images: Tensor, instructions: Sequence[str]) -> dict[str, Tensor]:
        """Model inputs (``input_ids``, ``attention_mask``, ``pixel_values``,
        ``image_grid_thw``) for one batch; see the class docstring for the prompt."""
        _check_batch(images, instructions)
        if self.tokenizer is None:
            raise InputError("QwenVLBackbone needs a tokenizer for raw instructions; pass "
                             "tokenizer= or call from_inputs() with a processor's output")
        v = self.vision_config
        x = images.to(torch.float32)
        if x.shape[-2:] != (self.image_size, self.image_size):
            x = F.interpolate(x, size=(self.image_size, self.image_size), mode="bicubic",
                              align_corners=False).clamp(0, 1)
        mean = torch.tensor(QWEN_IMAGE_MEAN, device=x.device).view(1, 3, 1, 1)
        std = torch.tensor(QWEN_IMAGE_STD, device=x.device).view(1, 3, 1, 1)
        pixel_values, grid = qwen_patchify((x - mean) / std, v.patch_size,
                                           v.spatial_merge_size, v.temporal_patch_size)
        image = [self.vision_start_id, *[self.image_token_id] * self.image_tokens,
                 self.vision_end_id]
        rows = [image + list(self.tokenizer(s)) for s in instructions]
        length = max(len(r) for r in rows)
        ids = torch.full((len(rows), length), self.pad_token_id, dtype=torch.long)
        mask = torch.zeros((len(rows), length), dtype=torch.long)
        for b, row in enumerate(rows):
            ids[b, : len(row)] = torch.tensor(row, dtype=torch.long)
            mask[b, : len(row)] = 1
        return {"input_ids": ids.to(x.device), "attention_mask": mask.to(x.device),
                "pixel_values": pixel_values.to(x.device), "image_grid_thw": grid.to(x.device)}

    def from_inputs(self, input_ids: Tensor, pixel_values: Tensor, image_grid_thw: Tensor,
                    attention_mask: Tensor | None = None) -> BackboneOutput:
        """Hidden states for ready model inputs (e.g. a Hugging Face processor's output).

        Parameters
        ----------
        input_ids : Tensor
            ``[B, L]`` with ``image_token_id`` placeholders for the image tokens.
        pixel_values : Tensor
            ``[patches, 3 * temporal_patch_size * patch_size^2]``.
        image_grid_thw : Tensor
            ``[images, 3]``.
        attention_mask : Tensor, optional
            ``[B, L]``, 1 for real tokens.
        """
        if attention_mask is None:
            attention_mask = torch.ones_like(input_ids)
        out = self.model(input_ids=input_ids, attention_mask=attention_mask,
                         pixel_values=pixel_values, image_grid_thw=image_grid_thw,
                         output_hidden_states=True, return_dict=True, use_cache=False)
        return BackboneOutput(tuple(out.hidden_states), attention_mask.to(torch.bool))

    def forward(self, images: Tensor, instructions: Sequence[str]) -> BackboneOutput:
        return self.from_inputs(**self.build_inputs(images, instructions))
