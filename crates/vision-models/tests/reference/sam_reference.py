"""SAM v1 reference for tests/sam_parity.rs, from transformers' SamModel and SamProcessor.

    sam_reference.py OUT_DIR CONFIG_NAME [EXTRA_INPUTS.safetensors]

CONFIG_NAME: `tiny` (32-d ViT of 2 layers at 256², windowed attention with window 6 on a 16×16
grid, so windows are padded, and one global layer; a 32-d prompt encoder and decoder) or `vit_b`
(the full-size facebook/sam-vit-base architecture at 1024², random).

Every parameter is random (HF's init leaves biases, norms, tokens and relative positions trivial).

Writes into OUT_DIR:
- config.json: the transformers SamConfig (the Rust side parses it with its serde `Config`);
- weights.safetensors: `model.state_dict()` (with the tied
  `prompt_encoder.shared_embedding.positional_embedding`, as transformers' state dict has it);
- weights_untied.safetensors (tiny only): the same without the tied key (as `save_pretrained`
  writes it);
- outputs.safetensors:
  - for each image input NAME: `NAME.pixels`, `NAME.image_embeddings`;
  - for each prompt case CASE (on the image embeddings of `CASE.image`): the prompt tensors
    `CASE.points` `[B, P, N, 2]`, `CASE.labels` `[B, P, N]`, `CASE.boxes` `[B, P, 4]`,
    `CASE.masks` `[B, 1, 4h, 4w]` (those the case has), `CASE.sparse`, `CASE.dense`, and for
    multimask m in {0, 1} `CASE.m{m}.masks` `[B, P, k, 4h, 4w]` and `CASE.m{m}.iou` `[B, P, k]`.

tiny: images `noise` (2×3×256×256); cases `points` (a positive and a negative point),
`box`, `points_box`, `mask` (points and a previous-mask input), `none` (no prompt at all) on
image 0, and `batched` (both images, 2 point batches each, with -1 and -10 padding labels, boxes).

vit_b: the image `real` from EXTRA_INPUTS (the Rust side's preprocessing of a photograph, with
`real.rgb` the original uint8 HWC photograph, `real.points_orig`, `real.labels`, `real.box_orig`
in original-image pixels). The reference maps the prompts with SamProcessor's
`_normalize_coordinates` (`real.points`, `real.boxes`), runs cases `real_points`, `real_box`, and
`post_process_masks` (binarize=False) of each case's masks into `CASE.m{m}.post`. It also writes
`real.hf_pixels`, SamProcessor's own preprocessing of `real.rgb`, for information.
"""

import math
import os
import sys

import torch
from safetensors.torch import load_file, save_file
from transformers import SamConfig, SamImageProcessor, SamModel, SamProcessor

CONFIGS = {
    "tiny": dict(
        vision_config=dict(
            hidden_size=32,
            output_channels=32,
            num_hidden_layers=2,
            num_attention_heads=2,
            image_size=256,
            patch_size=16,
            window_size=6,
            global_attn_indexes=[1],
            num_pos_feats=16,
            mlp_dim=48,
        ),
        prompt_encoder_config=dict(
            hidden_size=32,
            image_size=256,
            patch_size=16,
            mask_input_channels=8,
        ),
        mask_decoder_config=dict(
            hidden_size=32,
            mlp_dim=64,
            num_hidden_layers=2,
            num_attention_heads=4,
            iou_head_hidden_dim=24,
        ),
    ),
    # facebook/sam-vit-base.
    "vit_b": dict(
        vision_config=dict(
            hidden_size=768,
            num_hidden_layers=12,
            num_attention_heads=12,
            global_attn_indexes=[2, 5, 8, 11],
        ),
    ),
}


def randomise(model: torch.nn.Module, seed: int) -> None:
    """Every parameter random, far from HF's trivial init."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.named_parameters():
            noise = torch.randn(p.shape, generator=gen)
            if "norm" in name and name.endswith("weight"):
                p.copy_(1.0 + 0.2 * noise)
            elif name.endswith("bias"):
                p.copy_(0.1 * noise)
            elif name.endswith("positional_embedding"):
                p.copy_(noise)  # random Fourier features, N(0, 1) as in Meta's SAM
            elif name.endswith("pos_embed"):
                p.copy_(0.5 * noise)
            elif name.endswith("_embed.weight") or name.endswith(("iou_token.weight", "mask_tokens.weight")):
                p.copy_(noise)  # nn.Embedding tokens
            else:
                # Linear / conv weights and rel_pos_{h,w} ([2S-1, head_dim]): unit-variance
                # outputs for unit-variance inputs.
                p.copy_(noise / math.sqrt(p[0].numel()))


def run_case(model, outputs, case, image_embeddings, points=None, labels=None, boxes=None, masks=None):
    for key, value in (("points", points), ("labels", labels), ("boxes", boxes), ("masks", masks)):
        if value is not None:
            outputs[f"{case}.{key}"] = value
    sparse, dense = model.get_prompt_embeddings(
        input_points=points, input_labels=labels, input_boxes=boxes, input_masks=masks
    )
    if sparse is not None:
        outputs[f"{case}.sparse"] = sparse
    outputs[f"{case}.dense"] = dense
    for m in (0, 1):
        out = model(
            image_embeddings=image_embeddings,
            input_points=points,
            input_labels=labels,
            input_boxes=boxes,
            input_masks=masks,
            multimask_output=bool(m),
        )
        outputs[f"{case}.m{m}.masks"] = out.pred_masks
        outputs[f"{case}.m{m}.iou"] = out.iou_scores


def main() -> None:
    out_dir, name = sys.argv[1], sys.argv[2]
    extra = load_file(sys.argv[3]) if len(sys.argv) > 3 else {}
    torch.manual_seed(0)
    torch.set_num_threads(2)
    config = SamConfig(**CONFIGS[name])
    model = SamModel(config).eval()
    seed = {"tiny": 1, "vit_b": 2}[name]
    randomise(model, seed)
    shared = model.shared_image_embedding.positional_embedding
    tied = model.prompt_encoder.shared_embedding.positional_embedding
    assert torch.equal(shared, tied), "the prompt encoder's positional embedding is tied"
    os.makedirs(out_dir, exist_ok=True)
    config.to_json_file(os.path.join(out_dir, "config.json"))

    state = {k: v.detach().clone().contiguous() for k, v in model.state_dict().items()}
    save_file(state, os.path.join(out_dir, "weights.safetensors"))
    if name == "tiny":
        untied = {k: v for k, v in state.items() if k != "prompt_encoder.shared_embedding.positional_embedding"}
        save_file(untied, os.path.join(out_dir, "weights_untied.safetensors"))

    gen = torch.Generator().manual_seed(seed + 100)
    outputs = {}
    size = config.vision_config.image_size
    grid = config.prompt_encoder_config.image_embedding_size
    with torch.no_grad():
        if name == "tiny":
            pixels = torch.randn(2, 3, size, size, generator=gen)
            emb = model.get_image_embeddings(pixels)
            outputs["noise.pixels"] = pixels
            outputs["noise.image_embeddings"] = emb
            e0 = emb[:1]
            pts = torch.tensor([[[[60.0, 100.0], [181.5, 37.25]]]])
            lab = torch.tensor([[[1, 0]]])
            box = torch.tensor([[[30.0, 40.0, 200.0, 220.0]]])
            prev = 3.0 * torch.randn(1, 1, 4 * grid, 4 * grid, generator=gen)
            run_case(model, outputs, "points", e0, points=pts, labels=lab)
            run_case(model, outputs, "box", e0, boxes=box)
            run_case(model, outputs, "points_box", e0, points=pts, labels=lab, boxes=box)
            run_case(model, outputs, "mask", e0, points=pts, labels=lab, masks=prev)
            run_case(model, outputs, "none", e0)
            bpts = size * torch.rand(2, 2, 3, 2, generator=gen)
            blab = torch.tensor([[[1, 0, -1], [1, 1, -10]], [[0, 1, 1], [1, -10, -10]]])
            bbox = torch.tensor(
                [[[10.0, 20.0, 120.0, 200.0], [0.0, 0.0, 255.0, 255.0]], [[50.0, 60.0, 70.0, 80.0], [5.0, 100.0, 250.0, 140.0]]]
            )
            bmask = 3.0 * torch.randn(2, 1, 4 * grid, 4 * grid, generator=gen)
            run_case(model, outputs, "batched", emb, points=bpts, labels=blab, boxes=bbox, masks=bmask)
        else:
            pixels = extra["real.pixels"]
            emb = model.get_image_embeddings(pixels)
            outputs["real.pixels"] = pixels
            outputs["real.image_embeddings"] = emb
            rgb = extra["real.rgb"].numpy()
            h, w = rgb.shape[:2]
            processor = SamProcessor(image_processor=SamImageProcessor())
            hf = processor(images=rgb, return_tensors="pt")
            outputs["real.hf_pixels"] = hf["pixel_values"]
            reshaped = hf["reshaped_input_sizes"][0].tolist()
            # SamProcessor maps numpy prompts (in float64), then makes float32 tensors of them.
            pts = processor._normalize_coordinates(1024, extra["real.points_orig"].numpy(), (h, w))
            box = processor._normalize_coordinates(1024, extra["real.box_orig"].numpy(), (h, w), is_bounding_box=True)
            pts = torch.from_numpy(pts).float().reshape(1, 1, -1, 2)
            box = torch.from_numpy(box).float()
            lab = extra["real.labels"].reshape(1, 1, -1)
            box = box.reshape(1, 1, 4)
            outputs["real.points"] = pts
            outputs["real.boxes"] = box
            outputs["real.reshaped_input_size"] = torch.tensor(reshaped)
            run_case(model, outputs, "real_points", emb, points=pts, labels=lab)
            run_case(model, outputs, "real_box", emb, boxes=box)
            for case in ("real_points", "real_box"):
                for m in (0, 1):
                    masks = outputs[f"{case}.m{m}.masks"]
                    post = processor.post_process_masks(masks, [(h, w)], [reshaped], binarize=False)
                    outputs[f"{case}.m{m}.post"] = post[0]
    save_file({k: v.contiguous().clone() for k, v in outputs.items()}, os.path.join(out_dir, "outputs.safetensors"))


if __name__ == "__main__":
    main()
