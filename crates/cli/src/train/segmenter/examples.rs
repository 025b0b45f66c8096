//! Training examples from the rendered scenes: a square crop of one view at a random scale,
//! photometric augmentation (colour, blur, noise, JPEG), and the instance masks inside it —
//! whole objects, their parts, the table and each of the G1's limbs, as SAM's data has every
//! granularity a click could mean.

use std::io::Cursor;

use anyhow::{Context, Result};
use image::codecs::jpeg::{JpegDecoder, JpegEncoder};
use image::{GrayImage, ImageDecoder, Rgb, RgbImage};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::LabelledView;

/// `augment:` settings; every key optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentConfig {
    /// Crop side as a multiple of the model input side, drawn log-uniformly: 1 shows the view's
    /// pixels at their size, 2 shrinks them by half.
    pub crop_scale: [f64; 2],
    /// ± brightness (added, 0..1 scale), contrast and saturation (factors 1 ± this), hue shift
    /// (fraction of a turn).
    pub brightness: f32,
    pub contrast: f32,
    pub saturation: f32,
    pub hue: f32,
    /// Chance of a Gaussian blur with σ up to `blur_sigma` pixels.
    pub blur_probability: f64,
    pub blur_sigma: f32,
    /// Chance of JPEG compression at a quality drawn in `jpeg_quality`.
    pub jpeg_probability: f64,
    pub jpeg_quality: [u8; 2],
    /// Std of added Gaussian pixel noise (0..1 scale), drawn up to this.
    pub noise: f32,
    /// Chance of a left–right flip.
    pub flip_probability: f64,
}

impl Default for AugmentConfig {
    fn default() -> Self {
        Self {
            crop_scale: [0.6, 1.8],
            brightness: 0.15,
            contrast: 0.3,
            saturation: 0.4,
            hue: 0.06,
            blur_probability: 0.3,
            blur_sigma: 1.5,
            jpeg_probability: 0.5,
            jpeg_quality: [35, 95],
            noise: 0.03,
            flip_probability: 0.5,
        }
    }
}

/// What a mask is of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InstanceKind {
    Object,
    Part,
    Table,
    Robot,
}

/// One ground-truth mask in an example (`side × side`, row-major).
#[derive(Debug, Clone)]
pub struct Instance {
    /// The label name (`cup_a`, `cup_a/handle`, `g1/left_arm`), for tests and debugging.
    #[cfg_attr(not(test), allow(dead_code))]
    pub name: String,
    pub kind: InstanceKind,
    /// The label name's object kind prefix (`cup` of `cup_a`), for per-category reports.
    pub mask: Vec<bool>,
}

/// One augmented crop and its masks.
pub struct Example {
    pub rgb: RgbImage,
    pub instances: Vec<Instance>,
}

/// The instance label sets of a scene: for each instance its label ids.
pub fn instance_labels(names: &[String]) -> Vec<(String, InstanceKind, Vec<u8>)> {
    let mut out: Vec<(String, InstanceKind, Vec<u8>)> = Vec::new();
    for (id, name) in names.iter().enumerate().skip(1) {
        let Ok(id) = u8::try_from(id) else { break };
        if name == "table" {
            out.push((name.clone(), InstanceKind::Table, vec![id]));
        } else if name.starts_with("g1/") {
            out.push((name.clone(), InstanceKind::Robot, vec![id]));
        } else {
            let object = name.split('/').next().unwrap_or(name);
            if name.contains('/') {
                out.push((name.clone(), InstanceKind::Part, vec![id]));
            }
            match out
                .iter_mut()
                .find(|(n, k, _)| *k == InstanceKind::Object && n == object)
            {
                Some((_, _, ids)) => ids.push(id),
                None => out.push((object.to_owned(), InstanceKind::Object, vec![id])),
            }
        }
    }
    // An object of one part only is its own part: keep the object alone.
    let objects: Vec<(String, usize)> = out
        .iter()
        .filter(|(_, k, _)| *k == InstanceKind::Object)
        .map(|(n, _, ids)| (n.clone(), ids.len()))
        .collect();
    out.retain(|(n, k, _)| {
        *k != InstanceKind::Part
            || objects
                .iter()
                .any(|(o, parts)| n.starts_with(&format!("{o}/")) && *parts > 1)
    });
    out
}

/// A crop of `view`, `side` pixels square at the model input, with the instances of at least
/// `min_area` pixels in it. `focus`: a view pixel the crop must contain (the ego view's gaze
/// neighbourhood); else anywhere.
pub fn make_example(
    view: &LabelledView,
    instances: &[(String, InstanceKind, Vec<u8>)],
    side: u32,
    min_area: usize,
    augment: &AugmentConfig,
    focus: Option<(f64, f64)>,
    rng: &mut ChaCha8Rng,
) -> Result<Example> {
    let (w, h) = view.rgb.dimensions();
    let [lo, hi] = augment.crop_scale;
    let scale = if hi > lo {
        (rng.random_range(lo.ln()..hi.ln())).exp()
    } else {
        lo
    };
    // Crop side in view pixels; the crop may hang over the border (padded).
    let crop = (f64::from(side) * scale).max(8.0);
    let (x0, y0) = match focus {
        Some((u, v)) => (
            u - crop * rng.random_range(0.2..0.8),
            v - crop * rng.random_range(0.2..0.8),
        ),
        None => (
            rng.random_range(-0.1 * crop..(f64::from(w) - 0.9 * crop).max(-0.1 * crop + 1.0)),
            rng.random_range(-0.1 * crop..(f64::from(h) - 0.9 * crop).max(-0.1 * crop + 1.0)),
        ),
    };
    let flip = rng.random_bool(augment.flip_probability.clamp(0.0, 1.0));
    let step = crop / f64::from(side);
    let n = side as usize;
    let mut rgb = RgbImage::from_pixel(side, side, Rgb([124, 116, 104]));
    let mut labels = GrayImage::new(side, side);
    let mut inside = vec![false; n * n];
    for r in 0..n {
        let sy = y0 + (r as f64 + 0.5) * step;
        if sy < 0.0 || sy >= f64::from(h) {
            continue;
        }
        for c in 0..n {
            let cc = if flip { n - 1 - c } else { c };
            let sx = x0 + (cc as f64 + 0.5) * step;
            if sx < 0.0 || sx >= f64::from(w) {
                continue;
            }
            let (px, py) = (sx as u32, sy as u32);
            labels.put_pixel(c as u32, r as u32, *view.labels.get_pixel(px, py));
            inside[r * n + c] = true;
        }
    }
    // Colour by area averaging when shrinking (a box filter over the source pixels), so the
    // crop looks like a resized image rather than a nearest-neighbour one.
    let half = (step / 2.0).max(0.5);
    for r in 0..n {
        for c in 0..n {
            if !inside[r * n + c] {
                continue;
            }
            let cc = if flip { n - 1 - c } else { c };
            let cx = x0 + (cc as f64 + 0.5) * step;
            let cy = y0 + (r as f64 + 0.5) * step;
            let (ax, bx) = (
                (cx - half).floor().max(0.0) as u32,
                ((cx + half).ceil() as u32).min(w),
            );
            let (ay, by) = (
                (cy - half).floor().max(0.0) as u32,
                ((cy + half).ceil() as u32).min(h),
            );
            let mut sum = [0u32; 3];
            let mut count = 0u32;
            for y in ay..by.max(ay + 1).min(h) {
                for x in ax..bx.max(ax + 1).min(w) {
                    let p = view.rgb.get_pixel(x, y).0;
                    for k in 0..3 {
                        sum[k] += u32::from(p[k]);
                    }
                    count += 1;
                }
            }
            if count > 0 {
                rgb.put_pixel(
                    c as u32,
                    r as u32,
                    Rgb(std::array::from_fn(|k| (sum[k] / count) as u8)),
                );
            }
        }
    }
    let rgb = photometric(rgb, augment, rng)?;
    let mut out = Vec::new();
    for (name, kind, ids) in instances {
        let mask: Vec<bool> = labels.as_raw().iter().map(|l| ids.contains(l)).collect();
        let area = mask.iter().filter(|&&m| m).count();
        if area >= min_area {
            out.push(Instance {
                name: name.clone(),
                kind: *kind,
                mask,
            });
        }
    }
    Ok(Example {
        rgb,
        instances: out,
    })
}

/// Colour jitter, blur, noise and JPEG, in that order (the camera's pipeline order).
fn photometric(mut rgb: RgbImage, a: &AugmentConfig, rng: &mut ChaCha8Rng) -> Result<RgbImage> {
    let sym = |rng: &mut ChaCha8Rng, x: f32| {
        if x > 0.0 {
            rng.random_range(-x..=x)
        } else {
            0.0
        }
    };
    let brightness = sym(rng, a.brightness);
    let contrast = 1.0 + sym(rng, a.contrast);
    let saturation = 1.0 + sym(rng, a.saturation);
    let hue = sym(rng, a.hue) * std::f32::consts::TAU;
    let noise = if a.noise > 0.0 {
        rng.random_range(0.0..a.noise)
    } else {
        0.0
    };
    // Hue rotation about the grey axis (a rotation matrix in RGB space).
    let (s, c) = hue.sin_cos();
    let k = 1.0 / 3.0;
    let sq = (1.0f32 / 3.0).sqrt();
    let m = [
        [
            c + (1.0 - c) * k,
            k * (1.0 - c) - sq * s,
            k * (1.0 - c) + sq * s,
        ],
        [
            k * (1.0 - c) + sq * s,
            c + k * (1.0 - c),
            k * (1.0 - c) - sq * s,
        ],
        [
            k * (1.0 - c) - sq * s,
            k * (1.0 - c) + sq * s,
            c + k * (1.0 - c),
        ],
    ];
    let normal = rand_distr_normal();
    for p in rgb.pixels_mut() {
        let x: [f32; 3] = std::array::from_fn(|i| f32::from(p.0[i]) / 255.0);
        let mut y: [f32; 3] =
            std::array::from_fn(|i| m[i][0] * x[0] + m[i][1] * x[1] + m[i][2] * x[2]);
        let grey = 0.299 * y[0] + 0.587 * y[1] + 0.114 * y[2];
        for v in &mut y {
            *v = grey + saturation * (*v - grey);
            *v = 0.5 + contrast * (*v - 0.5) + brightness;
            if noise > 0.0 {
                *v += noise * normal(rng);
            }
        }
        p.0 = std::array::from_fn(|i| (y[i].clamp(0.0, 1.0) * 255.0).round() as u8);
    }
    if rng.random_bool(a.blur_probability.clamp(0.0, 1.0)) && a.blur_sigma > 0.3 {
        let sigma = rng.random_range(0.3..a.blur_sigma);
        rgb = imageproc::filter::gaussian_blur_f32(&rgb, sigma);
    }
    if rng.random_bool(a.jpeg_probability.clamp(0.0, 1.0)) {
        let [lo, hi] = a.jpeg_quality;
        let quality = rng.random_range(lo.min(hi)..=hi.max(lo)).clamp(1, 100);
        let mut bytes = Vec::new();
        JpegEncoder::new_with_quality(&mut bytes, quality)
            .encode_image(&rgb)
            .context("JPEG-encoding a training crop")?;
        let decoder = JpegDecoder::new(Cursor::new(bytes)).context("decoding the crop")?;
        let (w, h) = decoder.dimensions();
        let mut buf = vec![0u8; decoder.total_bytes() as usize];
        decoder.read_image(&mut buf).context("decoding the crop")?;
        rgb = RgbImage::from_raw(w, h, buf).context("JPEG crop size")?;
    }
    Ok(rgb)
}

/// A standard normal draw (Box–Muller), without pulling in rand_distr.
fn rand_distr_normal() -> impl Fn(&mut ChaCha8Rng) -> f32 {
    |rng: &mut ChaCha8Rng| {
        let u1: f32 = rng.random_range(f32::EPSILON..1.0);
        let u2: f32 = rng.random::<f32>();
        (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_gather_their_parts_and_single_part_objects_stand_alone() {
        let names: Vec<String> = [
            "background",
            "table",
            "cup_a/body",
            "cup_a/rim",
            "bun_b/top",
            "croissant_c",
            "g1/left_arm",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let got = instance_labels(&names);
        let find = |n: &str| {
            got.iter()
                .find(|(name, _, _)| name == n)
                .map(|(_, k, ids)| (*k, ids.clone()))
        };
        assert_eq!(find("table"), Some((InstanceKind::Table, vec![1])));
        assert_eq!(find("cup_a"), Some((InstanceKind::Object, vec![2, 3])));
        assert_eq!(find("cup_a/rim"), Some((InstanceKind::Part, vec![3])));
        assert_eq!(find("bun_b"), Some((InstanceKind::Object, vec![4])));
        assert_eq!(
            find("bun_b/top"),
            None,
            "a one-part object is not also its part"
        );
        assert_eq!(find("croissant_c"), Some((InstanceKind::Object, vec![5])));
        assert_eq!(find("g1/left_arm"), Some((InstanceKind::Robot, vec![6])));
    }

    #[test]
    fn a_crop_keeps_labels_aligned_with_colours() {
        // Left half red with label 1, right half blue with label 2.
        let mut rgb = RgbImage::new(64, 48);
        let mut labels = GrayImage::new(64, 48);
        for (x, y, p) in rgb.enumerate_pixels_mut() {
            let left = x < 32;
            *p = if left {
                Rgb([255, 0, 0])
            } else {
                Rgb([0, 0, 255])
            };
            labels.put_pixel(x, y, image::Luma([if left { 1 } else { 2 }]));
        }
        let view = LabelledView { rgb, labels };
        let names: Vec<String> = ["background", "a", "b"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let instances = instance_labels(&names);
        let augment = AugmentConfig {
            brightness: 0.0,
            contrast: 0.0,
            saturation: 0.0,
            hue: 0.0,
            blur_probability: 0.0,
            jpeg_probability: 0.0,
            noise: 0.0,
            crop_scale: [1.0, 1.0],
            ..AugmentConfig::default()
        };
        use rand::SeedableRng;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let ex =
                make_example(&view, &instances, 32, 1, &augment, None, &mut rng).expect("crop");
            for inst in &ex.instances {
                let want = if inst.name == "a" {
                    [255, 0, 0]
                } else {
                    [0, 0, 255]
                };
                // Colours are box-filtered over each output pixel's footprint and labels taken
                // at its centre, so a pixel on the boundary may blend both sides: check the
                // pixels whose 8 neighbours carry the same label.
                let at = |x: i64, y: i64| {
                    !(0..32).contains(&x)
                        || !(0..32).contains(&y)
                        || inst.mask[(y * 32 + x) as usize]
                };
                for (i, &m) in inst.mask.iter().enumerate() {
                    let (x, y) = ((i % 32) as i64, (i / 32) as i64);
                    let interior = (-1..=1).all(|dy| (-1..=1).all(|dx| at(x + dx, y + dy)));
                    if m && interior {
                        let p = ex.rgb.get_pixel(x as u32, y as u32).0;
                        assert_eq!(p, want, "{} at {i}", inst.name);
                    }
                }
            }
        }
    }
}
