//! The FISHEYE624 camera model of Project Aria's RGB and SLAM cameras.
//!
//! Parameters, in projectaria_tools' order: `f, cx, cy, k0..k5, p0, p1, s0..s3` (one focal
//! length, six radial θ coefficients, two tangential, four thin-prism). With `a, b = x/z, y/z`,
//! `r = |(a, b)|`, `θ = atan r`:
//!
//! ```text
//! (xr, yr) = θ (1 + k0 θ² + k1 θ⁴ + … + k5 θ¹²) / r · (a, b)         radial, on θ
//! rd²      = xr² + yr²
//! (u', v') = (xr, yr) + 2 ((xr, yr)·(p0, p1)) (xr, yr) + rd² (p0, p1)  tangential
//!          + (s0 rd² + s1 rd⁴, s2 rd² + s3 rd⁴)                        thin prism
//! pixel    = f (u', v') + (cx, cy)
//! ```

use nalgebra::{Point3, Vector2};

use crate::AriaError;

/// A pixel in the camera sensor's own orientation (before any upright rotation), continuous
/// coordinates with (0, 0) the centre of the top-left pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorPixel {
    pub u: f64,
    pub v: f64,
}

/// The FISHEYE624 model's 15 parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Fisheye624 {
    pub f: f64,
    pub cx: f64,
    pub cy: f64,
    pub k: [f64; 6],
    pub p: [f64; 2],
    pub s: [f64; 4],
}

impl Fisheye624 {
    pub const NUM_PARAMS: usize = 15;

    /// From projectaria_tools' parameter vector `[f, cx, cy, k0..k5, p0, p1, s0..s3]`.
    pub fn from_params(params: &[f64]) -> Result<Self, AriaError> {
        if params.len() != Self::NUM_PARAMS {
            return Err(AriaError::Calibration(format!(
                "FISHEYE624 takes {} parameters (f, cx, cy, k0-k5, p0, p1, s0-s3), got {}",
                Self::NUM_PARAMS,
                params.len()
            )));
        }
        if let Some(i) = params.iter().position(|p| !p.is_finite()) {
            return Err(AriaError::Calibration(format!(
                "FISHEYE624 parameter {i} is {}",
                params[i]
            )));
        }
        if params[0] <= 0.0 {
            return Err(AriaError::Calibration(format!(
                "FISHEYE624 focal length must be positive, got {}",
                params[0]
            )));
        }
        let take = |range: std::ops::Range<usize>| params[range].to_vec();
        Ok(Self {
            f: params[0],
            cx: params[1],
            cy: params[2],
            k: take(3..9).try_into().expect("6 radial coefficients"),
            p: take(9..11).try_into().expect("2 tangential coefficients"),
            s: take(11..15).try_into().expect("4 thin-prism coefficients"),
        })
    }

    pub fn params(&self) -> Vec<f64> {
        let mut v = vec![self.f, self.cx, self.cy];
        v.extend(self.k);
        v.extend(self.p);
        v.extend(self.s);
        v
    }

    /// Projects a point in the camera frame (metres, +z forward). `None` for points on or
    /// behind the image plane, which the model would fold onto the image.
    pub fn project(&self, point: &Point3<f64>) -> Option<SensorPixel> {
        if !point.coords.iter().all(|c| c.is_finite()) || point.z <= 0.0 {
            return None;
        }
        let ab = Vector2::new(point.x / point.z, point.y / point.z);
        let r = ab.norm();
        let theta = r.atan();
        let theta_sq = theta * theta;
        // 1 + k0 θ² + k1 θ⁴ + …, by Horner's rule from the highest power.
        let radial = self.k.iter().rev().fold(0.0, |acc, k| (acc + k) * theta_sq) + 1.0;
        // θ / r → 1 as r → 0.
        let theta_over_r = if r < f64::EPSILON { 1.0 } else { theta / r };
        let xr_yr = ab * (radial * theta_over_r);
        let rd_sq = xr_yr.norm_squared();
        let p = Vector2::new(self.p[0], self.p[1]);
        let mut uv = xr_yr + xr_yr * (2.0 * xr_yr.dot(&p)) + p * rd_sq;
        let rd_4 = rd_sq * rd_sq;
        uv.x += self.s[0] * rd_sq + self.s[1] * rd_4;
        uv.y += self.s[2] * rd_sq + self.s[3] * rd_4;
        Some(SensorPixel {
            u: self.f * uv.x + self.cx,
            v: self.f * uv.y + self.cy,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pinhole_like(f: f64) -> Fisheye624 {
        Fisheye624::from_params(&[
            f, 100.0, 80.0, 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0.,
        ])
        .expect("valid")
    }

    #[test]
    fn optical_axis_lands_on_the_principal_point() {
        let cam = pinhole_like(300.0);
        let px = cam.project(&Point3::new(0.0, 0.0, 2.0)).expect("in front");
        assert_eq!((px.u, px.v), (100.0, 80.0));
    }

    #[test]
    fn without_distortion_the_radius_is_f_theta() {
        // An equidistant fisheye: r_px = f θ.
        let cam = pinhole_like(300.0);
        let theta = 0.6_f64;
        let px = cam
            .project(&Point3::new(theta.tan(), 0.0, 1.0))
            .expect("in front");
        assert!((px.u - 100.0 - 300.0 * theta).abs() < 1e-9, "{px:?}");
        assert!((px.v - 80.0).abs() < 1e-12);
    }

    #[test]
    fn points_behind_the_camera_do_not_project() {
        let cam = pinhole_like(300.0);
        assert!(cam.project(&Point3::new(0.1, 0.0, -1.0)).is_none());
        assert!(cam.project(&Point3::new(0.1, 0.0, 0.0)).is_none());
        assert!(cam.project(&Point3::new(f64::NAN, 0.0, 1.0)).is_none());
    }

    #[test]
    fn bad_parameter_vectors_are_named_errors() {
        let e = Fisheye624::from_params(&[1.0; 14]).expect_err("14 params");
        assert!(e.to_string().contains("15 parameters"), "{e}");
        let mut p = [0.0; 15];
        p[0] = 1.0;
        p[7] = f64::NAN;
        let e = Fisheye624::from_params(&p).expect_err("NaN");
        assert!(e.to_string().contains("parameter 7"), "{e}");
        p[7] = 0.0;
        p[0] = -1.0;
        assert!(Fisheye624::from_params(&p).is_err());
    }

    #[test]
    fn params_round_trip() {
        let p: Vec<f64> = (0..15).map(|i| 1.0 + f64::from(i)).collect();
        assert_eq!(Fisheye624::from_params(&p).expect("valid").params(), p);
    }
}
