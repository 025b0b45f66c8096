"""DINOv3 ViT reference for tests/dinov3_parity.rs, from transformers' DINOv3ViTModel.

    dinov3_reference.py OUT_DIR CONFIG_NAME [EXTRA_INPUTS.safetensors]

CONFIG_NAME: `tiny` (64-d, 2 layers, plain GELU MLP, no key bias), `tiny_gated` (SwiGLU, key
bias, no output-projection bias, 2 registers) or `vits16` (full-size ViT-S/16, random).

Writes into OUT_DIR:
- config.json: the transformers config (the Rust side parses it with its serde `Config`);
- weights_hf.safetensors: the state dict under the Hub's key names (`layer.{i}.…`, as the
  published facebook/dinov3-* checkpoints have them);
- weights_meta.safetensors: the same weights under facebookresearch/dinov3's names (fused qkv with
  a `bias_mask`, `storage_tokens`, `ls1.gamma`, `rope_embed.periods`, …), by the inverse of the
  Hub's conversion, so that the Rust loader's mapping is proven on the same numbers;
- weights_tf5.safetensors (tiny only): transformers 5's in-memory names (`model.layer.{i}.…`);
- outputs.safetensors: for each input NAME, `NAME.pixels`, `NAME.last_hidden_state` and
  `NAME.hidden_states.{i}` for every i in 0..=num_hidden_layers (0 is the embeddings, i the output
  of block i, before the final norm: transformers' `output_hidden_states` convention).

Inputs: `square` (1×3×224×224), `wide` (2×3×160×256, a batch of two), both seeded normal noise,
plus every tensor of EXTRA_INPUTS (the test's preprocessed real photograph).
"""

import math
import os
import sys

import torch
from safetensors.torch import load_file, save_file
from transformers import DINOv3ViTConfig, DINOv3ViTModel

CONFIGS = {
    "tiny": dict(
        hidden_size=64,
        intermediate_size=128,
        num_hidden_layers=2,
        num_attention_heads=4,
        num_register_tokens=4,
    ),
    "tiny_gated": dict(
        hidden_size=64,
        intermediate_size=96,
        num_hidden_layers=2,
        num_attention_heads=4,
        num_register_tokens=2,
        use_gated_mlp=True,
        hidden_act="silu",
        key_bias=True,
        proj_bias=False,
        layer_norm_eps=1e-6,
        rope_theta=50.0,
    ),
    # facebook/dinov3-vits16-pretrain-lvd1689m's architecture.
    "vits16": dict(
        hidden_size=384,
        intermediate_size=1536,
        num_hidden_layers=12,
        num_attention_heads=6,
        num_register_tokens=4,
        patch_size=16,
        proj_bias=True,
        use_gated_mlp=False,
        hidden_act="gelu",
    ),
}


def randomise(model: torch.nn.Module, seed: int) -> None:
    """Every parameter random and far from HF's trivial init (zero biases, unit norms, constant
    layer scale), with scales that keep attention peaked enough for RoPE to matter."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.named_parameters():
            noise = torch.randn(p.shape, generator=gen)
            if name.endswith("lambda1"):
                p.copy_(0.5 + 0.3 * noise)
            elif ("norm" in name) and name.endswith("weight"):
                p.copy_(1.0 + 0.2 * noise)
            elif name.endswith("bias"):
                p.copy_(0.1 * noise)
            elif name.endswith(("_token", "_tokens")):
                p.copy_(noise)  # cls / register / mask tokens
            else:
                # Linear and conv weights: unit-variance outputs for unit-variance inputs.
                p.copy_(noise / math.sqrt(p[0].numel()))


def hub_state_dict(model: DINOv3ViTModel) -> dict:
    """transformers 5 keeps the blocks under `model.layer`; the Hub files (and transformers 4)
    name them `layer` (see transformers' conversion_mapping: `layer.` -> `model.layer.`)."""
    out = {}
    for k, v in model.state_dict().items():
        out[k.removeprefix("model.")] = v.detach().clone().contiguous()
    return out


def to_meta(hf: dict, config: DINOv3ViTConfig, seed: int) -> dict:
    """Inverse of transformers' convert_dinov3_vit_to_hf.py."""
    gen = torch.Generator().manual_seed(seed + 1)
    c = config.hidden_size
    meta = {}
    for key, v in hf.items():
        if key == "embeddings.cls_token":
            meta["cls_token"] = v
        elif key == "embeddings.register_tokens":
            meta["storage_tokens"] = v
        elif key == "embeddings.mask_token":
            meta["mask_token"] = v.reshape(1, c)  # Meta's is [1, C]
        elif key.startswith("embeddings.patch_embeddings."):
            meta[key.replace("embeddings.patch_embeddings.", "patch_embed.proj.")] = v
        elif key == "norm.weight" or key == "norm.bias":
            meta[key] = v
        elif key.startswith("layer."):
            _, i, rest = key.split(".", 2)
            b = f"blocks.{i}."
            if rest.startswith("attention.") and rest.split(".")[1] in ("q_proj", "k_proj", "v_proj"):
                continue  # fused below
            rest = (
                rest.replace("attention.o_proj.", "attn.proj.")
                .replace("layer_scale1.lambda1", "ls1.gamma")
                .replace("layer_scale2.lambda1", "ls2.gamma")
            )
            if config.use_gated_mlp:
                rest = (
                    rest.replace("mlp.gate_proj.", "mlp.w1.")
                    .replace("mlp.up_proj.", "mlp.w2.")
                    .replace("mlp.down_proj.", "mlp.w3.")
                )
            else:
                rest = rest.replace("mlp.up_proj.", "mlp.fc1.").replace("mlp.down_proj.", "mlp.fc2.")
            meta[b + rest] = v
        else:
            raise KeyError(key)
    for i in range(config.num_hidden_layers):
        a = f"layer.{i}.attention."
        b = f"blocks.{i}.attn.qkv."
        meta[b + "weight"] = torch.cat([hf[a + f"{p}_proj.weight"] for p in "qkv"], 0)
        biases = []
        for p in "qkv":
            bias = hf.get(a + f"{p}_proj.bias")
            biases.append(torch.zeros(c) if bias is None else bias)
        if not config.key_bias:
            # Meta's LinearKMaskedBias stores a key bias that its bias_mask zeroes: make it
            # garbage here so the Rust side proves it applies the mask.
            biases[1] = 10.0 * torch.randn(c, generator=gen)
            meta[b + "bias_mask"] = torch.cat([torch.ones(c), torch.zeros(c), torch.ones(c)])
        meta[b + "bias"] = torch.cat(biases)
    head_dim = c // config.num_attention_heads
    inv_freq = 1 / config.rope_theta ** torch.arange(0, 1, 4 / head_dim, dtype=torch.float32)
    meta["rope_embed.periods"] = 1 / inv_freq
    return {k: v.contiguous() for k, v in meta.items()}


def main() -> None:
    out_dir, name = sys.argv[1], sys.argv[2]
    extra = load_file(sys.argv[3]) if len(sys.argv) > 3 else {}
    torch.manual_seed(0)
    torch.set_num_threads(2)
    config = DINOv3ViTConfig(**CONFIGS[name])
    model = DINOv3ViTModel(config).eval()
    seed = {"tiny": 1, "tiny_gated": 2, "vits16": 3}[name]
    randomise(model, seed)
    os.makedirs(out_dir, exist_ok=True)
    config.to_json_file(os.path.join(out_dir, "config.json"))

    hf = hub_state_dict(model)
    save_file(hf, os.path.join(out_dir, "weights_hf.safetensors"))
    save_file(to_meta(hf, config, seed), os.path.join(out_dir, "weights_meta.safetensors"))
    if name.startswith("tiny"):
        tf5 = {k: v.detach().clone().contiguous() for k, v in model.state_dict().items()}
        save_file(tf5, os.path.join(out_dir, "weights_tf5.safetensors"))

    gen = torch.Generator().manual_seed(seed + 100)
    inputs = {
        "square": torch.randn(1, 3, 224, 224, generator=gen),
        "wide": torch.randn(2, 3, 160, 256, generator=gen),
    }
    inputs.update(extra)
    outputs = {}
    with torch.no_grad():
        for key, pixels in inputs.items():
            out = model(pixel_values=pixels, output_hidden_states=True)
            assert len(out.hidden_states) == config.num_hidden_layers + 1
            outputs[f"{key}.pixels"] = pixels
            outputs[f"{key}.last_hidden_state"] = out.last_hidden_state
            for i, h in enumerate(out.hidden_states):
                outputs[f"{key}.hidden_states.{i}"] = h
    save_file({k: v.contiguous() for k, v in outputs.items()}, os.path.join(out_dir, "outputs.safetensors"))


if __name__ == "__main__":
    main()
