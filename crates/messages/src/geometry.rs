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
