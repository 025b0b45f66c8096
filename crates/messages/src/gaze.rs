//! Eye gaze projected into the ego camera image.

use std::sync::Arc;

use arrow::array::{Array, ArrayRef, Float32Array};
use arrow::datatypes::DataType;

use crate::params::{Fields, ParamsBuilder};
use crate::{DecodeError, EncodeError, Encoded, Message, MetadataParameters, PixelPoint};

/// One gaze sample. The Aria side projects (yaw, pitch, depth) to pixels with the device
/// calibration before sending, so consumers only ever see ego-image pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaze {
    /// Where the user looks, in ego-image pixels.
    pub point: PixelPoint,
    /// Sample time in nanoseconds, on the same clock as the ego frames' `stamp_ns`.
    pub stamp_ns: u64,
    /// Tracker confidence in `[0, 1]` when the device reports one.
    pub confidence: Option<f32>,
    /// `seq` of the ego frame the sample belongs to, when known.
    pub ego_seq: Option<u64>,
    /// The ego camera whose pixels `point` is in (the frames' `frame_id`, e.g.
    /// `aria/camera-rgb`), when the sender names it.
    pub frame_id: Option<String>,
}

impl Message for Gaze {
    fn encode(&self) -> Result<Encoded, EncodeError> {
        let invalid = |field: &str, reason: String| EncodeError::Invalid {
            kind: "gaze",
            field: field.into(),
            reason,
        };
        if !self.point.is_finite() {
            return Err(invalid("point", format!("{:?} is not finite", self.point)));
        }
        let mut params = ParamsBuilder::default().u64("stamp_ns", self.stamp_ns);
        if let Some(c) = self.confidence {
            if !(0.0..=1.0).contains(&c) {
                return Err(invalid("confidence", format!("{c} is outside [0, 1]")));
            }
            params = params.float("confidence", f64::from(c));
        }
        if let Some(seq) = self.ego_seq {
            params = params.u64("ego_seq", seq);
        }
        if let Some(frame_id) = &self.frame_id {
            params = params.str("frame_id", frame_id);
        }
        let array: ArrayRef = Arc::new(Float32Array::from(vec![self.point.u, self.point.v]));
        Ok(Encoded {
            array,
            parameters: params.build(),
        })
    }

    fn decode(
        topic: &str,
        array: &dyn Array,
        parameters: &MetadataParameters,
    ) -> Result<Self, DecodeError> {
        let f = Fields::new(topic, parameters);
        let uv = f.payload::<Float32Array>(array, &DataType::Float32, "Float32 [u, v]")?;
        if uv.len() != 2 || uv.null_count() > 0 {
            return Err(f.wrong_length("[u, v]", 2, uv.len() - uv.null_count()));
        }
        let u = f.finite("u", f64::from(uv.value(0)))? as f32;
        let v = f.finite("v", f64::from(uv.value(1)))? as f32;
        let confidence = match f.opt_float("confidence")? {
            Some(c) if !(0.0..=1.0).contains(&c) => {
                return Err(f.invalid("confidence", format!("{c} is outside [0, 1]")));
            }
            c => c.map(|c| c as f32),
        };
        Ok(Self {
            point: PixelPoint::new(u, v),
            stamp_ns: f.u64("stamp_ns")?,
            confidence,
            ego_seq: f.opt_u64("ego_seq")?,
            frame_id: f.opt_str("frame_id")?.map(str::to_owned),
        })
    }
}
