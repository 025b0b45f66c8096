"""SAM 2 reference for tests/sam2_parity.rs, from transformers' Sam2Model and Sam2Processor.

    sam2_reference.py OUT_DIR CONFIG_NAME [EXTRA_INPUTS.safetensors]

CONFIG_NAME: `tiny` (a Hiera of 8/16/32/64 channels over stages of 1, 2, 3, 1 blocks at 256²:
windows 8 and 4 with pooled transitions, a global block in stage 2, windows of 6 on the 16²
stage-2 grid (padded), and a pooled stage-3 transition from padded windows of 6; a 32-d FPN,
prompt encoder and decoder) or `hiera_tiny` (the full-size
facebook/sam2.1-hiera-tiny architecture at 1024², random).

Every parameter and buffer is random (HF's init leaves biases, norms, tokens, positional tables
and `no_memory_embedding` trivial); the two positional tables (`shared_image_embedding`,
`prompt_encoder.shared_embedding`) get different values.

Writes into OUT_DIR:
- config.json: the transformers Sam2Config (the Rust side parses it with its serde `Config`);
- weights.safetensors: `model.state_dict()`;
- outputs.safetensors:
  - for each image input NAME: `NAME.pixels`, `NAME.image_embeddings` (with
    `no_memory_embedding`), `NAME.high_res_s0`, `NAME.high_res_s1` (after `conv_s0` / `conv_s1`);
  - for each prompt case CASE: the prompt tensors `CASE.points` `[B, P, N, 2]`, `CASE.labels`,
    `CASE.boxes` `[B, P, 4]`, `CASE.masks` `[B, 1, H, W]` (those the case has), `CASE.sparse`,
    `CASE.dense` (from `get_prompt_embeddings`), and for m in {0, 1} (multimask output)
    `CASE.m{m}.masks` `[B, P, k, 4h, 4w]`, `CASE.m{m}.iou` `[B, P, k]`, `CASE.m{m}.obj`
    `[B, P, 1]` (from `Sam2Model(image_embeddings=…)`, eval mode, so m0 goes through
    `dynamic_multimask_via_stability`), and `CASE.m0s.*`, the single-mask output with
    `dynamic_multimask_via_stability` off.

tiny: images `noise` (2×3×256×256); cases `points` (a positive and a negative point), `box`,
`points_box`, `mask` (points and a previous-mask input), `mask_resized` (a 2×-size mask input,
which Sam2Model resizes), `none` (no prompt: Sam2Model pads a −1 point), `corners` (labels 2, 3)
on image 0, and `batched` (both images, 2 prompts each, with −1 and −10 labels, boxes, masks).

hiera_tiny: the image `real` from EXTRA_INPUTS (the Rust side's preprocessing of a photograph,
with `real.rgb` the uint8 HWC photograph, `real.points_orig`, `real.labels`, `real.box_orig` in
its pixels). The reference maps the prompts with Sam2Processor's `_normalize_coordinates`
(`real.points`, `real.boxes`), runs cases `real_points` and `real_box`, and
`post_process_masks` (binarize=False) of each case's masks into `CASE.m{m}.post`. It also writes
`real.hf_pixels`, Sam2Processor's own preprocessing of `real.rgb`, for information.
"""

import math
import os
import sys

import torch
from safetensors.torch import load_file, save_file
from transformers import Sam2Config, Sam2ImageProcessor, Sam2Model, Sam2Processor

CONFIGS = {
    "tiny": dict(
        vision_config=dict(
            backbone_config=dict(
                model_type="sam2_hiera_det_model",
                hidden_size=8,
                image_size=[256, 256],
                embed_dim_per_stage=[8, 16, 32, 64],
                num_attention_heads_per_stage=[1, 2, 2, 4],
                blocks_per_stage=[1, 2, 3, 1],
                window_size_per_stage=[8, 4, 6, 3],
                global_attention_blocks=[4],
                window_positional_embedding_background_size=[5, 5],
                mlp_ratio=2.0,
            ),
            backbone_channel_list=[64, 32, 16, 8],
            backbone_feature_sizes=[[64, 64], [32, 32], [16, 16]],
            fpn_hidden_size=32,
        ),
        prompt_encoder_config=dict(hidden_size=32, image_size=256, patch_size=16, mask_input_channels=8),
        mask_decoder_config=dict(
            hidden_size=32, mlp_dim=64, num_hidden_layers=2, num_attention_heads=4, iou_head_hidden_dim=24
        ),
    ),
    # facebook/sam2.1-hiera-tiny: transformers' defaults.
    "hiera_tiny": dict(),
}


def randomise(model: torch.nn.Module, seed: int) -> None:
    """Every parameter and buffer random, far from HF's trivial init."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in list(model.named_parameters()) + list(model.named_buffers()):
            noise = torch.randn(p.shape, generator=gen)
            if "norm" in name and name.endswith("weight"):
                p.copy_(1.0 + 0.2 * noise)
            elif name.endswith("bias"):
                p.copy_(0.1 * noise)
            elif name.endswith("positional_embedding"):
                p.copy_(noise)  # random Fourier features, N(0, 1) as in Meta's SAM 2
            elif name.endswith(("pos_embed", "pos_embed_window")):
                p.copy_(0.5 * noise)
            elif name.endswith(("_embed.weight", "_token.weight", "mask_tokens.weight", "no_memory_embedding")):
                p.copy_(noise)  # nn.Embedding tokens
            else:
                # Linear / conv weights: unit-variance outputs for unit-variance inputs.
                p.copy_(noise / math.sqrt(p[0].numel()))


def run_case(model, outputs, case, emb, points=None, labels=None, boxes=None, masks=None):
    for key, value in (("points", points), ("labels", labels), ("boxes", boxes), ("masks", masks)):
        if value is not None:
            outputs[f"{case}.{key}"] = value
    if masks is None or masks.shape[-2:] == model.prompt_encoder.mask_input_size:
        sparse, dense = model.get_prompt_embeddings(
            input_points=points, input_labels=labels, input_boxes=boxes, input_masks=masks
        )
        if sparse is not None:
            outputs[f"{case}.sparse"] = sparse
        outputs[f"{case}.dense"] = dense
    for tag, multimask, dynamic in (("m0", False, True), ("m1", True, True), ("m0s", False, False)):
        model.mask_decoder.dynamic_multimask_via_stability = dynamic
        out = model(
            image_embeddings=emb,
            input_points=points,
            input_labels=labels,
            input_boxes=boxes,
            input_masks=masks,
            multimask_output=multimask,
        )
        outputs[f"{case}.{tag}.masks"] = out.pred_masks
        outputs[f"{case}.{tag}.iou"] = out.iou_scores
        outputs[f"{case}.{tag}.obj"] = out.object_score_logits
    model.mask_decoder.dynamic_multimask_via_stability = True


def image_outputs(model, outputs, name, pixels):
    emb = model.get_image_embeddings(pixels)
    outputs[f"{name}.pixels"] = pixels
    outputs[f"{name}.high_res_s0"] = emb[0]
    outputs[f"{name}.high_res_s1"] = emb[1]
    outputs[f"{name}.image_embeddings"] = emb[2]
    return emb


def main() -> None:
    out_dir, name = sys.argv[1], sys.argv[2]
    extra = load_file(sys.argv[3]) if len(sys.argv) > 3 else {}
    torch.manual_seed(0)
    config = Sam2Config(**CONFIGS[name])
    model = Sam2Model(config).eval()
    seed = {"tiny": 1, "hiera_tiny": 2}[name]
    randomise(model, seed)
    a = model.shared_image_embedding.positional_embedding
    b = model.prompt_encoder.shared_embedding.positional_embedding
    assert not torch.equal(a, b), "the two positional tables must differ"
    os.makedirs(out_dir, exist_ok=True)
    config.to_json_file(os.path.join(out_dir, "config.json"))
    state = {k: v.detach().clone().contiguous() for k, v in model.state_dict().items()}
    save_file(state, os.path.join(out_dir, "weights.safetensors"))

    gen = torch.Generator().manual_seed(seed + 100)
    outputs = {}
    size = config.prompt_encoder_config.image_size
    low = model.prompt_encoder.mask_input_size[0]
    with torch.no_grad():
        if name == "tiny":
            pixels = torch.randn(2, 3, size, size, generator=gen)
            emb = image_outputs(model, outputs, "noise", pixels)
            e0 = [e[:1] for e in emb]
            pts = torch.tensor([[[[60.0, 100.0], [181.5, 37.25]]]])
            lab = torch.tensor([[[1, 0]]])
            box = torch.tensor([[[30.0, 40.0, 200.0, 220.0]]])
            prev = 3.0 * torch.randn(1, 1, low, low, generator=gen)
            big = 3.0 * torch.randn(1, 1, 2 * low, 2 * low, generator=gen)
            run_case(model, outputs, "points", e0, points=pts, labels=lab)
            run_case(model, outputs, "box", e0, boxes=box)
            run_case(model, outputs, "points_box", e0, points=pts, labels=lab, boxes=box)
            run_case(model, outputs, "mask", e0, points=pts, labels=lab, masks=prev)
            run_case(model, outputs, "mask_resized", e0, points=pts, labels=lab, masks=big)
            run_case(model, outputs, "none", e0)
            run_case(
                model, outputs, "corners", e0, points=torch.tensor([[[[20.0, 30.0], [210.0, 190.0]]]]),
                labels=torch.tensor([[[2, 3]]]),
            )
            bpts = size * torch.rand(2, 2, 3, 2, generator=gen)
            blab = torch.tensor([[[1, 0, -1], [1, 1, -10]], [[0, 1, 1], [1, -10, -10]]])
            bbox = torch.tensor(
                [[[10.0, 20.0, 120.0, 200.0], [0.0, 0.0, 255.0, 255.0]], [[50.0, 60.0, 70.0, 80.0], [5.0, 100.0, 250.0, 140.0]]]
            )
            bmask = 3.0 * torch.randn(2, 1, low, low, generator=gen)
            run_case(model, outputs, "batched", emb, points=bpts, labels=blab, boxes=bbox, masks=bmask)
        else:
            pixels = extra["real.pixels"]
            emb = image_outputs(model, outputs, "real", pixels)
            rgb = extra["real.rgb"].numpy()
            h, w = rgb.shape[:2]
            processor = Sam2Processor(image_processor=Sam2ImageProcessor())
            hf = processor(images=rgb, return_tensors="pt")
            outputs["real.hf_pixels"] = hf["pixel_values"]
            pts = processor._normalize_coordinates(1024, extra["real.points_orig"], (h, w))
            box = processor._normalize_coordinates(1024, extra["real.box_orig"], (h, w), is_bounding_box=True)
            pts = pts.float().reshape(1, 1, -1, 2)
            box = box.float().reshape(1, 1, 4)
            lab = extra["real.labels"].reshape(1, 1, -1)
            outputs["real.points"] = pts
            outputs["real.boxes"] = box
            run_case(model, outputs, "real_points", emb, points=pts, labels=lab)
            run_case(model, outputs, "real_box", emb, boxes=box)
            for case in ("real_points", "real_box"):
                for m in ("m0", "m1"):
                    masks = outputs[f"{case}.{m}.masks"]
                    post = processor.post_process_masks(masks, [(h, w)], binarize=False)
                    outputs[f"{case}.{m}.post"] = post[0]
    save_file({k: v.contiguous().clone() for k, v in outputs.items()}, os.path.join(out_dir, "outputs.safetensors"))


if __name__ == "__main__":
    main()
