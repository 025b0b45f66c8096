//! Depth frames (`mono16`): 16-bit sensor units plus the scale that makes them metres.
//!
//! The RealSense node sends them on `robot_depth` (nodes/realsense-capture, built by
//! `gaze2act_nodes.contracts.depth_image`). Aligned depth shares the colour frame's `frame_id`
//! and pixel grid, so `robot_image` pixel (u, v) and `robot_depth` pixel (u, v) are one point.

use std::sync::Arc;

use arrow::array::{Array, ArrayRef, UInt16Array};
use arrow::datatypes::DataType;

use crate::params::{Fields, ParamsBuilder};
use crate::{DecodeError, EncodeError, Encoded, Message, MetadataParameters};

/// Largest side accepted, as for [`crate::Image`]: larger values are corrupt metadata.
const MAX_SIDE: i64 = 16_384;

/// One depth frame, row-major; `0` means the sensor has no depth at that pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    pub width: u32,
    pub height: u32,
    /// Metres per unit of `data` (RealSense D400 default: 0.001, i.e. millimetres).
    pub depth_scale_m: f64,
    /// `width * height` depth values in sensor units.
    pub data: Vec<u16>,
    /// The camera frame the depth is expressed in, e.g. `robot/head` when aligned to colour.
    pub frame_id: String,
    /// Capture time in nanoseconds (UNIX epoch for live devices).
    pub stamp_ns: u64,
    /// Frame counter of the source.
    pub seq: u64,
}

impl DepthImage {
    /// The metadata `encoding` of every depth frame.
    pub const ENCODING: &'static str = "mono16";

    /// Depth at pixel `(x, y)` in metres; `None` outside the frame or where there is no depth.
    pub fn metres_at(&self, x: u32, y: u32) -> Option<f32> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let raw = *self
            .data
            .get(y as usize * self.width as usize + x as usize)?;
        (raw != 0).then(|| (f64::from(raw) * self.depth_scale_m) as f32)
    }

    /// Why these values break the contract, if they do (the decoder's checks, for `encode`).
    fn problem(&self) -> Option<(&'static str, String)> {
        let (w, h) = (i64::from(self.width), i64::from(self.height));
        if !(1..=MAX_SIDE).contains(&w) || !(1..=MAX_SIDE).contains(&h) {
            return Some(("width/height", format!("{w}×{h} is outside 1..={MAX_SIDE}")));
        }
        let expected = self.width as usize * self.height as usize;
        if self.data.len() != expected {
            return Some((
                "data",
                format!(
                    "{} values for {w}×{h} (expected {expected})",
                    self.data.len()
                ),
            ));
        }
        if !(self.depth_scale_m.is_finite() && self.depth_scale_m > 0.0) {
            return Some((
                "depth_scale_m",
                format!("{} is not a positive number of metres", self.depth_scale_m),
            ));
        }
        None
    }
}

impl Message for DepthImage {
    fn encode(&self) -> Result<Encoded, EncodeError> {
        if let Some((field, reason)) = self.problem() {
            return Err(EncodeError::Invalid {
                kind: "depth image",
                field: field.into(),
                reason,
            });
        }
        let parameters = ParamsBuilder::default()
            .str("encoding", Self::ENCODING)
            .int("width", self.width)
            .int("height", self.height)
            .float("depth_scale_m", self.depth_scale_m)
            .str("frame_id", &self.frame_id)
            .u64("stamp_ns", self.stamp_ns)
            .u64("seq", self.seq)
            .build();
        let array: ArrayRef = Arc::new(UInt16Array::from(self.data.clone()));
        Ok(Encoded { array, parameters })
    }

    fn decode(
        topic: &str,
        array: &dyn Array,
        parameters: &MetadataParameters,
    ) -> Result<Self, DecodeError> {
        let f = Fields::new(topic, parameters);
        let values = f.payload::<UInt16Array>(array, &DataType::UInt16, "UInt16 (depth units)")?;
        if values.null_count() > 0 {
            return Err(f.invalid(
                "data",
                format!("{} null values in the payload", values.null_count()),
            ));
        }
        let encoding = f.str("encoding")?;
        if !encoding.eq_ignore_ascii_case(Self::ENCODING) {
            return Err(f.invalid(
                "encoding",
                format!("`{encoding}` is not {} (depth frames)", Self::ENCODING),
            ));
        }
        let width = f.int_in("width", 1, MAX_SIDE)? as u32;
        let height = f.int_in("height", 1, MAX_SIDE)? as u32;
        let expected = width as usize * height as usize;
        if values.len() != expected {
            return Err(f.wrong_length("data", expected, values.len()));
        }
        let depth_scale_m = f.float("depth_scale_m")?;
        if depth_scale_m <= 0.0 {
            return Err(f.invalid(
                "depth_scale_m",
                format!("{depth_scale_m} is not a positive number of metres per unit"),
            ));
        }
        Ok(Self {
            width,
            height,
            depth_scale_m,
            data: values.values().to_vec(),
            frame_id: f.str("frame_id")?.to_owned(),
            stamp_ns: f.u64("stamp_ns")?,
            seq: f.u64("seq")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Parameter;
    use arrow::array::UInt8Array;

    fn depth() -> DepthImage {
        DepthImage {
            width: 3,
            height: 2,
            depth_scale_m: 0.001,
            data: vec![0, 1000, 65535, 250, 1, 2],
            frame_id: "robot/head".into(),
            stamp_ns: 1_800_000_000_000_000_000,
            seq: 17,
        }
    }

    /// The payload and metadata exactly as `gaze2act_nodes.contracts.depth_image` writes them.
    fn wire(values: Vec<u16>, width: i64, height: i64) -> (ArrayRef, MetadataParameters) {
        let mut p = MetadataParameters::new();
        p.insert("encoding".into(), Parameter::String("mono16".into()));
        p.insert("width".into(), Parameter::Integer(width));
        p.insert("height".into(), Parameter::Integer(height));
        p.insert("depth_scale_m".into(), Parameter::Float(0.001));
        p.insert("frame_id".into(), Parameter::String("robot/head".into()));
        p.insert("stamp_ns".into(), Parameter::Integer(42));
        p.insert("seq".into(), Parameter::Integer(7));
        (Arc::new(UInt16Array::from(values)), p)
    }

    fn decode(array: &ArrayRef, params: &MetadataParameters) -> Result<DepthImage, DecodeError> {
        DepthImage::decode("robot_depth", array.as_ref(), params)
    }

    #[test]
    fn round_trips() {
        let value = depth();
        let encoded = value.encode().unwrap();
        assert_eq!(encoded.array.data_type(), &DataType::UInt16);
        assert_eq!(
            encoded.parameters.get("encoding"),
            Some(&Parameter::String("mono16".into()))
        );
        assert_eq!(decode(&encoded.array, &encoded.parameters).unwrap(), value);
    }

    #[test]
    fn decodes_what_the_python_nodes_send() {
        let (array, params) = wire(vec![0, 1000, 2500, 4], 2, 2);
        let d = decode(&array, &params).unwrap();
        assert_eq!((d.width, d.height, d.seq, d.stamp_ns), (2, 2, 7, 42));
        assert_eq!(d.frame_id, "robot/head");
        assert_eq!(d.metres_at(1, 0), Some(1.0));
        assert_eq!(d.metres_at(0, 1), Some(2.5));
        assert_eq!(d.metres_at(0, 0), None, "0 = no depth");
        assert_eq!(d.metres_at(2, 0), None, "outside the frame");
    }

    #[test]
    fn integer_scale_is_accepted() {
        // YAML/JSON writers may drop the `.0`; a scale of 1 m per unit is odd but valid.
        let (array, mut params) = wire(vec![3], 1, 1);
        params.insert("depth_scale_m".into(), Parameter::Integer(1));
        assert_eq!(decode(&array, &params).unwrap().metres_at(0, 0), Some(3.0));
    }

    #[test]
    fn wrong_length() {
        let (array, params) = wire(vec![1; 5], 3, 2);
        let err = decode(&array, &params).unwrap_err();
        assert_eq!(
            err,
            DecodeError::WrongLength {
                topic: "robot_depth".into(),
                field: "data".into(),
                expected: 6,
                found: 5,
            }
        );
        assert!(err.to_string().starts_with("robot_depth:"), "{err}");
    }

    #[test]
    fn missing_metadata_names_the_field() {
        for field in [
            "encoding",
            "width",
            "height",
            "depth_scale_m",
            "frame_id",
            "stamp_ns",
            "seq",
        ] {
            let (array, mut params) = wire(vec![1; 4], 2, 2);
            params.remove(field);
            let err = decode(&array, &params).unwrap_err();
            assert!(
                matches!(&err, DecodeError::MissingField { field: f, .. } if f == field),
                "{field}: {err}"
            );
            assert!(err.to_string().contains(field), "{err}");
        }
    }

    #[test]
    fn wrong_payload_type() {
        let (_, params) = wire(vec![], 2, 2);
        let bytes: ArrayRef = Arc::new(UInt8Array::from(vec![0u8; 8]));
        let err = decode(&bytes, &params).unwrap_err();
        assert!(matches!(err, DecodeError::WrongDataType { .. }), "{err}");
    }

    #[test]
    fn nulls_are_refused() {
        let (_, params) = wire(vec![], 2, 1);
        let with_null: ArrayRef = Arc::new(UInt16Array::from(vec![Some(1), None]));
        let err = decode(&with_null, &params).unwrap_err();
        assert!(
            matches!(&err, DecodeError::Invalid { field, .. } if field == "data"),
            "{err}"
        );
    }

    #[test]
    fn wrong_encoding() {
        let (array, mut params) = wire(vec![1; 4], 2, 2);
        params.insert("encoding".into(), Parameter::String("mono8".into()));
        let err = decode(&array, &params).unwrap_err();
        assert!(
            matches!(&err, DecodeError::Invalid { field, .. } if field == "encoding"),
            "{err}"
        );
    }

    #[test]
    fn bad_scale_and_sizes() {
        for (key, value) in [
            ("depth_scale_m", Parameter::Float(0.0)),
            ("depth_scale_m", Parameter::Float(-0.001)),
            ("depth_scale_m", Parameter::String("0.001".into())),
            ("depth_scale_m", Parameter::Float(f64::NAN)),
            ("width", Parameter::Integer(0)),
            ("height", Parameter::Integer(100_000)),
            ("seq", Parameter::Integer(-1)),
        ] {
            let (array, mut params) = wire(vec![1; 4], 2, 2);
            params.insert(key.into(), value.clone());
            let err = decode(&array, &params).unwrap_err();
            assert!(err.to_string().contains(key), "{key}={value:?}: {err}");
        }
    }

    #[test]
    fn encode_refuses_what_decode_would() {
        let mut short = depth();
        short.data.pop();
        let mut no_scale = depth();
        no_scale.depth_scale_m = 0.0;
        let mut empty = depth();
        (empty.width, empty.data) = (0, vec![]);
        for (value, field) in [
            (short, "data"),
            (no_scale, "depth_scale_m"),
            (empty, "width"),
        ] {
            let err = value.encode().unwrap_err();
            assert!(err.to_string().contains(field), "{err}");
        }
    }
}
