"""Cortex backbones: the built-in encoder and the Qwen2.5-VL adapter (tiny local config)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from transformers import Qwen2_5_VLConfig, Qwen2_5_VLForConditionalGeneration
from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import Qwen2VLImageProcessorPil

from neurovla_host.cortex import (
    Backbone,
    QwenVLBackbone,
    TinyVLConfig,
    TinyVLEncoder,
    qwen_patchify,
)
from neurovla_host.qformer import LayerwiseQFormer
from spinal_hw.errors import InputError

TINY = TinyVLConfig(hidden_size=32, num_layers=2, num_heads=4, image_size=32, patch_size=8,
                    max_text_tokens=24, seed=0)
# Qwen special token ids, placed above the byte range of the byte tokenizer used here
IMAGE, VIDEO, START, END = 290, 291, 292, 293


def images(b, size=32, seed=0):
    return torch.rand(b, 3, size, size, generator=torch.Generator().manual_seed(seed))


def test_builtin_encoder_returns_the_layer_stack_and_token_mask():
    enc = TinyVLEncoder(TINY).eval()
    assert isinstance(enc, Backbone) and enc.num_hidden_states == 3
    out = enc(images(2), ["pick", "place the cup"])
    assert len(out.hidden_states) == 3
    # 16 patches, then BOS + the longest instruction's 13 bytes
    assert all(h.shape == (2, 16 + 14, 32) for h in out.hidden_states)
    assert out.mask.dtype == torch.bool and out.mask.shape == (2, 30)
    assert out.mask[0].sum() == 16 + 5 and out.mask[1].all()
    # other image sizes are resized to image_size
    assert enc(images(1, size=40), ["x"]).hidden_states[-1].shape == (1, 18, 32)


def test_builtin_encoder_is_deterministic_given_its_seed():
    rng = torch.random.get_rng_state()
    a, b = TinyVLEncoder(TINY).eval(), TinyVLEncoder(TINY).eval()
    c = TinyVLEncoder(TinyVLConfig(**{**TINY.__dict__, "seed": 1})).eval()
    assert torch.equal(torch.random.get_rng_state(), rng)
    x, text = images(2), ["a", "bb"]
    for ha, hb in zip(a(x, text).hidden_states, b(x, text).hidden_states, strict=True):
        assert torch.equal(ha, hb)
    assert not torch.allclose(a(x, text).hidden_states[-1], c(x, text).hidden_states[-1])


def test_builtin_encoder_sees_image_and_text_and_ignores_padding():
    enc = TinyVLEncoder(TINY).eval()
    x = images(2)
    base = enc(x, ["open the drawer", "go"]).hidden_states[-1]
    alone = enc(x[1:], ["go"]).hidden_states[-1]
    torch.testing.assert_close(base[1, : 16 + 3], alone[0], atol=1e-5, rtol=1e-5)
    other_text = enc(x, ["close the drawer", "go"]).hidden_states[-1]
    assert not torch.allclose(other_text[0, :16], base[0, :16])
    other_image = enc(images(2, seed=1), ["open the drawer", "go"]).hidden_states[-1]
    assert not torch.allclose(other_image[0, 16:], base[0, 16:])


def test_backbones_reject_a_malformed_batch():
    enc = TinyVLEncoder(TINY)
    with pytest.raises(InputError, match=r"\[B, 3, H, W\]"):
        enc(torch.rand(3, 32, 32), ["x"])
    with pytest.raises(InputError, match="expected 2 instruction strings"):
        enc(images(2), ["only one"])
    with pytest.raises(InputError, match="expected 1 instruction strings"):
        enc(images(1), "a bare string")


def test_qwen_patchify_matches_the_transformers_image_processor():
    x = torch.randn(2, 3, 56, 84)
    ref = Qwen2VLImageProcessorPil()(images=list(x.numpy()), do_resize=False,
                                     do_rescale=False, do_normalize=False,
                                     input_data_format="channels_first", return_tensors="pt")
    pixels, grid = qwen_patchify(x)
    assert grid.tolist() == ref["image_grid_thw"].tolist() == [[1, 4, 6], [1, 4, 6]]
    np.testing.assert_allclose(pixels.numpy(), ref["pixel_values"].numpy(), atol=1e-6)
    with pytest.raises(InputError, match="multiple of 28"):
        qwen_patchify(torch.zeros(1, 3, 30, 28))


@pytest.fixture(scope="module")
def tiny_qwen():
    """A randomly initialised Qwen2.5-VL of tiny sizes, built locally (nothing downloaded)."""
    cfg = Qwen2_5_VLConfig(
        text_config=dict(vocab_size=300, hidden_size=64, intermediate_size=128,
                         num_hidden_layers=3, num_attention_heads=4, num_key_value_heads=2,
                         max_position_embeddings=512, bos_token_id=257, eos_token_id=258,
                         pad_token_id=0,
                         rope_parameters={"rope_type": "default", "rope_theta": 10000.0,
                                          "mrope_section": [2, 3, 3]}),
        vision_config=dict(depth=2, hidden_size=32, intermediate_size=64, num_heads=2,
                           patch_size=14, spatial_merge_size=2, temporal_patch_size=2,
                           out_hidden_size=64, fullatt_block_indexes=[1], window_size=112),
        image_token_id=IMAGE, video_token_id=VIDEO, vision_start_token_id=START,
        vision_end_token_id=END)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        return Qwen2_5_VLForConditionalGeneration(cfg).eval()


def test_qwen_adapter_returns_every_hidden_state_of_the_model(tiny_qwen):
    backbone = QwenVLBackbone(tiny_qwen, image_size=56)
    assert backbone.hidden_size == 64 and backbone.num_hidden_states == 4
    pixels, grid = qwen_patchify(torch.randn(1, 3, 56, 56))  # 16 patches -> 4 tokens
    ids = torch.tensor([[5, START, IMAGE, IMAGE, IMAGE, IMAGE, END, 10, 11, 12]])
    with torch.no_grad():
        out = backbone.from_inputs(ids, pixels, grid)
        ref = tiny_qwen(input_ids=ids, pixel_values=pixels, image_grid_thw=grid,
                        output_hidden_states=True)
    assert len(out.hidden_states) == 4 and out.mask.all()
    for h, r in zip(out.hidden_states, ref.hidden_states, strict=True):
        assert h.shape == (1, 10, 64)
        torch.testing.assert_close(h, r)


def test_qwen_adapter_builds_the_prompt_from_images_and_instructions(tiny_qwen):
    backbone = QwenVLBackbone(tiny_qwen, tokenizer=lambda s: list(s.encode()), image_size=56)
    x = images(2, size=64)  # resized to 56
    inputs = backbone.build_inputs(x, ["pick", "place it"])
    ids = inputs["input_ids"]
    assert ids.shape == (2, 6 + 8)
    assert ((ids == IMAGE).sum(1) == backbone.image_tokens).all() and backbone.image_tokens == 4
    assert ids[0, :6].tolist() == [START, IMAGE, IMAGE, IMAGE, IMAGE, END]
    assert inputs["attention_mask"].sum(1).tolist() == [10, 14]
    assert inputs["pixel_values"].shape == (32, 3 * 2 * 14 * 14)
    with torch.no_grad():
        out = backbone(x, ["pick", "place it"])
        tokens = LayerwiseQFormer(vlm_hidden=64, width=16, num_queries=4, layers="-1",
                                  num_hidden_states=4, heads=2, seed=0).eval()(
            out.hidden_states, out.mask)
    assert all(h.shape == (2, 14, 64) for h in out.hidden_states)
    assert tokens.shape == (2, 4, 16) and torch.isfinite(tokens).all()
    with pytest.raises(InputError, match="needs a tokenizer"):
        QwenVLBackbone(tiny_qwen, image_size=56)(x, ["a", "b"])
