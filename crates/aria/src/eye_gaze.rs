//! Raw eye gaze as the Aria side measures it, before projection: the `raw_gaze` topic of
//! `nodes/aria-capture`.

use std::sync::Arc;

use arrow::array::{Array, ArrayRef, Float64Array};
use arrow::datatypes::DataType;
use gaze2act_messages::{
    DecodeError, EncodeError, Encoded, Fields, Message, MetadataParameters, ParamsBuilder,
};
use nalgebra::{Point3, Vector3};

/// One eye-gaze sample in the CPF (central pupil frame): the angles of the gaze ray and, when
/// known, how far the eyes converge along it.
///
/// Payload `Float64 [yaw_rad, pitch_rad, depth_m]` with `depth_m = 0` for unknown (MPS writes
/// an empty depth column then). Metadata: `stamp_ns` (device clock), `origin_cpf` (ListFloat
/// `[x, y, z]` m; Gen2's combined gaze origin, absent = the CPF origin), `confidence`?,
/// `source` (`mps`, `device`, `host-model`)?.
#[derive(Debug, Clone, PartialEq)]
pub struct EyeGaze {
    pub yaw_rad: f64,
    pub pitch_rad: f64,
    pub depth_m: Option<f64>,
    /// Where the ray starts, in the CPF (zero for Gen1 MPS gaze).
    pub origin_cpf: Vector3<f64>,
    pub stamp_ns: u64,
    pub confidence: Option<f32>,
    pub source: Option<String>,
}

/// Gaze angles beyond this are not eye rotations but corrupt data.
const MAX_ANGLE_RAD: f64 = 1.4;

impl EyeGaze {
    /// The point the user looks at, in the CPF: `depth` along the unit ray
    /// `normalize(tan yaw, tan pitch, 1)` from `origin_cpf` (projectaria_tools'
    /// `get_eyegaze_point_at_depth`, plus Gen2's origin). Unknown depth uses `default_depth_m`.
    pub fn point_in_cpf(&self, default_depth_m: f64) -> Point3<f64> {
        let depth = self.depth_m.unwrap_or(default_depth_m);
        let ray = Vector3::new(self.yaw_rad.tan(), self.pitch_rad.tan(), 1.0).normalize();
        Point3::from(self.origin_cpf + ray * depth)
    }

    /// Whether the sample is one a tracker could give (finite angles within ±1.4 rad, positive
    /// or unknown depth, finite origin, confidence in [0, 1]); the error says what is not.
    pub fn check(&self) -> Result<(), String> {
        for (name, angle) in [("yaw", self.yaw_rad), ("pitch", self.pitch_rad)] {
            if !angle.is_finite() || angle.abs() > MAX_ANGLE_RAD {
                return Err(format!(
                    "{name} {angle} rad is not an eye rotation (|{name}| ≤ {MAX_ANGLE_RAD})"
                ));
            }
        }
        if let Some(d) = self.depth_m
            && !(d.is_finite() && d > 0.0)
        {
            return Err(format!("depth {d} m must be positive (or unknown)"));
        }
        if self.origin_cpf.iter().any(|c| !c.is_finite()) {
            return Err(format!("origin_cpf {:?} is not finite", self.origin_cpf));
        }
        if let Some(c) = self.confidence
            && !(0.0..=1.0).contains(&c)
        {
            return Err(format!("confidence {c} is outside [0, 1]"));
        }
        Ok(())
    }
}

impl Message for EyeGaze {
    fn encode(&self) -> Result<Encoded, EncodeError> {
        self.check().map_err(|reason| EncodeError::Invalid {
            kind: "raw gaze",
            field: "sample".into(),
            reason,
        })?;
        let array: ArrayRef = Arc::new(Float64Array::from(vec![
            self.yaw_rad,
            self.pitch_rad,
            self.depth_m.unwrap_or(0.0),
        ]));
        let mut params = ParamsBuilder::default().u64("stamp_ns", self.stamp_ns);
        if self.origin_cpf != Vector3::zeros() {
            params = params.list_float("origin_cpf", self.origin_cpf.iter().copied().collect());
        }
        if let Some(c) = self.confidence {
            params = params.float("confidence", f64::from(c));
        }
        if let Some(s) = &self.source {
            params = params.str("source", s);
        }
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
        let what = "Float64 [yaw_rad, pitch_rad, depth_m]";
        let values = f.payload::<Float64Array>(array, &DataType::Float64, what)?;
        if values.len() != 3 || values.null_count() > 0 {
            return Err(f.wrong_length(what, 3, values.len() - values.null_count()));
        }
        let origin_cpf = match f.get("origin_cpf") {
            None => Vector3::zeros(),
            Some(_) => match f.list_float("origin_cpf")?.as_slice() {
                &[x, y, z] => Vector3::new(x, y, z),
                other => return Err(f.wrong_length("origin_cpf", 3, other.len())),
            },
        };
        let depth = values.value(2);
        let gaze = Self {
            yaw_rad: values.value(0),
            pitch_rad: values.value(1),
            // 0 is MPS's "unknown"; NaN is refused by `check` rather than guessed at.
            depth_m: (depth != 0.0).then_some(depth),
            origin_cpf,
            stamp_ns: f.u64("stamp_ns")?,
            confidence: f.opt_float("confidence")?.map(|c| c as f32),
            source: f.opt_str("source")?.map(str::to_owned),
        };
        gaze.check().map_err(|reason| f.invalid("sample", reason))?;
        Ok(gaze)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> EyeGaze {
        EyeGaze {
            yaw_rad: -0.36566001176834106,
            pitch_rad: -0.12196200340986252,
            depth_m: None,
            origin_cpf: Vector3::zeros(),
            stamp_ns: 86_435_306_000,
            confidence: None,
            source: Some("mps".into()),
        }
    }

    #[test]
    fn point_at_depth_matches_projectaria_tools() {
        // projectaria_tools' get_eyegaze_point_at_depth for the golden file's first row.
        let p = sample().point_in_cpf(0.5);
        let want = [
            -0.17762299129592313,
            -0.05686217313024061,
            0.4639146109253242,
        ];
        for (got, want) in p.coords.iter().zip(want) {
            // projectaria_tools rounds through f32 on the way: agreement to ~1e-9 m.
            assert!((got - want).abs() < 1e-8, "{p:?}");
        }
    }

    #[test]
    fn gen2_origin_shifts_the_point() {
        let mut g = sample();
        g.origin_cpf = Vector3::new(0.018, 0.0016, -0.014);
        let shifted = g.point_in_cpf(0.8) - sample().point_in_cpf(0.8);
        assert!((shifted - g.origin_cpf).norm() < 1e-12);
    }

    #[test]
    fn round_trips_and_unknown_depth_is_zero_on_the_wire() {
        let mut g = sample();
        g.origin_cpf = Vector3::new(0.01, 0.0, -0.01);
        g.confidence = Some(0.5);
        let e = g.encode().expect("valid");
        let back = EyeGaze::decode("raw_gaze", e.array.as_ref(), &e.parameters).expect("decodes");
        assert_eq!(back, g);
        g.depth_m = Some(0.82);
        let e = g.encode().expect("valid");
        let back = EyeGaze::decode("raw_gaze", e.array.as_ref(), &e.parameters).expect("decodes");
        assert_eq!(back.depth_m, Some(0.82));
    }

    #[test]
    fn bad_samples_are_named() {
        let e = sample().encode().expect("valid");
        let nan: ArrayRef = Arc::new(Float64Array::from(vec![f64::NAN, 0.0, 0.0]));
        let err = EyeGaze::decode("raw_gaze", nan.as_ref(), &e.parameters).expect_err("NaN");
        assert!(err.to_string().contains("yaw"), "{err}");
        let short: ArrayRef = Arc::new(Float64Array::from(vec![0.1, 0.0]));
        assert!(EyeGaze::decode("raw_gaze", short.as_ref(), &e.parameters).is_err());
        let negative: ArrayRef = Arc::new(Float64Array::from(vec![0.1, 0.0, -1.0]));
        let err = EyeGaze::decode("raw_gaze", negative.as_ref(), &e.parameters).expect_err("depth");
        assert!(err.to_string().contains("depth"), "{err}");
        let err = EyeGaze::decode("raw_gaze", e.array.as_ref(), &MetadataParameters::new())
            .expect_err("no stamp");
        assert!(err.to_string().contains("stamp_ns"), "{err}");
    }
}
