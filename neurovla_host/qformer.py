"""The layer-wise Q-Former between the cortex (VLM) and the cerebellum.

``K`` learnable query tokens read the VLM's hidden states layer by layer: one pre-LN
cross-attention block per selected layer, in layer order, each refining the same queries
(REFERENCE section 2)::

    hidden_states[i] [B, L, vlm_hidden] --proj--> [B, L, width]        (one shared Linear)
    q = query_tokens [K, width], broadcast to [B, K, width]
    for each selected layer i, block b:
        q = q + cross_attn(norm1(q), h_i, h_i)          (8 heads; keys/values not normalised)
        q = q + dropout(mlp(norm2(q)))                   (Linear, GELU, Linear; ratio 4)
    -> tokens [B, K, width]

Parameter names follow the upstream ``LayerwiseQFormer`` so that its state_dict loads
strictly: ``proj.{weight,bias}``, ``query_tokens`` ``[K, width]``,
``layers.N.norm1.*``, ``layers.N.cross_attn.{in_proj_weight,in_proj_bias,out_proj.*}``
(``nn.MultiheadAttention``), ``layers.N.norm2.*``, ``layers.N.mlp.{0,2}.*``.

Divergence from upstream: upstream passes its ``encoder_attention_mask`` (1 = keep) to
``key_padding_mask`` (True = ignore); here the mask is inverted first, so padding is
ignored and real tokens are attended to.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from spinal_hw.errors import InputError

__all__ = ["CrossAttentionBlock", "LayerwiseQFormer", "parse_layer_range", "select_layers"]


def parse_layer_range(spec: str | slice, num_hidden_states: int) -> list[int]:
    """Indices selected by a python-slice string such as ``"36:37"`` or ``"-6:-1"``.

    Parameters
    ----------
    spec : str or slice
        ``"start:stop"`` or ``"start:stop:step"`` (empty parts allowed, negative indices
        count from the end), a single index ``"-1"``, or a ``slice``.
    num_hidden_states : int
        Length of the backbone's hidden-state stack (layers + 1 for the embedding output,
        the Hugging Face convention: 37 for Qwen2.5-VL-3B).

    Returns
    -------
    list of int
        Non-negative indices into the stack, in order.

    Raises
    ------
    InputError
        A malformed spec, or one that selects no layer.
    """
    if isinstance(spec, slice):
        sl = spec
    else:
        text = str(spec).strip()
        parts = text.split(":")
        try:
            if len(parts) == 1:
                index = int(parts[0])
                sl = slice(index, index + 1 if index != -1 else None)
            elif len(parts) in (2, 3):
                sl = slice(*(int(p) if p.strip() else None for p in parts))
            else:
                raise ValueError
        except ValueError:
            raise InputError(f"layer range {spec!r} is not a python slice like '36:37' or "
                             f"'-6:-1'") from None
    indices = list(range(num_hidden_states))[sl]
    if not indices:
        raise InputError(f"layer range {spec!r} selects no layer of {num_hidden_states} "
                         f"hidden states")
    return indices


def select_layers(hidden_states: Sequence[Tensor], spec: str | slice) -> list[Tensor]:
    """The hidden states that ``spec`` selects (see :func:`parse_layer_range`)."""
    return [hidden_states[i] for i in parse_layer_range(spec, len(hidden_states))]


class CrossAttentionBlock(nn.Module):
    """Pre-LN cross-attention of the queries on one layer's tokens, then an MLP.

    Parameters
    ----------
    width : int
        Token width ``D`` of queries, keys and values.
    heads : int
        Attention heads (8 upstream); must divide ``width``.
    mlp_ratio : float
        Hidden width of the MLP over ``width`` (4 upstream).
    dropout : float
        Attention and MLP-output dropout (0.1 upstream; inactive in ``eval()``).

    Inputs: ``query [B, K, D]``, ``memory [B, L, D]``, optional ``mask [B, L]`` (true or 1 =
    a real token). Output: ``[B, K, D]``.
    """

    def __init__(self, width: int, heads: int = 8, mlp_ratio: float = 4.0,
                 dropout: float = 0.1):
        super().__init__()
        self.norm1 = nn.LayerNorm(width)
        self.cross_attn = nn.MultiheadAttention(width, heads, dropout=dropout, batch_first=True)
        self.norm2 = nn.LayerNorm(width)
        hidden = int(width * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(width, hidden), nn.GELU(), nn.Linear(hidden, width))
        self.dropout = nn.Dropout(dropout)

    def forward(self, query: Tensor, memory: Tensor, mask: Tensor | None = None) -> Tensor:
        padding = None if mask is None else ~mask.to(torch.bool)
        attended, _ = self.cross_attn(self.norm1(query), memory, memory,
                                      key_padding_mask=padding, need_weights=False)
        query = query + attended
        return query + self.dropout(self.mlp(self.norm2(query)))


class LayerwiseQFormer(nn.Module):
    """``K`` learnable queries cross-attending to selected VLM layers; see the module docstring.

    Parameters
    ----------
    vlm_hidden : int
        Width of the backbone's hidden states (2048 for Qwen2.5-VL-3B).
    width : int
        Query and output token width (768 upstream: the spinal module's ``d_in``).
    num_queries : int
        ``K``, the number of output tokens (4 on LIBERO: the spinal time steps).
    layers : str or slice
        Which hidden states to read, python-slice style over the stack (``"36:37"``: the
        last layer of a 36-layer VLM; ``"-6:-1"``).
    num_hidden_states : int
        Length of the stack the backbone returns (layers + 1).
    heads, mlp_ratio, dropout
        Of every :class:`CrossAttentionBlock`.
    seed : int or None
        Initialise the parameters from this seed without touching the global RNG.

    Inputs: ``hidden_states``, a sequence of ``num_hidden_states`` tensors ``[B, L,
    vlm_hidden]`` (or exactly the selected ones), optional ``mask [B, L]`` (1 = real token).
    Output: ``[B, K, width]``.
    """

    def __init__(self, vlm_hidden: int = 2048, width: int = 768, num_queries: int = 4,
                 layers: str | slice = "36:37", num_hidden_states: int = 37, heads: int = 8,
                 mlp_ratio: float = 4.0, dropout: float = 0.1, seed: int | None = None):
        super().__init__()
        self.layer_indices = parse_layer_range(layers, num_hidden_states)
        self.layer_spec = layers
        self.num_hidden_states = num_hidden_states
        with torch.random.fork_rng(enabled=seed is not None):
            if seed is not None:
                torch.manual_seed(seed)
            self.proj = nn.Linear(vlm_hidden, width)
            # randn like upstream: unit-scale queries are what its checkpoints were trained from
            self.query_tokens = nn.Parameter(torch.randn(num_queries, width))
            self.layers = nn.ModuleList(CrossAttentionBlock(width, heads, mlp_ratio, dropout)
                                        for _ in self.layer_indices)

    def forward(self, hidden_states: Sequence[Tensor], mask: Tensor | None = None) -> Tensor:
        n = len(hidden_states)
        if n == self.num_hidden_states:
            chosen = [hidden_states[i] for i in self.layer_indices]
        elif n == len(self.layer_indices):
            chosen = list(hidden_states)
        else:
            raise InputError(
                f"Q-Former expects {self.num_hidden_states} hidden states (or the "
                f"{len(self.layer_indices)} selected by {self.layer_spec!r}), got {n}")
        query = self.query_tokens.unsqueeze(0).expand(chosen[0].shape[0], -1, -1)
        for block, h in zip(self.layers, chosen, strict=True):
            query = block(query, self.proj(h), mask)
        return query
