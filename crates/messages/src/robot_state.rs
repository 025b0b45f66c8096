//! Measured joint state of the robot.

use std::sync::Arc;

use arrow::array::{Array, ArrayRef, Float32Array};

use crate::action::float_values;
use crate::params::{Fields, ParamsBuilder};
use crate::{DecodeError, EncodeError, Encoded, JointLayout, Message, MetadataParameters};

/// Joint positions (radians) and velocities (radians/s) in `layout` order. On the wire the
/// payload is `positions ++ velocities` (2×D floats).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotState {
    pub layout: JointLayout,
    pub positions: Vec<f32>,
    pub velocities: Vec<f32>,
    /// Measurement time in nanoseconds.
    pub stamp_ns: u64,
}

impl Message for RobotState {
    fn encode(&self) -> Result<Encoded, EncodeError> {
        let d = self.layout.dim();
        let invalid = |reason: String| EncodeError::Invalid {
            kind: "robot state",
            field: "positions/velocities".into(),
            reason,
        };
        if d == 0 || self.positions.len() != d || self.velocities.len() != d {
            return Err(invalid(format!(
                "{} positions and {} velocities for {d} joints",
                self.positions.len(),
                self.velocities.len()
            )));
        }
        if self
            .positions
            .iter()
            .chain(&self.velocities)
            .any(|v| !v.is_finite())
        {
            return Err(invalid("non-finite value".into()));
        }
        let parameters = self
            .layout
            .write(ParamsBuilder::default().u64("stamp_ns", self.stamp_ns))
            .build();
        let mut values = self.positions.clone();
        values.extend_from_slice(&self.velocities);
        let array: ArrayRef = Arc::new(Float32Array::from(values));
        Ok(Encoded { array, parameters })
    }

    fn decode(
        topic: &str,
        array: &dyn Array,
        parameters: &MetadataParameters,
    ) -> Result<Self, DecodeError> {
        let f = Fields::new(topic, parameters);
        let mut values = float_values(&f, array, "Float32 positions ++ velocities")?;
        let layout = JointLayout::read(&f)?;
        let d = layout.dim();
        if values.len() != 2 * d {
            return Err(f.wrong_length("positions ++ velocities", 2 * d, values.len()));
        }
        let velocities = values.split_off(d);
        Ok(Self {
            layout,
            positions: values,
            velocities,
            stamp_ns: f.u64("stamp_ns")?,
        })
    }
}
