//! The learned dense feature backends (`features: xfeat | dinov3`) on a real photograph.
//!
//! XFeat (the wheel's weights, converted by scripts/setup.sh): a crop and the same crop shifted
//! by whole cells must match cell to cell. DINOv3 (users bring the weights): a random-weight
//! checkpoint in the Hub layout loads through `config_json` and gives a map over the input image;
//! a missing file is one error naming it.

use std::path::PathBuf;

use gaze2act_perception::PerceptionError;
use gaze2act_perception::features::{
    Dinov3FeaturesConfig, FeaturesConfig, XfeatFeaturesConfig, cosine,
};
use image::RgbImage;
use tch::{Device, Kind};

fn deps() -> PathBuf {
    std::env::var_os("GAZE2ACT_DEPS").map_or_else(
        || PathBuf::from(std::env::var("HOME").unwrap_or_default()).join(".cache/gaze2act/deps"),
        PathBuf::from,
    )
}

fn middlebury_left() -> RgbImage {
    let path = deps().join("fixtures/middlebury/motorcycle_left.png");
    image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run scripts/setup.sh)", path.display()))
        .to_rgb8()
}

#[test]
fn xfeat_cells_follow_a_shift() {
    let photo = middlebury_left();
    let (dx, dy) = (3usize, 2usize); // cells of 8 px
    let a = image::imageops::crop_imm(&photo, 200, 60, 512, 384).to_image();
    let b = image::imageops::crop_imm(&photo, 200 + 8 * dx as u32, 60 + 8 * dy as u32, 512, 384)
        .to_image();
    let backend = FeaturesConfig::Xfeat(XfeatFeaturesConfig::default())
        .build()
        .expect("xfeat weights (run scripts/setup.sh)");
    assert_eq!(backend.name(), "xfeat");
    let maps = backend.extract(&[&a, &b]).expect("extract");
    let (ma, mb) = (&maps[0], &maps[1]);
    assert_eq!((ma.grid_w, ma.grid_h, ma.dim), (64, 48, 64));
    assert_eq!(ma.cell_px, (8.0, 8.0));
    // For each interior cell of b, the best-matching cell of a is the shifted one.
    let (mut hits, mut total) = (0, 0);
    for gy in 2..mb.grid_h - dy - 2 {
        for gx in 2..mb.grid_w - dx - 2 {
            let d = mb.cell(gx, gy);
            let mut best = (f32::MIN, (0, 0));
            for y in 0..ma.grid_h {
                for x in 0..ma.grid_w {
                    let s = cosine(d, ma.cell(x, y));
                    if s > best.0 {
                        best = (s, (x, y));
                    }
                }
            }
            total += 1;
            hits += usize::from(best.1 == (gx + dx, gy + dy));
        }
    }
    let rate = hits as f64 / total as f64;
    println!(
        "xfeat: {hits}/{total} cells matched to their shifted cell ({:.1} %)",
        100.0 * rate
    );
    assert!(
        rate >= 0.8,
        "only {:.1} % of cells follow the shift",
        100.0 * rate
    );
}

#[test]
fn dinov3_random_checkpoint_loads_and_maps_the_image() {
    let dir = tempfile::tempdir().expect("temp dir");
    let config_json = dir.path().join("config.json");
    std::fs::write(
        &config_json,
        r#"{"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 3,
            "num_attention_heads": 2, "num_register_tokens": 4, "patch_size": 16}"#,
    )
    .expect("write config");
    let arch =
        gaze2act_vision_models::dinov3::Config::from_json_file(&config_json).expect("config");
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let _model = gaze2act_vision_models::dinov3::DinoV3::new(vs.root(), &arch).expect("model");
    tch::manual_seed(0);
    tch::no_grad(|| {
        for (_, mut t) in vs.variables() {
            let r = tch::Tensor::randn(t.size(), (Kind::Float, Device::Cpu)) * 0.2;
            t.copy_(&r);
        }
    });
    let weights = dir.path().join("tiny.safetensors");
    vs.save(&weights).expect("save");

    let config = Dinov3FeaturesConfig {
        weights: weights.clone(),
        model: gaze2act_perception::features::DinoModel::Vits16,
        config_json: Some(config_json),
        layers: None,
        max_side: 224,
        device: Default::default(),
    };
    let backend = FeaturesConfig::Dinov3(config.clone())
        .build()
        .expect("loads");
    assert_eq!((backend.name(), backend.patch_px()), ("dinov3", 16));
    let photo = middlebury_left();
    let (w, h) = photo.dimensions();
    let map = &backend.extract(&[&photo]).expect("extract")[0];
    // The long side resized to 224 = 14 patches; the short side in proportion.
    let expect_h = ((f64::from(h) * 224.0 / f64::from(w) / 16.0).round()) as usize;
    assert_eq!((map.grid_w, map.grid_h, map.dim), (14, expect_h, 32));
    assert!((map.cell_px.0 * 14.0 - w as f32).abs() < 1e-3);
    assert!(map.data.iter().all(|v| v.is_finite()));
    // Each layer's tokens are unit vectors, so their average has norm ≤ 1, and > 0 here.
    let norm: f32 = map.cell(3, 3).iter().map(|v| v * v).sum::<f32>().sqrt();
    assert!(norm > 0.1 && norm <= 1.0 + 1e-4, "{norm}");

    let missing = Dinov3FeaturesConfig {
        weights: dir.path().join("absent.safetensors"),
        ..config.clone()
    };
    match FeaturesConfig::Dinov3(missing).build() {
        Err(e @ PerceptionError::Backend { .. }) => {
            assert!(e.to_string().contains("absent.safetensors"), "{e}");
        }
        Err(e) => panic!("expected a backend error, got {e}"),
        Ok(_) => panic!("a missing checkpoint must not load"),
    }
    let bad_layers = Dinov3FeaturesConfig {
        layers: Some(vec![4]),
        ..config
    };
    assert!(matches!(
        FeaturesConfig::Dinov3(bad_layers).build(),
        Err(PerceptionError::Config(_))
    ));
}

#[test]
fn features_yaml_picks_the_backend() {
    let c: FeaturesConfig = serde_yaml::from_str("backend: xfeat\nmax_side: 320\n").expect("yaml");
    assert!(matches!(
        c,
        FeaturesConfig::Xfeat(XfeatFeaturesConfig { max_side: 320, .. })
    ));
    let c: FeaturesConfig =
        serde_yaml::from_str("backend: dinov3\nweights: dinov3-vitl16.safetensors\n")
            .expect("yaml");
    assert!(matches!(c, FeaturesConfig::Dinov3(_)));
    assert!(
        serde_yaml::from_str::<FeaturesConfig>("backend: dinov3\n").is_err(),
        "weights is required"
    );
}
