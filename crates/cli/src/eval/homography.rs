//! Cases from real photographs with exact ground truth: the robot view is the ego view under a
//! known plane homography, so a matcher's `p_t` can be scored to the pixel.
//!
//! For every photo and every in-plane rotation, `pairs_per_image` pairs are drawn from the
//! pair's own ChaCha stream `(seed, photo, rotation, pair)`:
//!
//! - the **ego** image is the photo resized (Lanczos3) so that its long side is `ego_side` px;
//! - the **robot** image is 640 × 480, the ego image warped (bilinear, black outside the photo) by
//!   `H = T(robot centre + t) · R(angle ± 10°) · S(0.5–0.9) · T(−ego centre) · P`, where `P` moves
//!   the ego image's four corners by up to 8 % of its width / height each (a mild perspective),
//!   `S` scales ego pixels to robot pixels (0.5–0.9 robot px per ego px) and `t` shifts the
//!   image; draws that leave less than 70 % of the robot frame covered by the photo are redrawn;
//! - gaze points are drawn uniformly, without replacement, over the ego pixels that are photo
//!   content (not the black vignette of a fisheye frame: luma ≥ [`MIN_LUMA`]) and whose image
//!   `H(gaze)` lies at least [`BORDER_PX`] robot pixels inside the robot frame and inside the
//!   photo's footprint there (the four points [`BORDER_PX`] away map back into the ego image).
//!
//! Coordinates use the convention of the other cases: (0, 0) is the top-left corner of the
//! top-left pixel, its centre (0.5, 0.5). The gaze is a pixel centre `(col + 0.5, row + 0.5)` and
//! the ground truth is `H(gaze)` (kept in the record, row-major, as `homography`). The angle turns
//! the content clockwise on screen (image y points down): at 90° the ego image's top is on the
//! robot image's right.

use std::path::Path;

use anyhow::{Context, Result, bail, ensure};
use image::{Rgb, RgbImage, imageops::FilterType};
use imageproc::geometric_transformations::{Interpolation, Projection, warp_into};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::cases::{CaseRecord, prediction_paths};

/// Size of the robot image, pixels (the G1's D435 colour stream).
pub const ROBOT_SIZE: [u32; 2] = [640, 480];
/// Smallest distance of a gaze point's ground truth from the robot frame's border and from the
/// edge of the photo's footprint in it, robot pixels.
pub const BORDER_PX: f64 = 16.0;
/// Smallest fraction of robot pixels that must show the photo.
pub const MIN_COVERAGE: f64 = 0.7;
/// Uniform jitter of the in-plane rotation around the case's angle, degrees.
pub const ANGLE_JITTER_DEG: f64 = 10.0;
/// Range of the ego→robot scale, robot pixels per ego pixel.
pub const SCALE_RANGE: [f64; 2] = [0.5, 0.9];
/// Largest corner displacement of the perspective part, as a fraction of the ego side.
pub const PERSPECTIVE_FRACTION: f64 = 0.08;
/// Largest shift of the warped ego centre from the robot centre, as a fraction of the robot side.
pub const TRANSLATION_FRACTION: f64 = 0.25;
/// Gaze pixels darker than this (BT.601 luma, 0–255) are taken for the black vignette of a
/// fisheye frame (Aria RGB) and never drawn.
pub const MIN_LUMA: u8 = 12;
/// Draws of the homography per pair before generation fails.
const MAX_ATTEMPTS: usize = 2000;

/// What to generate.
#[derive(Debug, Clone)]
pub struct HomographyOptions {
    /// In-plane rotations, degrees (one category `homography_rot{angle}` each).
    pub rotations: Vec<i32>,
    /// Pairs per photo and rotation.
    pub pairs_per_image: usize,
    /// Long side of the ego image, pixels.
    pub ego_side: u32,
    /// Gaze points per pair.
    pub points: usize,
    /// Seed of every draw.
    pub seed: u64,
}

/// The random parts of one pair's homography.
#[derive(Debug, Clone, PartialEq)]
pub struct WarpParams {
    /// In-plane rotation, degrees, clockwise on screen.
    pub angle_deg: f64,
    /// Robot pixels per ego pixel.
    pub scale: f64,
    /// Displacement of the ego corners (top-left, top-right, bottom-right, bottom-left), ego px.
    pub corner_shift: [[f64; 2]; 4],
    /// Where the ego centre lands, relative to the robot centre, robot px.
    pub translation: [f64; 2],
}

/// Applies `h` to a point.
pub fn apply(h: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    let v = h * Vector3::new(p[0], p[1], 1.0);
    [v.x / v.z, v.y / v.z]
}

fn translation(t: [f64; 2]) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, t[0], 0.0, 1.0, t[1], 0.0, 0.0, 1.0)
}

/// The homography taking the four points `from` to `to` (`None` when degenerate).
pub fn from_four_points(from: [[f64; 2]; 4], to: [[f64; 2]; 4]) -> Option<Matrix3<f64>> {
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for (i, (p, q)) in from.iter().zip(&to).enumerate() {
        let [x, y] = *p;
        let [u, v] = *q;
        let r = 2 * i;
        a.row_mut(r)
            .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        a.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]);
        b[r] = u;
        b[r + 1] = v;
    }
    let h = a.lu().solve(&b)?;
    Some(Matrix3::new(
        h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0,
    ))
}

/// The ego→robot homography of `params` (pixel-corner coordinates in both images).
pub fn build_homography(
    ego: [u32; 2],
    robot: [u32; 2],
    params: &WarpParams,
) -> Option<Matrix3<f64>> {
    let (w, h) = (f64::from(ego[0]), f64::from(ego[1]));
    let corners = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]];
    let shifted = std::array::from_fn(|k| {
        [
            corners[k][0] + params.corner_shift[k][0],
            corners[k][1] + params.corner_shift[k][1],
        ]
    });
    let perspective = from_four_points(corners, shifted)?;
    let (s, c) = params.angle_deg.to_radians().sin_cos();
    // Exact quarter turns, so that 90° and 180° are exact permutations of the axes.
    let round = |v: f64| if v.abs() < 1e-12 { 0.0 } else { v };
    let (s, c) = (round(s), round(c));
    let rotation = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    let scale = Matrix3::new(
        params.scale,
        0.0,
        0.0,
        0.0,
        params.scale,
        0.0,
        0.0,
        0.0,
        1.0,
    );
    let to_robot = translation([
        0.5 * f64::from(robot[0]) + params.translation[0],
        0.5 * f64::from(robot[1]) + params.translation[1],
    ]);
    let h = to_robot * rotation * scale * translation([-0.5 * w, -0.5 * h]) * perspective;
    Some(h / h[(2, 2)])
}

/// Renders the robot view: `ego` warped by `h` (pixel-corner convention) into a `robot`-sized
/// image, bilinear, black outside the photo.
pub fn render_robot(ego: &RgbImage, h: &Matrix3<f64>, robot: [u32; 2]) -> Result<RgbImage> {
    // imageproc samples at integer coordinates = pixel centres: shift by half a pixel each side.
    let index = translation([-0.5, -0.5]) * h * translation([0.5, 0.5]);
    let m: [f32; 9] = std::array::from_fn(|k| index[(k / 3, k % 3)] as f32);
    let projection = Projection::from_matrix(m).context("the homography is not invertible")?;
    let mut out = RgbImage::new(robot[0], robot[1]);
    warp_into(
        ego,
        &projection,
        Interpolation::Bilinear,
        Rgb([0, 0, 0]),
        &mut out,
    );
    Ok(out)
}

/// Whether a point lies inside a `size` image.
fn inside(p: [f64; 2], size: [u32; 2]) -> bool {
    (0.0..f64::from(size[0])).contains(&p[0]) && (0.0..f64::from(size[1])).contains(&p[1])
}

/// Fraction of robot pixels (centres, on a 2-pixel grid) whose preimage lies in the ego image.
pub fn coverage(h_inv: &Matrix3<f64>, ego: [u32; 2], robot: [u32; 2]) -> f64 {
    let mut hits = 0usize;
    let mut total = 0usize;
    for y in (0..robot[1]).step_by(2) {
        for x in (0..robot[0]).step_by(2) {
            total += 1;
            if inside(apply(h_inv, [f64::from(x) + 0.5, f64::from(y) + 0.5]), ego) {
                hits += 1;
            }
        }
    }
    hits as f64 / total.max(1) as f64
}

/// Draws one pair's homography parameters (not yet checked for coverage).
fn draw_params(rng: &mut ChaCha8Rng, angle: i32, ego: [u32; 2], robot: [u32; 2]) -> WarpParams {
    let sym = |rng: &mut ChaCha8Rng, half: f64| rng.random_range(-half..=half);
    let angle_deg = f64::from(angle) + sym(rng, ANGLE_JITTER_DEG);
    let scale = rng.random_range(SCALE_RANGE[0]..=SCALE_RANGE[1]);
    let corner_shift = std::array::from_fn(|_| {
        [
            sym(rng, PERSPECTIVE_FRACTION * f64::from(ego[0])),
            sym(rng, PERSPECTIVE_FRACTION * f64::from(ego[1])),
        ]
    });
    let translation = [
        sym(rng, TRANSLATION_FRACTION * f64::from(robot[0])),
        sym(rng, TRANSLATION_FRACTION * f64::from(robot[1])),
    ];
    WarpParams {
        angle_deg,
        scale,
        corner_shift,
        translation,
    }
}

/// Draws a homography whose robot frame is covered at least [`MIN_COVERAGE`] by the photo.
pub fn draw_homography(
    rng: &mut ChaCha8Rng,
    angle: i32,
    ego: [u32; 2],
    robot: [u32; 2],
) -> Result<(Matrix3<f64>, f64)> {
    for _ in 0..MAX_ATTEMPTS {
        let params = draw_params(rng, angle, ego, robot);
        let Some(h) = build_homography(ego, robot, &params) else {
            continue;
        };
        let Some(h_inv) = h.try_inverse() else {
            continue;
        };
        let covered = coverage(&h_inv, ego, robot);
        if covered >= MIN_COVERAGE {
            return Ok((h, covered));
        }
    }
    bail!(
        "no homography covering {:.0} % of the robot frame in {MAX_ATTEMPTS} draws (ego {}x{}: \
         at 0.5-0.9 robot px per ego px the ego image needs about 800 px a side; raise --ego-side)",
        100.0 * MIN_COVERAGE,
        ego[0],
        ego[1]
    )
}

/// The ego pixels `(col, row)` a gaze point may be drawn from (see the module docs).
pub fn eligible_pixels(ego: &RgbImage, h: &Matrix3<f64>, robot: [u32; 2]) -> Vec<(u32, u32)> {
    let Some(h_inv) = h.try_inverse() else {
        return Vec::new();
    };
    let size = [ego.width(), ego.height()];
    let (rw, rh) = (f64::from(robot[0]), f64::from(robot[1]));
    let mut out = Vec::new();
    for (col, row, pixel) in ego.enumerate_pixels() {
        let [r, g, b] = pixel.0.map(u32::from);
        if (299 * r + 587 * g + 114 * b) / 1000 < u32::from(MIN_LUMA) {
            continue;
        }
        let q = apply(h, [f64::from(col) + 0.5, f64::from(row) + 0.5]);
        let in_frame = (BORDER_PX..=rw - BORDER_PX).contains(&q[0])
            && (BORDER_PX..=rh - BORDER_PX).contains(&q[1]);
        if !in_frame {
            continue;
        }
        let footprint = [
            [BORDER_PX, 0.0],
            [-BORDER_PX, 0.0],
            [0.0, BORDER_PX],
            [0.0, -BORDER_PX],
        ]
        .iter()
        .all(|d| inside(apply(&h_inv, [q[0] + d[0], q[1] + d[1]]), size));
        if footprint {
            out.push((col, row));
        }
    }
    out
}

/// A file-name-safe stem of a photo path.
fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The photo resized so that its long side is `side` pixels.
pub fn ego_image(photo: &RgbImage, side: u32) -> RgbImage {
    let (w, h) = photo.dimensions();
    let long = w.max(h).max(1);
    let fit = |v: u32| ((f64::from(v) * f64::from(side) / f64::from(long)).round() as u32).max(1);
    let (ew, eh) = (fit(w), fit(h));
    if (ew, eh) == (w, h) {
        photo.clone()
    } else {
        image::imageops::resize(photo, ew, eh, FilterType::Lanczos3)
    }
}

/// The RNG of one pair: independent of every other pair and of the option lists' lengths.
fn pair_rng(seed: u64, photo: usize, rotation: usize, pair: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((photo as u64) << 40) | ((rotation as u64) << 20) | pair as u64);
    rng
}

/// Writes the homography cases of `photos` under `out/homography/`.
pub fn generate_homography(
    photos: &[impl AsRef<Path>],
    out: &Path,
    options: &HomographyOptions,
) -> Result<Vec<CaseRecord>> {
    ensure!(!photos.is_empty(), "--homography needs at least one image");
    ensure!(!options.rotations.is_empty(), "--rotations is empty");
    ensure!(options.ego_side >= 64, "--ego-side must be at least 64");
    let robot = ROBOT_SIZE;
    let mut counters = std::collections::BTreeMap::<String, usize>::new();
    let mut records = Vec::new();
    for (p, photo_path) in photos.iter().enumerate() {
        let photo_path = photo_path.as_ref();
        let photo = image::open(photo_path)
            .with_context(|| format!("reading {}", photo_path.display()))?
            .to_rgb8();
        let ego = ego_image(&photo, options.ego_side);
        let ego_size = [ego.width(), ego.height()];
        let name = format!("{p:02}_{}", stem(photo_path));
        for (r, &angle) in options.rotations.iter().enumerate() {
            let category = format!("homography_rot{angle}");
            for k in 0..options.pairs_per_image {
                let mut rng = pair_rng(options.seed, p, r, k);
                let (h, covered) = draw_homography(&mut rng, angle, ego_size, robot)
                    .with_context(|| format!("{}", photo_path.display()))?;
                let robot_image = render_robot(&ego, &h, robot)?;
                let eligible = eligible_pixels(&ego, &h, robot);
                ensure!(
                    !eligible.is_empty(),
                    "{}: no ego pixel maps inside the robot frame",
                    photo_path.display()
                );
                let pair_dir = format!("homography/{name}_rot{angle}_{k}");
                let dir = out.join(&pair_dir);
                std::fs::create_dir_all(&dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
                ego.save(dir.join("ego.png"))
                    .with_context(|| format!("writing {pair_dir}/ego.png"))?;
                robot_image
                    .save(dir.join("robot.png"))
                    .with_context(|| format!("writing {pair_dir}/robot.png"))?;
                let n = options.points.min(eligible.len());
                let picks = rand::seq::index::sample(&mut rng, eligible.len(), n);
                eprintln!(
                    "homography: {pair_dir}: ego {}x{}, {:.0} % of the robot frame covered, {} of {} ego pixels eligible",
                    ego_size[0],
                    ego_size[1],
                    100.0 * covered,
                    eligible.len(),
                    ego_size[0] as usize * ego_size[1] as usize
                );
                let matrix: [f64; 9] = std::array::from_fn(|i| h[(i / 3, i % 3)]);
                for i in picks {
                    let (col, row) = eligible[i];
                    let gaze = [f64::from(col) + 0.5, f64::from(row) + 0.5];
                    let index = counters.entry(category.clone()).or_default();
                    let case = format!("{category}-{index:03}");
                    *index += 1;
                    let (out_json, out_mask) = prediction_paths(&case);
                    records.push(CaseRecord {
                        case,
                        category: category.clone(),
                        suite: "homography".to_owned(),
                        ego: format!("{pair_dir}/ego.png"),
                        gaze: [gaze[0] as f32, gaze[1] as f32],
                        robot: format!("{pair_dir}/robot.png"),
                        out_json,
                        out_mask,
                        gt_mask: None,
                        gt_part_mask: None,
                        gt_point: Some(apply(&h, gaze)),
                        gt_ego_mask: None,
                        target: None,
                        target_part: None,
                        distractors: Vec::new(),
                        ego_camera: None,
                        robot_camera: None,
                        ego_size: Some(ego_size),
                        gt_pixels: None,
                        gt_ego_pixels: None,
                        gt_part_pixels: None,
                        gt_ego_part_pixels: None,
                        homography: Some(matrix),
                    });
                }
            }
        }
    }
    Ok(records)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(angle_deg: f64) -> WarpParams {
        WarpParams {
            angle_deg,
            scale: 0.5,
            corner_shift: [[0.0; 2]; 4],
            translation: [0.0; 2],
        }
    }

    /// A textured, lit synthetic photo.
    fn photo(w: u32, h: u32) -> RgbImage {
        RgbImage::from_fn(w, h, |x, y| {
            let v = |a: u32, b: u32| (40 + (a * 37 + b * 91 + (a * b) % 53) % 200) as u8;
            Rgb([v(x, y), v(y, x), v(x + y, 7)])
        })
    }

    #[test]
    fn ground_truth_of_a_known_homography_is_exact() {
        // scale 0.5 about the centres: ego (w/2, h/2) -> robot centre, corners map accordingly
        let h = build_homography([800, 600], ROBOT_SIZE, &params(0.0)).expect("h");
        let close =
            |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9;
        assert!(close(apply(&h, [400.0, 300.0]), [320.0, 240.0]));
        assert!(close(apply(&h, [0.0, 0.0]), [120.0, 90.0]));
        assert!(close(apply(&h, [10.5, 20.5]), [125.25, 100.25]));
        // a quarter turn clockwise on screen: +x goes to +y
        let h = build_homography([800, 600], ROBOT_SIZE, &params(90.0)).expect("h");
        assert!(close(apply(&h, [600.0, 300.0]), [320.0, 340.0]));
        // four-point fit reproduces its points
        let from = [[0.0, 0.0], [100.0, 0.0], [100.0, 80.0], [0.0, 80.0]];
        let to = [[3.0, 5.0], [97.0, -2.0], [110.0, 90.0], [-4.0, 77.0]];
        let p = from_four_points(from, to).expect("fit");
        for (a, b) in from.iter().zip(&to) {
            let q = apply(&p, *a);
            assert!((q[0] - b[0]).abs() < 1e-9 && (q[1] - b[1]).abs() < 1e-9);
        }
    }

    /// Centroid of the pure white pixels of an image.
    fn white_centroid(image: &RgbImage) -> Option<[f64; 2]> {
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for (x, y, p) in image.enumerate_pixels() {
            if p.0.iter().all(|&c| c >= 250) {
                sx += f64::from(x) + 0.5;
                sy += f64::from(y) + 0.5;
                n += 1.0;
            }
        }
        (n > 0.0).then(|| [sx / n, sy / n])
    }

    #[test]
    fn rotations_turn_the_content_clockwise_and_land_where_the_ground_truth_says() {
        // grey photo with a white 6x6 block near the top centre
        let mut ego = RgbImage::from_pixel(400, 300, Rgb([100, 100, 100]));
        for y in 30..36 {
            for x in 197..203 {
                ego.put_pixel(x, y, Rgb([255, 255, 255]));
            }
        }
        let mark = [200.0, 33.0];
        let centre = [320.0, 240.0];
        for (angle, expect) in [(0, [0.0, -1.0]), (90, [1.0, 0.0]), (180, [0.0, 1.0])] {
            let mut p = params(f64::from(angle));
            p.scale = 1.0;
            let h = build_homography([400, 300], ROBOT_SIZE, &p).expect("h");
            let robot = render_robot(&ego, &h, ROBOT_SIZE).expect("render");
            let found = white_centroid(&robot).expect("the mark is visible");
            let gt = apply(&h, mark);
            assert!(
                (found[0] - gt[0]).abs() < 0.5 && (found[1] - gt[1]).abs() < 0.5,
                "{angle}°: mark at {found:?}, ground truth {gt:?}"
            );
            let d = [found[0] - centre[0], found[1] - centre[1]];
            let norm = d[0].hypot(d[1]);
            assert!(
                (d[0] / norm - expect[0]).abs() < 0.05 && (d[1] / norm - expect[1]).abs() < 0.05,
                "{angle}°: mark direction {d:?}, expected {expect:?}"
            );
        }
    }

    #[test]
    fn warped_pixels_match_their_ground_truth_under_perspective() {
        // a smooth photo, so bilinear sampling at H(p) reproduces the ego pixel closely
        let ego = RgbImage::from_fn(1024, 768, |x, y| {
            let f = |a: f64| (127.0 + 100.0 * a.sin()) as u8;
            Rgb([
                f(f64::from(x) / 23.0),
                f(f64::from(y) / 17.0),
                f(f64::from(x + y) / 31.0),
            ])
        });
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (h, _) = draw_homography(&mut rng, 90, [1024, 768], ROBOT_SIZE).expect("h");
        let robot = render_robot(&ego, &h, ROBOT_SIZE).expect("render");
        let eligible = eligible_pixels(&ego, &h, ROBOT_SIZE);
        assert!(eligible.len() > 1000);
        let mut worst = 0i32;
        for &(col, row) in eligible.iter().step_by(97) {
            let q = apply(&h, [f64::from(col) + 0.5, f64::from(row) + 0.5]);
            let a = ego.get_pixel(col, row).0;
            let b = robot.get_pixel(q[0].floor() as u32, q[1].floor() as u32).0;
            // nearest robot pixel of a smooth image: within a pixel's change (~8 grey levels)
            for k in 0..3 {
                worst = worst.max((i32::from(a[k]) - i32::from(b[k])).abs());
            }
        }
        assert!(
            worst <= 16,
            "largest colour difference at the ground truth: {worst}"
        );
    }

    fn options(seed: u64) -> HomographyOptions {
        HomographyOptions {
            rotations: vec![0, 90, 180],
            pairs_per_image: 2,
            ego_side: 800,
            points: 20,
            seed,
        }
    }

    fn generate(dir: &Path, seed: u64) -> Vec<CaseRecord> {
        let path = dir.join("photo.png");
        if !path.exists() {
            photo(400, 300).save(&path).expect("photo");
        }
        generate_homography(&[&path], &dir.join("out"), &options(seed)).expect("cases")
    }

    #[test]
    fn every_ground_truth_is_in_frame_and_categories_follow_the_rotations() {
        let dir = tempfile::tempdir().expect("tempdir");
        let records = generate(dir.path(), 0);
        assert_eq!(records.len(), 3 * 2 * 20);
        let [rw, rh] = ROBOT_SIZE.map(f64::from);
        for r in &records {
            let gt = r.gt_point.expect("gt");
            assert!(
                (BORDER_PX..=rw - BORDER_PX).contains(&gt[0])
                    && (BORDER_PX..=rh - BORDER_PX).contains(&gt[1]),
                "{}: {gt:?}",
                r.case
            );
            let m = r.homography.expect("homography");
            let h = Matrix3::from_row_slice(&m);
            let again = apply(&h, [f64::from(r.gaze[0]), f64::from(r.gaze[1])]);
            assert_eq!(again, gt);
            assert_eq!(r.ego_size, Some([800, 600]));
            assert!(r.gt_mask.is_none() && r.gt_part_mask.is_none());
            let robot =
                image::image_dimensions(dir.path().join("out").join(&r.robot)).expect("robot");
            assert_eq!(robot, (640, 480));
        }
        let categories: std::collections::BTreeSet<_> =
            records.iter().map(|r| r.category.as_str()).collect();
        assert_eq!(
            categories.into_iter().collect::<Vec<_>>(),
            ["homography_rot0", "homography_rot180", "homography_rot90"]
        );
        assert_eq!(records[0].case, "homography_rot0-000");
        assert!(records.iter().all(|r| r.suite == "homography"));
    }

    #[test]
    fn deterministic_for_a_seed() {
        let dir = tempfile::tempdir().expect("tempdir");
        let a = generate(dir.path(), 7);
        let robot_a = std::fs::read(dir.path().join("out").join(&a[0].robot)).expect("png");
        let b = generate(dir.path(), 7);
        let robot_b = std::fs::read(dir.path().join("out").join(&b[0].robot)).expect("png");
        assert_eq!(a, b);
        assert_eq!(robot_a, robot_b);
        let c = generate(dir.path(), 8);
        assert_ne!(a[0].homography, c[0].homography);
        assert_ne!(a[0].gaze, c[0].gaze);
    }

    #[test]
    fn the_vignette_is_never_a_gaze_point() {
        // black photo with a lit disc in the middle (a fisheye frame)
        let ego = RgbImage::from_fn(256, 256, |x, y| {
            let d = (f64::from(x) - 128.0).hypot(f64::from(y) - 128.0);
            if d < 80.0 {
                Rgb([120, 130, 140])
            } else {
                Rgb([3, 3, 3])
            }
        });
        let h = build_homography([256, 256], ROBOT_SIZE, &params(0.0)).expect("h");
        let eligible = eligible_pixels(&ego, &h, ROBOT_SIZE);
        assert!(!eligible.is_empty());
        assert!(eligible.iter().all(|&(x, y)| {
            (f64::from(x) + 0.5 - 128.0).hypot(f64::from(y) + 0.5 - 128.0) < 81.0
        }));
    }
}
