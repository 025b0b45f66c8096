//! The Aria RGB camera's calibration: intrinsics, image size, valid circle, and the device-frame
//! poses of the camera and of the CPF (central pupil frame, where eye gaze is expressed).
//!
//! One JSON schema serves `CALIB.json` files (`gaze2act aria project --calib`), the
//! `calibration` topic of `nodes/aria-capture`, and projectaria_tools' golden file:
//!
//! ```json
//! { "rgb_model": "CameraModelType.FISHEYE624", "image_size": [1408, 1408],
//!   "rgb_params_f_cx_cy_k0-5_p0p1_s0-3": [f, cx, cy, k0, …, s3], "valid_radius": 707.5,
//!   "T_device_rgb": [[4×4 row-major]], "T_device_cpf": [[4×4]] }
//! ```
//!
//! Other keys (`rows` in the golden file, `device`, `serial`) are ignored.

use std::path::Path;
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, StringArray};
use arrow::datatypes::DataType;
use gaze2act_messages::{
    DecodeError, EncodeError, Encoded, Fields, Message, MetadataParameters, ParamsBuilder,
};
use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::{AriaError, Fisheye624, SensorPixel};

/// The model names accepted in `rgb_model` (projectaria_tools prints the enum's repr).
const MODEL_NAMES: [&str; 2] = ["CameraModelType.FISHEYE624", "FISHEYE624"];

/// The JSON document, field for field.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CalibrationDoc {
    rgb_model: String,
    image_size: [u32; 2],
    #[serde(rename = "rgb_params_f_cx_cy_k0-5_p0p1_s0-3")]
    rgb_params: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    valid_radius: Option<f64>,
    #[serde(rename = "T_device_rgb")]
    t_device_rgb: [[f64; 4]; 4],
    #[serde(rename = "T_device_cpf")]
    t_device_cpf: [[f64; 4]; 4],
    /// `gen1` / `gen2`, informational.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    device: Option<String>,
}

/// The RGB camera: model, sensor size, valid image circle, pose in the device frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbCamera {
    pub model: Fisheye624,
    /// Sensor width and height in pixels, in the sensor's own orientation.
    pub width: u32,
    pub height: u32,
    /// Radius around the principal point beyond which the lens shows nothing (pixels).
    pub valid_radius: Option<f64>,
    pub t_device_rgb: Isometry3<f64>,
}

impl RgbCamera {
    /// Projects a point in the device frame to a sensor pixel, `None` when it falls outside the
    /// image or its valid circle, as projectaria_tools' `CameraCalibration::project` does.
    pub fn project_device_point(&self, point_device: &Point3<f64>) -> Option<SensorPixel> {
        let point_rgb = self.t_device_rgb.inverse_transform_point(point_device);
        self.model
            .project(&point_rgb)
            .filter(|px| self.is_visible(*px))
    }

    /// Inside the sensor (pixel centres span `[-0.5, size - 0.5]`) and within `valid_radius` of
    /// the principal point.
    pub fn is_visible(&self, px: SensorPixel) -> bool {
        let in_sensor = (-0.5..=f64::from(self.width) - 0.5).contains(&px.u)
            && (-0.5..=f64::from(self.height) - 0.5).contains(&px.v);
        let in_circle = self
            .valid_radius
            .is_none_or(|r| (px.u - self.model.cx).hypot(px.v - self.model.cy) <= r);
        in_sensor && in_circle
    }
}

/// What gaze projection needs of a device's factory calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct AriaCalibration {
    pub rgb: RgbCamera,
    /// The CPF in the device frame; eye gaze yaw/pitch are angles in the CPF.
    pub t_device_cpf: Isometry3<f64>,
    /// `gen1` / `gen2` when the writer knew it.
    pub device: Option<String>,
}

impl AriaCalibration {
    pub fn from_json(text: &str) -> Result<Self, AriaError> {
        let doc: CalibrationDoc = serde_json::from_str(text)
            .map_err(|e| AriaError::Calibration(format!("not a calibration document: {e}")))?;
        Self::from_doc(doc)
    }

    pub fn from_file(path: &Path) -> Result<Self, AriaError> {
        let file_error = |reason: String| AriaError::CalibrationFile {
            path: path.display().to_string(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| {
            file_error(format!(
                "{e} (write one with `bin/aria-capture write-calib --vrs FILE.vrs --out CALIB.json`)"
            ))
        })?;
        Self::from_json(&text).map_err(|e| file_error(e.to_string()))
    }

    pub fn to_json(&self) -> String {
        let doc = CalibrationDoc {
            rgb_model: MODEL_NAMES[0].into(),
            image_size: [self.rgb.width, self.rgb.height],
            rgb_params: self.rgb.model.params(),
            valid_radius: self.rgb.valid_radius,
            t_device_rgb: to_rows(&self.rgb.t_device_rgb),
            t_device_cpf: to_rows(&self.t_device_cpf),
            device: self.device.clone(),
        };
        serde_json::to_string_pretty(&doc).expect("a calibration always serialises")
    }

    fn from_doc(doc: CalibrationDoc) -> Result<Self, AriaError> {
        if !MODEL_NAMES.contains(&doc.rgb_model.as_str()) {
            return Err(AriaError::Calibration(format!(
                "rgb_model {:?} is not supported (only FISHEYE624, the model of every Aria RGB \
                 camera)",
                doc.rgb_model
            )));
        }
        let [width, height] = doc.image_size;
        if width == 0 || height == 0 {
            return Err(AriaError::Calibration(format!(
                "image_size {width}×{height} is empty"
            )));
        }
        if let Some(r) = doc.valid_radius
            && !(r.is_finite() && r > 0.0)
        {
            return Err(AriaError::Calibration(format!(
                "valid_radius must be a positive number, got {r}"
            )));
        }
        Ok(Self {
            rgb: RgbCamera {
                model: Fisheye624::from_params(&doc.rgb_params)?,
                width,
                height,
                valid_radius: doc.valid_radius,
                t_device_rgb: rigid("T_device_rgb", &doc.t_device_rgb)?,
            },
            t_device_cpf: rigid("T_device_cpf", &doc.t_device_cpf)?,
            device: doc.device,
        })
    }
}

/// A 4×4 row-major rigid transform; anything that is not a rotation plus translation is refused,
/// since a typo in a calibration would otherwise skew every gaze pixel silently.
fn rigid(name: &str, rows: &[[f64; 4]; 4]) -> Result<Isometry3<f64>, AriaError> {
    let m = Matrix4::from_fn(|r, c| rows[r][c]);
    let bad = |why: String| AriaError::Calibration(format!("{name} {why}"));
    if m.iter().any(|v| !v.is_finite()) {
        return Err(bad("has a value that is not finite".into()));
    }
    let last = m.row(3);
    if (last - nalgebra::RowVector4::new(0.0, 0.0, 0.0, 1.0)).amax() > 1e-9 {
        return Err(bad(format!("last row must be [0, 0, 0, 1], got {last}")));
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let orthonormal_error = (r.transpose() * r - Matrix3::identity()).amax();
    if orthonormal_error > 1e-6 || r.determinant() < 0.0 {
        return Err(bad(format!(
            "is not a rotation plus translation (|RᵀR − I| = {orthonormal_error:.2e}, det R = {:.3})",
            r.determinant()
        )));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = m.fixed_view::<3, 1>(0, 3);
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        rotation,
    ))
}

fn to_rows(iso: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = iso.to_homogeneous();
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// The `calibration` topic: `Utf8 [json]`, metadata `kind` = `aria_rgb_calibration`.
impl Message for AriaCalibration {
    fn encode(&self) -> Result<Encoded, EncodeError> {
        let array: ArrayRef = Arc::new(StringArray::from(vec![self.to_json()]));
        let parameters = ParamsBuilder::default()
            .str("kind", "aria_rgb_calibration")
            .build();
        Ok(Encoded { array, parameters })
    }

    fn decode(
        topic: &str,
        array: &dyn Array,
        parameters: &MetadataParameters,
    ) -> Result<Self, DecodeError> {
        let f = Fields::new(topic, parameters);
        let texts = f.payload::<StringArray>(array, &DataType::Utf8, "Utf8 [json]")?;
        if texts.len() != 1 || texts.null_count() > 0 {
            return Err(f.wrong_length("calibration", 1, texts.len() - texts.null_count()));
        }
        Self::from_json(texts.value(0)).map_err(|e| f.invalid("calibration", e.to_string()))
    }
}
