//! Where the template lies in a frame: its centre's position and its scale.

/// The template's centre lands on `(cx, cy)` in the frame and the template is scaled by `s`
/// about it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pose {
    pub cx: f32,
    pub cy: f32,
    pub s: f32,
}

impl Pose {
    /// The pose that puts the template where it was cut.
    pub fn identity(centre: (f32, f32)) -> Self {
        Self {
            cx: centre.0,
            cy: centre.1,
            s: 1.0,
        }
    }

    /// Frame point of a template point (`centre` is the template's centre).
    pub fn to_frame(self, centre: (f32, f32), x: f32, y: f32) -> (f32, f32) {
        (
            self.cx + self.s * (x - centre.0),
            self.cy + self.s * (y - centre.1),
        )
    }

    /// Template point of a frame point.
    pub fn to_template(self, centre: (f32, f32), x: f32, y: f32) -> (f32, f32) {
        (
            centre.0 + (x - self.cx) / self.s,
            centre.1 + (y - self.cy) / self.s,
        )
    }

    /// Carries a frame point placed by `from` to where `self` places the same template point.
    pub fn carry(self, from: Pose, x: f32, y: f32) -> (f32, f32) {
        let k = self.s / from.s;
        (self.cx + k * (x - from.cx), self.cy + k * (y - from.cy))
    }
}
