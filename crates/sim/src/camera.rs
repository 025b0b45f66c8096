//! Pinhole cameras in MuJoCo's convention and pixel coordinates.

use nalgebra::{Matrix3, Rotation3, Vector3};

/// A point in image pixels: `u` to the right, `v` down, from the top-left corner of the image
/// (the centre of the top-left pixel is (0.5, 0.5)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelPoint {
    pub u: f32,
    pub v: f32,
}

impl PixelPoint {
    /// The (column, row) of the pixel containing the point, or `None` outside a `width × height`
    /// image.
    pub fn pixel_in(self, width: u32, height: u32) -> Option<(u32, u32)> {
        if !(self.u.is_finite() && self.v.is_finite()) || self.u < 0.0 || self.v < 0.0 {
            return None;
        }
        let (col, row) = (self.u.floor() as u64, self.v.floor() as u64);
        (col < u64::from(width) && row < u64::from(height)).then_some((col as u32, row as u32))
    }
}

/// Pose of a camera in the world: position and the camera-to-world rotation whose columns are the
/// camera's x (right), y (up) and z axes; MuJoCo cameras look along their -z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    pub position: Vector3<f64>,
    pub rotation: Rotation3<f64>,
}

impl CameraPose {
    /// From MuJoCo's `cam_xpos` and row-major `cam_xmat`.
    pub fn from_mujoco(xpos: &[f64; 3], xmat: &[f64; 9]) -> Self {
        Self {
            position: Vector3::from(*xpos),
            rotation: Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(xmat)),
        }
    }

    /// A world direction expressed in the camera frame.
    pub fn direction_to_camera(&self, world_direction: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse() * world_direction
    }

    /// What grounding may know of this camera: its pinhole model and gravity (world −z) in the
    /// OpenCV camera frame (x right, y down, z forward), what an IMU gives a real device.
    pub fn geometry(&self, intrinsics: &PinholeIntrinsics) -> gaze2act_messages::CameraGeometry {
        let down = self.direction_to_camera(&-Vector3::z());
        let f = intrinsics.focal_px() as f32;
        gaze2act_messages::CameraGeometry {
            focal_px: [f, f],
            principal_px: [
                intrinsics.width as f32 / 2.0,
                intrinsics.height as f32 / 2.0,
            ],
            gravity: [down.x as f32, -down.y as f32, -down.z as f32],
        }
    }
}

/// Intrinsics of a symmetric pinhole camera given by its image size and vertical field of view
/// (what MuJoCo renders for a camera with `fovy`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeIntrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Vertical field of view, degrees.
    pub fovy_deg: f64,
}

impl PinholeIntrinsics {
    /// Focal length in pixels (square pixels: same in u and v).
    pub fn focal_px(&self) -> f64 {
        f64::from(self.height) / 2.0 / (self.fovy_deg.to_radians() / 2.0).tan()
    }

    /// Projects a direction given in the camera frame (x right, y up, looking along -z) to pixels;
    /// `None` for directions not in front of the camera. The result may lie outside the image.
    pub fn project(&self, camera_direction: &Vector3<f64>) -> Option<PixelPoint> {
        let depth = -camera_direction.z;
        if depth <= 1e-9 {
            return None;
        }
        let f = self.focal_px();
        let u = f64::from(self.width) / 2.0 + f * camera_direction.x / depth;
        let v = f64::from(self.height) / 2.0 - f * camera_direction.y / depth;
        Some(PixelPoint {
            u: u as f32,
            v: v as f32,
        })
    }

    /// Whether `point` lies inside the image.
    pub fn contains(&self, point: PixelPoint) -> bool {
        point.pixel_in(self.width, self.height).is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optical_axis_hits_the_image_centre() {
        let k = PinholeIntrinsics {
            width: 640,
            height: 480,
            fovy_deg: 58.0,
        };
        let p = k.project(&Vector3::new(0.0, 0.0, -1.0)).expect("in front");
        assert_eq!((p.u, p.v), (320.0, 240.0));
        let top = (29.0f64).to_radians().tan();
        let edge = k.project(&Vector3::new(0.0, top, -1.0)).expect("in front");
        assert!(edge.v.abs() < 1e-3, "{edge:?}");
        assert!(k.project(&Vector3::new(0.0, 0.0, 1.0)).is_none());
    }

    #[test]
    fn pixel_lookup_bounds() {
        assert_eq!(PixelPoint { u: 0.2, v: 9.9 }.pixel_in(10, 10), Some((0, 9)));
        assert_eq!(PixelPoint { u: 10.0, v: 0.0 }.pixel_in(10, 10), None);
        assert_eq!(PixelPoint { u: -0.1, v: 0.0 }.pixel_in(10, 10), None);
    }
}
