//! Action chunks: H future joint targets from the policy.

use std::cmp::Ordering::{Equal, Less};
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, Float32Array};
use arrow::datatypes::DataType;

use crate::params::{Fields, ParamsBuilder};
use crate::{DecodeError, EncodeError, Encoded, JointLayout, Message, MetadataParameters};

/// `horizon` steps of `layout.dim()` joint targets (radians), `dt` seconds apart, row-major
/// (`values[t * D + j]`). `lower`/`upper` are the per-joint ranges the values were produced in.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionChunk {
    pub layout: JointLayout,
    pub horizon: usize,
    pub values: Vec<f32>,
    pub lower: Vec<f32>,
    pub upper: Vec<f32>,
    /// Seconds between consecutive steps.
    pub dt: f64,
    /// Time of the observation the chunk was computed from, in nanoseconds.
    pub stamp_ns: u64,
}

/// Longest chunk accepted (the paper uses H = 50).
const MAX_HORIZON: i64 = 10_000;

impl ActionChunk {
    /// The D joint targets of step `t`.
    pub fn step(&self, t: usize) -> Option<&[f32]> {
        let d = self.layout.dim();
        self.values.get(t * d..(t + 1) * d)
    }

    fn check(&self) -> Result<(), String> {
        let d = self.layout.dim();
        if self.horizon == 0 || d == 0 {
            return Err(format!(
                "empty chunk (horizon {}, {d} joints)",
                self.horizon
            ));
        }
        if self.values.len() != self.horizon * d {
            return Err(format!(
                "{} values for {}×{d}",
                self.values.len(),
                self.horizon
            ));
        }
        if self.lower.len() != d || self.upper.len() != d {
            return Err(format!(
                "ranges have {}/{} entries for {d} joints",
                self.lower.len(),
                self.upper.len()
            ));
        }
        if let Some(i) = self.values.iter().position(|v| !v.is_finite()) {
            return Err(format!("value {i} is {}", self.values[i]));
        }
        // NaN bounds fail this too: they compare as neither less nor equal.
        let ordered = |j: usize| {
            matches!(
                self.lower[j].partial_cmp(&self.upper[j]),
                Some(Less | Equal)
            )
        };
        if let Some(j) = (0..d).find(|&j| !ordered(j)) {
            return Err(format!(
                "joint {j} has lower {} > upper {}",
                self.lower[j], self.upper[j]
            ));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(format!(
                "dt {} must be a positive number of seconds",
                self.dt
            ));
        }
        Ok(())
    }
}

impl Message for ActionChunk {
    fn encode(&self) -> Result<Encoded, EncodeError> {
        self.check().map_err(|reason| EncodeError::Invalid {
            kind: "action chunk",
            field: "values".into(),
            reason,
        })?;
        let params = ParamsBuilder::default()
            .int("horizon", self.horizon as i64)
            .list_float(
                "joint_lower",
                self.lower.iter().map(|&v| f64::from(v)).collect(),
            )
            .list_float(
                "joint_upper",
                self.upper.iter().map(|&v| f64::from(v)).collect(),
            )
            .float("dt", self.dt)
            .u64("stamp_ns", self.stamp_ns);
        let parameters = self.layout.write(params).build();
        let array: ArrayRef = Arc::new(Float32Array::from(self.values.clone()));
        Ok(Encoded { array, parameters })
    }

    fn decode(
        topic: &str,
        array: &dyn Array,
        parameters: &MetadataParameters,
    ) -> Result<Self, DecodeError> {
        let f = Fields::new(topic, parameters);
        let values = float_values(&f, array, "Float32 H×D action values")?;
        let layout = JointLayout::read(&f)?;
        let d = layout.dim();
        let horizon = f.int_in("horizon", 1, MAX_HORIZON)? as usize;
        if values.len() != horizon * d {
            return Err(f.wrong_length("values (horizon × joints)", horizon * d, values.len()));
        }
        let lower = f.list_float("joint_lower")?;
        let upper = f.list_float("joint_upper")?;
        if lower.len() != d {
            return Err(f.wrong_length("joint_lower", d, lower.len()));
        }
        if upper.len() != d {
            return Err(f.wrong_length("joint_upper", d, upper.len()));
        }
        if let Some(j) = (0..d).find(|&j| lower[j] > upper[j]) {
            return Err(f.invalid(
                "joint_lower",
                format!("joint {j}: lower {} > upper {}", lower[j], upper[j]),
            ));
        }
        let dt = f.float("dt")?;
        if dt <= 0.0 {
            return Err(f.invalid("dt", format!("{dt} s is not positive")));
        }
        Ok(Self {
            layout,
            horizon,
            values,
            lower: lower.into_iter().map(|v| v as f32).collect(),
            upper: upper.into_iter().map(|v| v as f32).collect(),
            dt,
            stamp_ns: f.u64("stamp_ns")?,
        })
    }
}

/// A Float32 payload with no nulls and no NaN/inf, as a vector.
pub(crate) fn float_values(
    f: &Fields<'_>,
    array: &dyn Array,
    what: &'static str,
) -> Result<Vec<f32>, DecodeError> {
    let floats = f.payload::<Float32Array>(array, &DataType::Float32, what)?;
    if floats.null_count() > 0 {
        return Err(f.invalid("values", format!("{} null values", floats.null_count())));
    }
    let values = floats.values().to_vec();
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        f.finite(&format!("values[{i}]"), f64::from(values[i]))?;
    }
    Ok(values)
}
