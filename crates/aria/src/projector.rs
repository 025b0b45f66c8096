//! Eye gaze → ego-image pixel: point at depth in the CPF → device frame → RGB camera →
//! FISHEYE624 → the view's orientation.

use gaze2act_messages::PixelPoint;

use crate::{AriaCalibration, AriaError, EyeGaze, Orientation, SensorPixel, View};

#[derive(Debug, Clone)]
pub struct GazeProjector {
    calibration: AriaCalibration,
    view: View,
    default_depth_m: f64,
}

impl GazeProjector {
    /// `default_depth_m` stands in when a sample has no depth (Gen1 MPS general gaze): the
    /// pixel moves with depth because the eyes and the camera are centimetres apart
    /// (about 40 px between 0.5 m and 2 m on Gen1), so pick the working distance of the task.
    pub fn new(
        calibration: AriaCalibration,
        orientation: Orientation,
        default_depth_m: f64,
    ) -> Result<Self, AriaError> {
        if !(default_depth_m.is_finite() && default_depth_m > 0.0) {
            return Err(AriaError::Gaze(format!(
                "default depth {default_depth_m} m must be a positive number of metres"
            )));
        }
        let view = View {
            orientation,
            sensor_width: calibration.rgb.width,
            sensor_height: calibration.rgb.height,
        };
        Ok(Self {
            calibration,
            view,
            default_depth_m,
        })
    }

    pub fn view(&self) -> &View {
        &self.view
    }

    pub fn calibration(&self) -> &AriaCalibration {
        &self.calibration
    }

    /// The sensor pixel the user looks at; `None` outside the valid image circle or behind
    /// the camera.
    pub fn sensor_pixel(&self, gaze: &EyeGaze) -> Option<SensorPixel> {
        let point_cpf = gaze.point_in_cpf(self.default_depth_m);
        let point_device = self.calibration.t_device_cpf * point_cpf;
        self.calibration.rgb.project_device_point(&point_device)
    }

    /// The gaze pixel in the view's images.
    pub fn pixel(&self, gaze: &EyeGaze) -> Option<PixelPoint> {
        self.sensor_pixel(gaze).map(|px| self.view.pixel(px))
    }

    /// [`Self::pixel`] at full precision.
    pub fn pixel_f64(&self, gaze: &EyeGaze) -> Option<[f64; 2]> {
        self.sensor_pixel(gaze).map(|px| self.view.pixel_f64(px))
    }
}
