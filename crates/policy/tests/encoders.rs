//! The encoders around the head: the object crop feature, the built-in backbone, and a
//! TorchScript backbone exported by PyTorch itself (the torch==2.13.0 wheel libtorch comes
//! from), all feeding an action chunk.

// The helpers below are test code too (clippy allows unwrap only inside #[test] functions).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

use gaze2act_policy::backbone::{BuiltinBackbone, TorchScriptBackbone, VlBackbone};
use gaze2act_policy::object::{self, ObjectEncoder, SmallCnn};
use gaze2act_policy::{ActionHead, ActionHeadConfig, Conditioning, GazeInput};
use tch::{Device, Kind, Tensor};

/// A 3 × 120 × 160 frame, grey with a red square at x 100..140, y 20..60.
fn frame() -> Tensor {
    let mut rgb = vec![128u8; 160 * 120 * 3];
    for y in 20..60 {
        for x in 100..140 {
            let i = (y * 160 + x) * 3;
            rgb[i..i + 3].copy_from_slice(&[230, 20, 20]);
        }
    }
    object::frame_tensor(&rgb, 160, 120, Device::Cpu).unwrap()
}

#[test]
fn crops_keep_the_object_and_stay_inside_the_frame() {
    let f = frame();
    let c = object::crop(&f, [100.0, 20.0, 140.0, 60.0]).unwrap();
    assert_eq!(c.size(), [3, 224, 224]);
    // The centre of the crop is the red square.
    let centre =
        c.narrow(1, 92, 40)
            .narrow(2, 92, 40)
            .mean_dim([1i64, 2].as_slice(), false, Kind::Float);
    assert!(
        f64::try_from(centre.get(0)).unwrap() > 0.85
            && f64::try_from(centre.get(1)).unwrap() < 0.15
    );
    // A box at the corner still gives a full crop from inside the image.
    assert_eq!(
        object::crop(&f, [150.0, 110.0, 160.0, 120.0])
            .unwrap()
            .size(),
        [3, 224, 224]
    );
    assert!(object::crop(&f, [10.0, 10.0, 10.0, 30.0]).is_err());
    assert!(object::crop(&f, [f32::NAN, 0.0, 5.0, 5.0]).is_err());
    assert!(object::frame_tensor(&[0u8; 10], 4, 4, Device::Cpu).is_err());

    let vs = tch::nn::VarStore::new(Device::Cpu);
    let encoder = SmallCnn::new(&vs, 24);
    let crops = Tensor::stack(&[c.shallow_clone(), c], 0);
    assert_eq!(encoder.encode(&crops).unwrap().size(), [2, 24]);
    let err = encoder
        .encode(&Tensor::zeros([1, 3, 100, 100], (Kind::Float, Device::Cpu)))
        .unwrap_err();
    assert!(err.to_string().contains("224"), "{err}");
}

#[test]
fn builtin_backbone_reads_image_and_instruction() {
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let backbone = BuiltinBackbone::new(&vs, 40);
    let images = Tensor::rand([2, 3, 96, 160], (Kind::Float, Device::Cpu));
    let text = vec!["pick up the cup".to_owned(), "hand it over".to_owned()];
    let out = backbone.encode(&images, &text).unwrap();
    assert_eq!(out.tokens.size(), [2, 96, 40]);
    let real = i64::try_from(out.mask.sum(Kind::Int64)).unwrap();
    assert_eq!(real, 2 * 64 + 15 + 12);
    let other = backbone
        .encode(
            &images,
            &["pick up the box".to_owned(), "hand it over".to_owned()],
        )
        .unwrap();
    let d = f64::try_from((&out.tokens - &other.tokens).abs().sum(Kind::Float)).unwrap();
    assert!(d > 0.0, "the instruction must change the tokens");
    assert!(
        backbone.encode(&images, &text[..1]).is_err(),
        "one instruction per image"
    );
}

fn python() -> Command {
    let deps = std::env::var_os("GAZE2ACT_DEPS").map_or_else(
        || PathBuf::from(std::env::var_os("HOME").unwrap()).join(".cache/gaze2act/deps"),
        PathBuf::from,
    );
    let mut c = Command::new("python3");
    c.env("PYTHONPATH", deps.join("python"));
    c
}

#[test]
fn torchscript_backbone_exported_by_pytorch_drives_the_head() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("backbone.pt");
    // A user's backbone, scripted by PyTorch: mean colour → 4 tokens, masked by text length.
    let script = r#"
import sys, torch
from typing import List
class Backbone(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.proj = torch.nn.Linear(3, 40)
    def forward(self, images: torch.Tensor, text: List[str]):
        tokens = self.proj(images.mean(dim=(2, 3))).unsqueeze(1).repeat(1, 4, 1)
        lengths = torch.tensor([len(t) for t in text]).clamp(max=4)
        mask = torch.arange(4).unsqueeze(0) < lengths.unsqueeze(1)
        return tokens, mask
torch.manual_seed(0)
torch.jit.save(torch.jit.script(Backbone()), sys.argv[1])
"#;
    // TorchScript reads the class's source, so the script must be a file.
    let export = dir.path().join("export.py");
    std::fs::write(&export, script).unwrap();
    let out = python().arg(&export).arg(&path).output().unwrap();
    assert!(
        out.status.success(),
        "exporting with PyTorch failed (is torch in $GAZE2ACT_DEPS/python? ./scripts/setup.sh): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let backbone = TorchScriptBackbone::load(&path, 40, Device::Cpu).unwrap();
    let images = Tensor::rand([2, 3, 32, 32], (Kind::Float, Device::Cpu));
    let vl = backbone
        .encode(&images, &["go".to_owned(), "pick it up".to_owned()])
        .unwrap();
    assert_eq!(vl.tokens.size(), [2, 4, 40]);
    assert_eq!(
        Vec::<bool>::try_from(vl.mask.flatten(0, 1)).unwrap(),
        [true, true, false, false, true, true, true, true]
    );
    let err = TorchScriptBackbone::load(&path, 64, Device::Cpu)
        .unwrap()
        .encode(&images, &["a".to_owned(), "b".to_owned()])
        .err()
        .unwrap();
    assert!(err.to_string().contains("64"), "{err}");
    assert!(TorchScriptBackbone::load(&dir.path().join("missing.pt"), 40, Device::Cpu).is_err());

    // Backbone tokens, the object feature of the target's crop and p_t → an action chunk.
    let config = ActionHeadConfig::tiny();
    let head = ActionHead::new(config.clone(), Device::Cpu).unwrap();
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let encoder = SmallCnn::new(&vs, config.gaze.object_feature_dim);
    let f = frame();
    let crop = object::crop(&f, [100.0, 20.0, 140.0, 60.0])
        .unwrap()
        .unsqueeze(0);
    let feature = encoder.encode(&crop).unwrap();
    let chunk = head
        .sample(
            &Conditioning {
                vl_tokens: vl.tokens.narrow(0, 0, 1),
                vl_mask: Some(vl.mask.narrow(0, 0, 1)),
                state: Tensor::zeros([1, config.max_state_dim], (Kind::Float, Device::Cpu)),
                embodiment: Tensor::zeros([1], (Kind::Int64, Device::Cpu)),
                gaze: Some(GazeInput {
                    points: Tensor::from_slice(&[120.0f32 / 160.0, 40.0 / 120.0]).view([1, 1, 2]),
                    object_features: feature.unsqueeze(1),
                    valid: Tensor::ones([1, 1], (Kind::Bool, Device::Cpu)),
                }),
            },
            None,
        )
        .unwrap();
    assert_eq!(chunk.size(), [1, config.action_horizon, config.action_dim]);
    assert!(bool::try_from(chunk.isfinite().all()).unwrap());
}
