//! Pixel-space geometry shared by the contracts.

use serde::{Deserialize, Serialize};

/// A point in an image's pixel coordinates: `u` to the right, `v` down, origin at the top-left
/// corner of the top-left pixel (so pixel `(x, y)` covers `[x, x+1) × [y, y+1)`). Which image it
/// belongs to (ego or robot camera) is said by the field that holds it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PixelPoint {
    pub u: f32,
    pub v: f32,
}

impl PixelPoint {
    pub fn new(u: f32, v: f32) -> Self {
        Self { u, v }
    }

    pub fn is_finite(&self) -> bool {
        self.u.is_finite() && self.v.is_finite()
    }

    /// The integer pixel the point falls in, if it lies inside a `width × height` image.
    pub fn pixel_in(&self, width: u32, height: u32) -> Option<(u32, u32)> {
        if !self.is_finite() || self.u < 0.0 || self.v < 0.0 {
            return None;
        }
        let (x, y) = (self.u.floor() as u64, self.v.floor() as u64);
        (x < u64::from(width) && y < u64::from(height)).then_some((x as u32, y as u32))
    }
}

/// An axis-aligned box in pixels, half-open: columns `x0..x1`, rows `y0..y1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PixelBox {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl PixelBox {
    pub fn width(&self) -> u32 {
        self.x1.saturating_sub(self.x0)
    }

    pub fn height(&self) -> u32 {
        self.y1.saturating_sub(self.y0)
    }

    pub fn is_empty(&self) -> bool {
        self.width() == 0 || self.height() == 0
    }
}

/// What grounding may know about the camera behind an image: a pinhole model in that image's
/// pixels and the direction of gravity in the camera's frame (x right, y down, z along the
/// optical axis, the OpenCV convention). Gravity comes from the device's IMU (Aria, the G1's
/// pelvis IMU through the head's kinematic chain) or the simulator. With both views' geometry,
/// the table plane is rectified in each (docs/ARCHITECTURE.md, "Grounding") and the two views
/// differ only by a similarity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraGeometry {
    /// Focal lengths `[fx, fy]`, pixels.
    pub focal_px: [f32; 2],
    /// Principal point `[cx, cy]`, in the [`PixelPoint`] convention (corner origin).
    pub principal_px: [f32; 2],
    /// Gravity's direction in the camera frame; any length but zero.
    pub gravity: [f32; 3],
}

impl CameraGeometry {
    /// Why these values cannot describe a camera, if they cannot.
    pub fn problem(&self) -> Option<String> {
        let all = self
            .focal_px
            .iter()
            .chain(&self.principal_px)
            .chain(&self.gravity);
        if all.clone().any(|x| !x.is_finite()) {
            return Some(format!("non-finite values in {self:?}"));
        }
        if self.focal_px.iter().any(|&f| f <= 0.0) {
            return Some(format!(
                "focal lengths {:?} must be positive",
                self.focal_px
            ));
        }
        if self.gravity.iter().map(|g| g * g).sum::<f32>() < 1e-12 {
            return Some("gravity is the zero vector".into());
        }
        None
    }
}
