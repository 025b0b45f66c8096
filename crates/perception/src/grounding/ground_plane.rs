//! The table plane seen from above in both views, where the cameras' geometry is known.
//!
//! With a camera's intrinsics and the direction of gravity in its frame, every pixel below the
//! horizon has a ray that meets the horizontal plane under the camera; dividing by the ray's
//! vertical component gives the point's plane coordinates in units of the camera's height above
//! the plane (a homography of the pixels: [`GroundFrame`]). Two views of one table top then
//! differ only by a turn about the vertical, a shift and a scale (the ratio of the two heights):
//! a similarity, fixed by two object pairs where a homography of pixels needs four. A scene of
//! two look-alikes and two other objects is thereby over-determined twice instead of not at all.

use gaze2act_messages::{CameraGeometry, PixelPoint};
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::{PI, TAU};

use super::transfer::{Homography, MapLimits, PlaneMap};
use crate::{Mask, PerceptionError};

/// Both views' camera geometry, for one grounding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cameras {
    pub ego: CameraGeometry,
    pub robot: CameraGeometry,
}

impl Cameras {
    /// The views' plane frames; an error names the camera whose values are unusable.
    pub(crate) fn frames(
        &self,
        scale: [f32; 2],
        max_distance: f32,
    ) -> Result<GroundFrames, PerceptionError> {
        Ok(GroundFrames {
            ego: GroundFrame::new("ego camera", &self.ego)?,
            robot: GroundFrame::new("robot camera", &self.robot)?,
            scale,
            max_distance: f64::from(max_distance),
        })
    }
}

/// Pixels to plane coordinates of one camera: `R · K⁻¹`, `R` turning the camera frame so that
/// gravity is its third axis.
#[derive(Debug, Clone)]
pub(crate) struct GroundFrame {
    to_plane: Matrix3<f64>,
    from_plane: Matrix3<f64>,
}

/// Rays this close to the horizon (vertical component per unit forward) meet the plane too
/// far away to mean anything.
const MIN_DOWNWARD: f64 = 1e-3;

/// Half the angular width of the widest footprint taken as a disc (radians): beyond it the
/// disc's distance grows without bound.
const MAX_HALF_WIDTH: f64 = 0.6;

impl GroundFrame {
    fn new(what: &'static str, camera: &CameraGeometry) -> Result<Self, PerceptionError> {
        let invalid = |reason: String| PerceptionError::Invalid { what, reason };
        if let Some(problem) = camera.problem() {
            return Err(invalid(problem));
        }
        let [fx, fy] = camera.focal_px.map(f64::from);
        let [cx, cy] = camera.principal_px.map(f64::from);
        let k_inv = Matrix3::new(
            1.0 / fx,
            0.0,
            -cx / fx,
            0.0,
            1.0 / fy,
            -cy / fy,
            0.0,
            0.0,
            1.0,
        );
        let down = Vector3::from(camera.gravity.map(f64::from)).normalize();
        // The plane's first axis is the camera's x made horizontal; a camera looking straight
        // down its own x axis is no view of a table (its y stands in).
        let horizontal = |a: Vector3<f64>| a - down * a.dot(&down);
        let x = [Vector3::x(), Vector3::y()]
            .into_iter()
            .map(horizontal)
            .find(|a| a.norm() > 1e-6)
            .ok_or_else(|| invalid("gravity is degenerate".into()))?
            .normalize();
        let y = down.cross(&x);
        let turn = Matrix3::from_rows(&[x.transpose(), y.transpose(), down.transpose()]);
        let to_plane = turn * k_inv;
        let from_plane = to_plane
            .try_inverse()
            .ok_or_else(|| invalid("the intrinsics are singular".into()))?;
        Ok(Self {
            to_plane,
            from_plane,
        })
    }

    /// Plane coordinates of pixel `p` (camera heights), `None` at or above the horizon.
    pub(crate) fn to_plane(&self, p: PixelPoint) -> Option<(f64, f64)> {
        let r = self.to_plane * Vector3::new(f64::from(p.u), f64::from(p.v), 1.0);
        (r.z > MIN_DOWNWARD * r.xy().norm().max(1.0)).then(|| (r.x / r.z, r.y / r.z))
    }

    /// Where the object of `mask` stands: its footprint, the centre seen as a pixel. An
    /// object's centroid is above the table, and its ray meets the plane behind the object by
    /// a distance that depends on the view; the footprint does not. Taken as a disc: its
    /// nearest point is the mask's nearest ray-plane point (the object's bottom edge), its
    /// radius follows from the mask's angular width about the camera's vertical. Only the
    /// mask's largest piece counts. `None` when no pixel of it is below the horizon, or when
    /// it stands farther than `max_distance` camera heights away: a pixel's error moves a point
    /// at distance d by (1 + d²) heights per focal length, so far objects are poorly placed
    /// (and the floor beyond the table looks like a table seen from far away).
    pub(crate) fn foot(&self, mask: &Mask, max_distance: f64) -> Option<Footprint> {
        // A stray speck below the object would be taken for its bottom edge.
        let mask = &mask.largest_component();
        let bbox = mask.bbox()?;
        let ray = |x: u32, y: u32| {
            self.to_plane * Vector3::new(f64::from(x) + 0.5, f64::from(y) + 0.5, 1.0)
        };
        let centre = mask.centroid()?;
        let axis = self.to_plane * Vector3::new(f64::from(centre.u), f64::from(centre.v), 1.0);
        let heading = axis.y.atan2(axis.x);
        let (mut lo, mut hi, mut near) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
        for y in bbox.y0..bbox.y1 {
            for x in (bbox.x0..bbox.x1).filter(|&x| mask.get(x, y)) {
                let r = ray(x, y);
                let turn = (r.y.atan2(r.x) - heading + PI).rem_euclid(TAU) - PI;
                lo = lo.min(turn);
                hi = hi.max(turn);
                if r.z > MIN_DOWNWARD * r.xy().norm().max(1.0) {
                    near = near.min(r.xy().norm() / r.z);
                }
            }
        }
        if !near.is_finite() {
            return None;
        }
        // A disc of radius ρ at distance D spans sin α = ρ / D and is nearest at D − ρ.
        let half = ((hi - lo) / 2.0).clamp(0.0, MAX_HALF_WIDTH);
        let distance = near / (1.0 - half.sin());
        if distance > max_distance {
            return None;
        }
        let (s, c) = (heading + (lo + hi) / 2.0).sin_cos();
        let p = self.from_plane * Vector3::new(distance * c, distance * s, 1.0);
        (p.z.abs() > 1e-12).then(|| Footprint {
            at: PixelPoint::new((p.x / p.z) as f32, (p.y / p.z) as f32),
            radius: (distance * half.sin()) as f32,
        })
    }
}

/// Where an object stands on the plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Footprint {
    /// The footprint's centre, as the pixel that sees it.
    pub at: PixelPoint,
    /// Its radius, in camera heights: an upright object's width, which no view changes (its
    /// area does: a bottle seen from above is a disc, from the side a long box).
    pub radius: f32,
}

/// The two views' plane frames and the similarity scales worth trying.
#[derive(Debug, Clone)]
pub(crate) struct GroundFrames {
    pub ego: GroundFrame,
    pub robot: GroundFrame,
    /// Robot plane units per ego plane unit: the ego camera's height over the robot camera's.
    pub scale: [f32; 2],
    /// Objects standing farther from a camera than this many of its heights are not placed.
    pub max_distance: f64,
}

impl GroundFrames {
    /// [`GroundFrame::foot`] in the ego view, within `max_distance`.
    pub(crate) fn ego_foot(&self, mask: &Mask) -> Option<Footprint> {
        self.ego.foot(mask, self.max_distance)
    }

    /// [`GroundFrame::foot`] in the robot view, within `max_distance`.
    pub(crate) fn robot_foot(&self, mask: &Mask) -> Option<Footprint> {
        self.robot.foot(mask, self.max_distance)
    }
}

/// A similarity of the two views' table planes, as the pixel map it makes.
#[derive(Debug, Clone)]
pub(crate) struct GroundSimilarity {
    pixels: Homography,
    /// Robot plane units per ego plane unit.
    scale: f32,
}

impl PlaneMap for GroundSimilarity {
    const SAMPLE: usize = 2;
    type Views = GroundFrames;

    fn fit(pairs: &[(PixelPoint, PixelPoint)], views: &GroundFrames) -> Option<Self> {
        if pairs.len() < Self::SAMPLE {
            return None;
        }
        let mut ego = Vec::with_capacity(pairs.len());
        let mut robot = Vec::with_capacity(pairs.len());
        for (e, r) in pairs {
            ego.push(views.ego.to_plane(*e)?);
            robot.push(views.robot.to_plane(*r)?);
        }
        // Least squares of w = a·z + t over complex numbers (a turns and scales).
        let n = pairs.len() as f64;
        let mean = |v: &[(f64, f64)]| {
            v.iter()
                .fold((0.0, 0.0), |(x, y), p| (x + p.0 / n, y + p.1 / n))
        };
        let (ze, we) = (mean(&ego), mean(&robot));
        let (mut re, mut im, mut norm) = (0.0, 0.0, 0.0);
        for (z, w) in ego.iter().zip(&robot) {
            let (zx, zy) = (z.0 - ze.0, z.1 - ze.1);
            let (wx, wy) = (w.0 - we.0, w.1 - we.1);
            // conj(z)·w
            re += zx * wx + zy * wy;
            im += zx * wy - zy * wx;
            norm += zx * zx + zy * zy;
        }
        if norm <= 1e-12 {
            return None;
        }
        let (ar, ai) = (re / norm, im / norm);
        let scale = (ar * ar + ai * ai).sqrt();
        let [lo, hi] = views.scale.map(f64::from);
        if !(lo..=hi).contains(&scale) {
            return None;
        }
        let t = (
            we.0 - (ar * ze.0 - ai * ze.1),
            we.1 - (ai * ze.0 + ar * ze.1),
        );
        let similarity = Matrix3::new(ar, -ai, t.0, ai, ar, t.1, 0.0, 0.0, 1.0);
        let h = views.robot.from_plane * similarity * views.ego.to_plane;
        Homography::from_matrix(h).map(|pixels| Self {
            pixels,
            scale: scale as f32,
        })
    }

    fn apply(&self, p: PixelPoint) -> PixelPoint {
        // A point the map sends behind the robot camera lands nowhere.
        match self.pixels.jacobian(p) {
            Some(_) => self.pixels.apply(p),
            None => PixelPoint {
                u: f32::NAN,
                v: f32::NAN,
            },
        }
    }

    fn jacobian(&self, p: PixelPoint) -> Option<[[f32; 2]; 2]> {
        self.pixels.jacobian(p)
    }

    fn plane_scale(&self) -> Option<f32> {
        Some(self.scale)
    }

    /// A similarity of the plane within the heights' ratio (checked by `fit`) is a view change
    /// wherever it sends the objects: pixel stretch limits would reject the true map for an
    /// object it sends out of the robot's view, or onto its horizon.
    fn plausible(&self, _: &MapLimits, _: &[PixelPoint]) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grounding::transfer::Transfer;
    use crate::grounding::transfer::tests::context;

    /// A camera `height` m above the table at plane position `at`, turned `yaw` about the
    /// vertical and pitched `pitch` down from the horizon; 640×480 with a 500 px focal length.
    struct Pose {
        at: (f64, f64),
        height: f64,
        yaw: f64,
        pitch: f64,
    }

    impl Pose {
        /// World (x, y on the table, z up) to camera (x right, y down, z forward).
        fn world_to_camera(&self) -> Matrix3<f64> {
            let (s, c) = self.yaw.sin_cos();
            let forward = Vector3::new(c, s, 0.0);
            let right = Vector3::new(s, -c, 0.0);
            let (sp, cp) = self.pitch.sin_cos();
            let z = forward * cp - Vector3::z() * sp;
            let y = z.cross(&right);
            Matrix3::from_rows(&[right.transpose(), y.transpose(), z.transpose()])
        }

        fn geometry(&self) -> CameraGeometry {
            let g = self.world_to_camera() * Vector3::new(0.0, 0.0, -1.0);
            CameraGeometry {
                focal_px: [500.0, 500.0],
                principal_px: [320.0, 240.0],
                gravity: [g.x as f32, g.y as f32, g.z as f32],
            }
        }

        fn project(&self, world: (f64, f64)) -> PixelPoint {
            let d = Vector3::new(world.0 - self.at.0, world.1 - self.at.1, -self.height);
            let c = self.world_to_camera() * d;
            PixelPoint {
                u: (320.0 + 500.0 * c.x / c.z) as f32,
                v: (240.0 + 500.0 * c.y / c.z) as f32,
            }
        }
    }

    fn wearer() -> Pose {
        Pose {
            at: (1.1, 0.05),
            height: 0.78,
            yaw: std::f64::consts::PI + 0.1,
            pitch: 0.9,
        }
    }

    fn robot() -> Pose {
        Pose {
            at: (0.05, 0.0),
            height: 0.5,
            yaw: 0.0,
            pitch: 0.9,
        }
    }

    fn frames() -> GroundFrames {
        Cameras {
            ego: wearer().geometry(),
            robot: robot().geometry(),
        }
        .frames([0.25, 4.0], 10.0)
        .unwrap()
    }

    // The last three are off the first two's midpoint, which swapping those two keeps.
    const TABLE: [(f64, f64); 5] = [
        (0.5, 0.2),
        (0.7, -0.15),
        (0.45, -0.3),
        (0.8, 0.25),
        (0.65, 0.2),
    ];

    /// Each table point as both cameras see it.
    fn table_pairs() -> Vec<(PixelPoint, PixelPoint)> {
        let (e, r) = (wearer(), robot());
        TABLE
            .iter()
            .map(|&w| (e.project(w), r.project(w)))
            .collect()
    }

    fn distance(a: PixelPoint, b: PixelPoint) -> f32 {
        ((a.u - b.u).powi(2) + (a.v - b.v).powi(2)).sqrt()
    }

    #[test]
    fn two_pairs_fix_the_map_of_the_whole_table() {
        let pairs = table_pairs();
        let map = GroundSimilarity::fit(&pairs[..2], &frames()).expect("a map");
        for (ego, robot) in &pairs[2..] {
            let p = map.apply(*ego);
            assert!(
                distance(p, *robot) < 0.05,
                "{ego:?} -> {p:?}, not {robot:?}"
            );
        }
    }

    #[test]
    fn swapped_twins_fit_no_map_the_others_agree_with() {
        let pairs = table_pairs();
        let swapped = [(pairs[0].0, pairs[1].1), (pairs[1].0, pairs[0].1)];
        if let Some(map) = GroundSimilarity::fit(&swapped, &frames()) {
            for (ego, robot) in &pairs[2..] {
                assert!(
                    distance(map.apply(*ego), *robot) > 40.0,
                    "{ego:?} lands on its object under the wrong map"
                );
            }
        }
    }

    #[test]
    fn a_scale_outside_the_heights_ratio_is_no_view() {
        let pairs = table_pairs();
        let mut tight = frames();
        tight.scale = [2.0, 4.0];
        assert!(
            GroundSimilarity::fit(&pairs, &tight).is_none(),
            "heights ratio ≈ 1.56"
        );
        assert!(GroundSimilarity::fit(&pairs, &frames()).is_some());
    }

    #[test]
    fn a_context_object_of_another_width_is_not_explained() {
        // Five cups of 4 cm radius; in the robot view the fourth is a bottle cap of half that
        // width standing where the cup would be.
        let pairs = table_pairs();
        let ego_radius = [0.04 / wearer().height; 5].map(|r| r as f32);
        let mut robot_radius = [0.04 / robot().height; 5].map(|r| r as f32);
        let (ego, robot): (Vec<PixelPoint>, Vec<PixelPoint>) = pairs.into_iter().unzip();
        robot_radius[3] /= 2.0;
        let sims: Vec<Vec<f32>> = (0..5)
            .map(|e| (0..5).map(|r| if e == r { 0.9 } else { 0.0 }).collect())
            .collect();
        let pool: Vec<(usize, Vec<usize>)> = (1..5).map(|i| (i, vec![i])).collect();
        let transfer = |max_width_ratio: f32| {
            let fit = Transfer {
                widths: Some((&ego_radius, &robot_radius)),
                max_width_ratio,
                ..context(&sims, &pool, &ego, &robot, &[100.0; 5], 0.0)
            }
            .fit::<GroundSimilarity>(0, 0, &frames());
            let mut explained: Vec<usize> = fit.pairs.iter().map(|&(i, _)| i).collect();
            explained.sort();
            explained
        };
        assert_eq!(transfer(1.6), [1, 2, 4], "the cap is not the cup");
        assert_eq!(transfer(0.0), [1, 2, 3, 4], "widths not compared");
        assert_eq!(transfer(2.5), [1, 2, 3, 4], "half the width is within 2.5");
    }

    /// The mask of an upright cylinder (radius, height) standing at `at`, as `pose` sees it.
    fn cylinder(pose: &Pose, at: (f64, f64), radius: f64, height: f64) -> Mask {
        let to_world = pose.world_to_camera().transpose();
        Mask::from_fn(640, 480, |x, y| {
            let ray = Vector3::new(
                (f64::from(x) + 0.5 - 320.0) / 500.0,
                (f64::from(y) + 0.5 - 240.0) / 500.0,
                1.0,
            );
            let d = to_world * ray;
            let o = Vector3::new(pose.at.0 - at.0, pose.at.1 - at.1, pose.height);
            // The top cap, then the side: |o.xy + s·d.xy| = radius with 0 ≤ z ≤ height.
            let s = (height - o.z) / d.z;
            let cap = s > 0.0 && (o.xy() + d.xy() * s).norm() <= radius;
            let (a, b, c) = (
                d.xy().norm_squared(),
                2.0 * o.xy().dot(&d.xy()),
                o.xy().norm_squared() - radius * radius,
            );
            let disc = b * b - 4.0 * a * c;
            let side = disc >= 0.0 && {
                let s = (-b - disc.sqrt()) / (2.0 * a);
                let z = o.z + s * d.z;
                s > 0.0 && (0.0..=height).contains(&z)
            };
            cap || side
        })
    }

    #[test]
    fn an_object_is_placed_where_it_stands_not_where_its_centroid_points() {
        for pose in [wearer(), robot()] {
            let frame = GroundFrame::new("camera", &pose.geometry()).unwrap();
            for at in TABLE {
                let mask = cylinder(&pose, at, 0.04, 0.1);
                let truth = pose.project(at);
                let Footprint { at: foot, radius } = frame.foot(&mask, 10.0).expect("a foot");
                let metres = radius as f64 * pose.height;
                assert!(
                    (metres - 0.04).abs() < 0.006,
                    "{at:?}: radius {metres} m, the cylinder's is 0.04 m"
                );
                let off = |p: PixelPoint| distance(p, truth);
                let centroid = mask.centroid().unwrap();
                assert!(
                    off(foot) < 3.0,
                    "{at:?}: foot {foot:?}, footprint at {truth:?}"
                );
                assert!(
                    off(centroid) > 3.0 * off(foot),
                    "{at:?}: the centroid is as good"
                );
            }
        }
    }

    #[test]
    fn the_sky_is_not_on_the_table_and_bad_values_are_named() {
        // Pitched 0.2 rad down with a half field of view of 0.45 rad: the top rows see the sky.
        let level = Pose {
            pitch: 0.2,
            ..wearer()
        };
        let frame = GroundFrame::new("ego camera", &level.geometry()).unwrap();
        assert!(
            frame.to_plane(PixelPoint { u: 320.0, v: 0.0 }).is_none(),
            "above the horizon"
        );
        assert!(frame.to_plane(PixelPoint { u: 320.0, v: 470.0 }).is_some());
        let mut bad = Cameras {
            ego: wearer().geometry(),
            robot: robot().geometry(),
        };
        bad.robot.gravity = [0.0, 0.0, 0.0];
        let err = bad.frames([0.25, 4.0], 10.0).unwrap_err().to_string();
        assert!(
            err.contains("robot camera") && err.contains("zero"),
            "{err}"
        );
        bad.robot.gravity = [0.0, 1.0, 0.0];
        bad.ego.focal_px = [f32::NAN, 500.0];
        let err = bad.frames([0.25, 4.0], 10.0).unwrap_err().to_string();
        assert!(
            err.contains("ego camera") && err.contains("non-finite"),
            "{err}"
        );
    }
}
