//! XFeat, LighterGlue and LightGlue (ALIKED) against the wheels' own PyTorch code, on real
//! photographs (two Aria RGB frames, the Middlebury motorcycle pair).
//!
//! Targets (issue 18): ≥ 98 % of the reference keypoints have one of ours within 1 px, matched
//! descriptors cosine ≥ 0.999, ≥ 97 % of the matches identical.

mod support;

use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::OnceLock;

use gaze2act_vision_models::lightglue::{self, KeypointSet, LightGlue};
use gaze2act_vision_models::xfeat::{self, XFeat};
use gaze2act_vision_models::{VisionError, image::rgb_to_tensor};
use tch::{Device, Kind, Tensor};

struct Reference {
    _dir: tempfile::TempDir,
    images: Vec<PathBuf>,
    xfeat: PathBuf,
    aliked: PathBuf,
}

/// The reference script runs once per test binary.
fn reference() -> &'static Reference {
    static REFERENCE: OnceLock<Reference> = OnceLock::new();
    REFERENCE.get_or_init(|| {
        let dir = tempfile::tempdir().expect("temp dir");
        let images = support::real_images();
        let mut args = vec![dir.path().to_str().expect("utf-8 temp path").to_string()];
        args.extend(images.iter().map(|p| p.display().to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        support::run_reference("matchers_reference.py", &args);
        Reference {
            xfeat: dir.path().join("xfeat.safetensors"),
            aliked: dir.path().join("aliked_lightglue.safetensors"),
            images,
            _dir: dir,
        }
    })
}

fn load_rgb(path: &PathBuf) -> Tensor {
    let image = image::open(path).expect("test image decodes").to_rgb8();
    rgb_to_tensor(&image, Device::Cpu)
}

/// Fraction of `reference` points with one of `ours` within `tol` px, and for each reference
/// point the index of our nearest point.
fn nearest(reference: &Tensor, ours: &Tensor, tol: f64) -> (f64, Vec<(i64, i64)>) {
    let d = reference.unsqueeze(1) - ours.unsqueeze(0); // [R, O, 2]
    let dist = d
        .square()
        .sum_dim_intlist([-1i64].as_slice(), false, Kind::Float)
        .sqrt();
    let (best, idx) = dist.min_dim(1, false);
    let best = Vec::<f32>::try_from(&best).expect("f32 distances");
    let idx = Vec::<i64>::try_from(&idx).expect("indices");
    let pairs: Vec<(i64, i64)> = best
        .iter()
        .zip(&idx)
        .enumerate()
        .filter(|(_, (b, _))| f64::from(**b) <= tol)
        .map(|(r, (_, o))| (r as i64, *o))
        .collect();
    (pairs.len() as f64 / best.len().max(1) as f64, pairs)
}

fn match_set(matches: &Tensor) -> HashSet<(i64, i64)> {
    let flat = Vec::<i64>::try_from(&matches.flatten(0, -1)).expect("int64 matches");
    flat.chunks(2).map(|c| (c[0], c[1])).collect()
}

/// |A ∩ B| / max(|A|, |B|): 1 only when both sets are the same.
fn identical_fraction(a: &HashSet<(i64, i64)>, b: &HashSet<(i64, i64)>) -> f64 {
    a.intersection(b).count() as f64 / a.len().max(b.len()).max(1) as f64
}

#[test]
fn xfeat_keypoints_and_descriptors_match_the_reference() {
    let reference = reference();
    let model = XFeat::load(&xfeat::Config::default(), Device::Cpu).expect("XFeat weights load");
    let refs = support::read_tensors(&reference.xfeat);
    for (k, path) in reference.images.iter().enumerate() {
        let ours = model
            .detect_and_compute(&load_rgb(path))
            .expect("XFeat runs");
        let ref_kpts = &refs[&format!("image{k}.keypoints")];
        let ref_desc = &refs[&format!("image{k}.descriptors")];
        let (within, pairs) = nearest(ref_kpts, &ours.keypoints, 1.0);
        let r_idx = Tensor::from_slice(&pairs.iter().map(|p| p.0).collect::<Vec<_>>());
        let o_idx = Tensor::from_slice(&pairs.iter().map(|p| p.1).collect::<Vec<_>>());
        let cos = (ref_desc.index_select(0, &r_idx) * ours.descriptors.index_select(0, &o_idx))
            .sum_dim_intlist([-1i64].as_slice(), false, Kind::Float);
        let cos_sorted = Vec::<f32>::try_from(&cos.sort(0, false).0).expect("f32");
        let p1 = cos_sorted[cos_sorted.len() / 100];
        let mean = cos.mean(Kind::Float).double_value(&[]);
        eprintln!(
            "{}: {} ref / {} ours keypoints, {:.2} % within 1 px, descriptor cosine mean {mean:.6}, 1st percentile {p1:.6}",
            path.display(),
            ref_kpts.size()[0],
            ours.keypoints.size()[0],
            100.0 * within
        );
        assert!(
            within >= 0.98,
            "{}: only {:.2} % of the keypoints within 1 px",
            path.display(),
            100.0 * within
        );
        let good =
            cos_sorted.iter().filter(|c| **c >= 0.999).count() as f64 / cos_sorted.len() as f64;
        assert!(
            good >= 0.98,
            "{}: only {:.2} % of descriptors at cosine ≥ 0.999",
            path.display(),
            100.0 * good
        );
    }
}

/// LighterGlue and ALIKED's LightGlue, fed the reference's own features: the matches must be
/// the reference's.
#[test]
fn lightglue_matches_the_reference_on_its_features() {
    let reference = reference();
    let cases = [
        (
            "LighterGlue (XFeat)",
            &reference.xfeat,
            lightglue::Config::lighterglue_xfeat(),
        ),
        (
            "LightGlue (ALIKED)",
            &reference.aliked,
            lightglue::Config::aliked(),
        ),
    ];
    for (name, file, config) in cases {
        let glue = LightGlue::load(&config, Device::Cpu).expect("LightGlue weights load");
        let refs = support::read_tensors(file);
        for p in 0..reference.images.len() / 2 {
            let set = |k: usize| {
                let size = image::image_dimensions(&reference.images[k]).expect("image size");
                (
                    refs[&format!("image{k}.keypoints")].shallow_clone(),
                    refs[&format!("image{k}.descriptors")].shallow_clone(),
                    (i64::from(size.0), i64::from(size.1)),
                )
            };
            let (k0, d0, s0) = set(2 * p);
            let (k1, d1, s1) = set(2 * p + 1);
            let ours = glue
                .forward(
                    &KeypointSet {
                        keypoints: &k0,
                        descriptors: &d0,
                        image_size: s0,
                    },
                    &KeypointSet {
                        keypoints: &k1,
                        descriptors: &d1,
                        image_size: s1,
                    },
                )
                .expect("LightGlue runs");
            let theirs = match_set(&refs[&format!("pair{p}.matches")]);
            let mine = match_set(&ours.matches);
            let same = identical_fraction(&theirs, &mine);
            eprintln!(
                "{name}, pair {p}: {} reference matches, {} ours, {:.2} % identical, {} layers run (reference {:?})",
                theirs.len(),
                mine.len(),
                100.0 * same,
                ours.layers_run,
                refs.get(&format!("pair{p}.layers"))
                    .map(|t| t.int64_value(&[0]))
            );
            assert!(
                same >= 0.97,
                "{name}, pair {p}: only {:.2} % of the matches identical",
                100.0 * same
            );
        }
    }
}

/// Ours end to end (our XFeat keypoints into our LighterGlue) against the reference end to end:
/// a reference match counts as reproduced when we match the same two points (within 1 px).
#[test]
fn xfeat_lighterglue_end_to_end_reproduces_the_reference_matches() {
    let reference = reference();
    let model = XFeat::load(&xfeat::Config::default(), Device::Cpu).expect("XFeat weights load");
    let glue =
        LightGlue::load(&lightglue::Config::lighterglue_xfeat(), Device::Cpu).expect("weights");
    let refs = support::read_tensors(&reference.xfeat);
    for p in 0..reference.images.len() / 2 {
        let f0 = model
            .detect_and_compute(&load_rgb(&reference.images[2 * p]))
            .expect("XFeat");
        let f1 = model
            .detect_and_compute(&load_rgb(&reference.images[2 * p + 1]))
            .expect("XFeat");
        let ours = glue
            .forward(&f0.as_set(), &f1.as_set())
            .expect("LighterGlue runs");
        // Our keypoint nearest to each reference keypoint, then the reference matches in our indices.
        let (_, near0) = nearest(
            &refs[&format!("image{}.keypoints", 2 * p)],
            &f0.keypoints,
            1.0,
        );
        let (_, near1) = nearest(
            &refs[&format!("image{}.keypoints", 2 * p + 1)],
            &f1.keypoints,
            1.0,
        );
        let map0: std::collections::HashMap<i64, i64> = near0.into_iter().collect();
        let map1: std::collections::HashMap<i64, i64> = near1.into_iter().collect();
        let theirs: HashSet<(i64, i64)> = match_set(&refs[&format!("pair{p}.matches")])
            .into_iter()
            .filter_map(|(a, b)| Some((*map0.get(&a)?, *map1.get(&b)?)))
            .collect();
        let total = refs[&format!("pair{p}.matches")].size()[0];
        let mine = match_set(&ours.matches);
        let reproduced = theirs.intersection(&mine).count() as f64 / total.max(1) as f64;
        eprintln!(
            "XFeat + LighterGlue, pair {p}: {total} reference matches, {} ours, {:.2} % reproduced",
            mine.len(),
            100.0 * reproduced
        );
        assert!(
            reproduced >= 0.97,
            "pair {p}: only {:.2} % of the reference matches reproduced",
            100.0 * reproduced
        );
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let model = XFeat::load(&xfeat::Config::default(), Device::Cpu).expect("XFeat weights load");
    let err = model.detect_and_compute(&Tensor::zeros([1, 3, 16, 640], (Kind::Float, Device::Cpu)));
    assert!(matches!(err, Err(VisionError::Shape { .. })), "{err:?}");
    let err = model.forward(&Tensor::zeros([1, 3, 100, 64], (Kind::Float, Device::Cpu)));
    assert!(matches!(err, Err(VisionError::Shape { .. })), "{err:?}");

    let glue =
        LightGlue::load(&lightglue::Config::lighterglue_xfeat(), Device::Cpu).expect("weights");
    let k = Tensor::from_slice(&[10.0f32, 10.0, f32::NAN, 3.0]).view([2, 2]);
    let d = Tensor::zeros([2, 64], (Kind::Float, Device::Cpu));
    let good_k = Tensor::from_slice(&[10.0f32, 10.0, 20.0, 3.0]).view([2, 2]);
    let set = |k, s| KeypointSet {
        keypoints: k,
        descriptors: &d,
        image_size: s,
    };
    let err = glue.forward(&set(&k, (64, 64)), &set(&good_k, (64, 64)));
    assert!(
        matches!(err, Err(VisionError::Shape { .. })),
        "NaN keypoint: {err:?}"
    );
    let err = glue.forward(&set(&good_k, (8, 8)), &set(&good_k, (64, 64)));
    assert!(
        matches!(err, Err(VisionError::Shape { .. })),
        "keypoint outside the image: {err:?}"
    );
    let wrong_dim = Tensor::zeros([2, 128], (Kind::Float, Device::Cpu));
    let err = glue.forward(
        &KeypointSet {
            keypoints: &good_k,
            descriptors: &wrong_dim,
            image_size: (64, 64),
        },
        &set(&good_k, (64, 64)),
    );
    assert!(
        matches!(err, Err(VisionError::Shape { .. })),
        "wrong descriptor size: {err:?}"
    );
    // No keypoints on one side: no matches, no error.
    let none = Tensor::zeros([0, 2], (Kind::Float, Device::Cpu));
    let none_d = Tensor::zeros([0, 64], (Kind::Float, Device::Cpu));
    let out = glue
        .forward(
            &KeypointSet {
                keypoints: &none,
                descriptors: &none_d,
                image_size: (64, 64),
            },
            &set(&good_k, (64, 64)),
        )
        .expect("empty side");
    assert_eq!(out.matches.size(), vec![0, 2]);
}

#[test]
fn a_missing_weights_file_says_where_it_looked_and_what_to_do() {
    let config = xfeat::Config {
        weights: "/nonexistent/xfeat.safetensors".into(),
        ..Default::default()
    };
    let err = XFeat::load(&config, Device::Cpu).expect_err("no such file");
    let text = err.to_string();
    assert!(matches!(err, VisionError::WeightsMissing { .. }));
    assert!(
        text.contains("/nonexistent/xfeat.safetensors") && text.contains("scripts/setup.sh"),
        "{text}"
    );
    let config = lightglue::Config {
        weights: "/nonexistent/lg.safetensors".into(),
        ..lightglue::Config::aliked()
    };
    assert!(matches!(
        LightGlue::load(&config, Device::Cpu),
        Err(VisionError::WeightsMissing { .. })
    ));
}
