//! Part transfer along an elongated object's axis: where along a hammer (head, neck, handle)
//! the gaze falls in the ego view is where it falls in the robot view, whatever the two
//! viewpoints do to the part's look. The axis direction (which end is which) is read from the
//! colours of the two ends.

use gaze2act_messages::PixelPoint;
use image::RgbImage;

use crate::Mask;
use crate::features::{colour_histogram, histogram_similarity};

/// An object's principal axis: centroid, unit major direction and extent along it.
struct Axis {
    centre: (f32, f32),
    dir: (f32, f32),
    lo: f32,
    hi: f32,
    /// sqrt of the ratio of the covariance eigenvalues (1 = round).
    elongation: f32,
}

impl Axis {
    fn of(mask: &Mask) -> Option<Self> {
        let b = mask.bbox()?;
        let (mut n, mut sx, mut sy) = (0f64, 0f64, 0f64);
        let (mut sxx, mut syy, mut sxy) = (0f64, 0f64, 0f64);
        for y in b.y0..b.y1 {
            for x in b.x0..b.x1 {
                if mask.get(x, y) {
                    let (fx, fy) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
                    n += 1.0;
                    sx += fx;
                    sy += fy;
                    sxx += fx * fx;
                    syy += fy * fy;
                    sxy += fx * fy;
                }
            }
        }
        if n < 8.0 {
            return None;
        }
        let (mx, my) = (sx / n, sy / n);
        let (cxx, cyy, cxy) = (sxx / n - mx * mx, syy / n - my * my, sxy / n - mx * my);
        // Eigen-decomposition of the 2×2 covariance.
        let tr = cxx + cyy;
        let det = cxx * cyy - cxy * cxy;
        let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
        let (l1, l2) = (tr / 2.0 + disc, (tr / 2.0 - disc).max(1e-9));
        let angle = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
        let dir = (angle.cos() as f32, angle.sin() as f32);
        let centre = (mx as f32, my as f32);
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for y in b.y0..b.y1 {
            for x in b.x0..b.x1 {
                if mask.get(x, y) {
                    let t =
                        (x as f32 + 0.5 - centre.0) * dir.0 + (y as f32 + 0.5 - centre.1) * dir.1;
                    lo = lo.min(t);
                    hi = hi.max(t);
                }
            }
        }
        Some(Self {
            centre,
            dir,
            lo,
            hi,
            elongation: (l1 / l2).sqrt() as f32,
        })
    }

    /// Position of `p` along the axis, 0 at `lo` and 1 at `hi`.
    fn fraction(&self, p: PixelPoint) -> f32 {
        let t = (p.u - self.centre.0) * self.dir.0 + (p.v - self.centre.1) * self.dir.1;
        (t - self.lo) / (self.hi - self.lo).max(1e-3)
    }

    fn point_at(&self, f: f32) -> PixelPoint {
        let t = self.lo + f * (self.hi - self.lo);
        PixelPoint::new(
            self.centre.0 + t * self.dir.0,
            self.centre.1 + t * self.dir.1,
        )
    }

    /// The part of `mask` whose axis fraction lies in `range`.
    fn slice(&self, mask: &Mask, range: std::ops::Range<f32>) -> Mask {
        Mask::from_fn(mask.width(), mask.height(), |x, y| {
            mask.get(x, y)
                && range.contains(&self.fraction(PixelPoint::new(x as f32 + 0.5, y as f32 + 0.5)))
        })
    }
}

/// Where the gaze (on `ego_mask`) falls on `robot_mask`, by its position along both objects'
/// axes; `None` unless both are elongated by at least `min_elongation`.
pub(crate) fn transfer(
    ego: &RgbImage,
    ego_mask: &Mask,
    gaze: PixelPoint,
    robot: &RgbImage,
    robot_mask: &Mask,
    min_elongation: f32,
) -> Option<PixelPoint> {
    let (ea, ra) = (Axis::of(ego_mask)?, Axis::of(robot_mask)?);
    if ea.elongation < min_elongation || ra.elongation < min_elongation {
        return None;
    }
    let f = ea.fraction(gaze).clamp(0.0, 1.0);
    // Which robot end is the ego's `lo` end: compare the end thirds' colours both ways.
    let ends = |axis: &Axis, mask: &Mask, img: &RgbImage| {
        (
            colour_histogram(img, &axis.slice(mask, -0.1..0.34), 16),
            colour_histogram(img, &axis.slice(mask, 0.66..1.1), 16),
        )
    };
    let (e_lo, e_hi) = ends(&ea, ego_mask, ego);
    let (r_lo, r_hi) = ends(&ra, robot_mask, robot);
    let (e_lo, e_hi, r_lo, r_hi) = (e_lo?, e_hi?, r_lo?, r_hi?);
    let same = histogram_similarity(&e_lo, &r_lo) + histogram_similarity(&e_hi, &r_hi);
    let flipped = histogram_similarity(&e_lo, &r_hi) + histogram_similarity(&e_hi, &r_lo);
    let f = if flipped > same { 1.0 - f } else { f };
    let p = ra.point_at(f);
    // On the mask: the axis can pass beside a bent object.
    let (x, y) = robot_mask.nearest_inside(p)?;
    Some(PixelPoint::new(x as f32 + 0.5, y as f32 + 0.5))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A "hammer" along a line from `a` to `b`: the first 30 % grey head, the rest brown handle.
    fn hammer(w: u32, h: u32, a: (f32, f32), b: (f32, f32), half_width: f32) -> (RgbImage, Mask) {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len2 = dx * dx + dy * dy;
        let at = |x: u32, y: u32| {
            let (px, py) = (x as f32 + 0.5 - a.0, y as f32 + 0.5 - a.1);
            let t = (px * dx + py * dy) / len2;
            let d = (px * dy - py * dx).abs() / len2.sqrt();
            ((0.0..=1.0).contains(&t) && d <= half_width).then_some(t)
        };
        let img = RgbImage::from_fn(w, h, |x, y| match at(x, y) {
            Some(t) if t < 0.3 => image::Rgb([150, 150, 160]),
            Some(_) => image::Rgb([160, 100, 40]),
            None => image::Rgb([90, 60, 40]),
        });
        (img, Mask::from_fn(w, h, |x, y| at(x, y).is_some()))
    }

    #[test]
    fn carries_the_part_along_the_axis_whichever_way_the_object_points() {
        let (ego, ego_mask) = hammer(200, 150, (40.0, 40.0), (140.0, 90.0), 6.0);
        // The robot sees it from the other side: reversed, bigger, another angle.
        let (robot, robot_mask) = hammer(400, 300, (330.0, 80.0), (90.0, 200.0), 12.0);
        // Gaze on the head (10 % along from the head end).
        let gaze = PixelPoint::new(50.0, 45.0);
        let p = transfer(&ego, &ego_mask, gaze, &robot, &robot_mask, 2.5).unwrap();
        let head_end = (330.0f32, 80.0f32);
        let along = ((p.u - head_end.0).powi(2) + (p.v - head_end.1).powi(2)).sqrt();
        let length = (240.0f32.powi(2) + 120.0f32.powi(2)).sqrt();
        assert!(
            along / length < 0.25,
            "{p:?} is {:.2} along",
            along / length
        );
        // Round objects are left to feature matching.
        let disc = Mask::from_fn(200, 150, |x, y| {
            (x as f32 - 100.0).powi(2) + (y as f32 - 75.0).powi(2) < 400.0
        });
        assert!(transfer(&ego, &disc, gaze, &robot, &robot_mask, 2.5).is_none());
    }
}
