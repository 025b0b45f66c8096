//! Settings from the node's `env:` in the dataflow YAML.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use gaze2act_aria::{AriaCalibration, Orientation};
use gaze2act_node_env::{parse, var};

#[derive(Debug, Clone)]
pub struct ViewConfig {
    pub orientation: Orientation,
    /// Metres, for gaze samples without depth (Gen1 MPS general gaze).
    pub default_depth_m: f64,
    /// A gaze sample farther than this from every frame gets no `ego_seq`.
    pub max_skew: Duration,
    /// `rgb8` (as captured) or `jpeg` at this quality.
    pub jpeg_quality: Option<u8>,
    /// A calibration file that replaces the `calibration` topic (e.g. for a recording without one).
    pub calibration: Option<(PathBuf, AriaCalibration)>,
    /// Stay up this long after the inputs close: dora drops the messages a receiver has not
    /// taken yet when their sender exits, and a slow receiver (the recorder, on raw frames) can
    /// be seconds behind.
    pub linger: Duration,
}

impl ViewConfig {
    pub fn from_env() -> anyhow::Result<Self> {
        Self::from_lookup(&var)
    }

    pub fn from_lookup(get: &impl Fn(&str) -> Option<String>) -> anyhow::Result<Self> {
        let orientation = match get("ORIENTATION") {
            None => Orientation::Upright,
            Some(v) => {
                Orientation::parse(&v).map_err(|e| anyhow::anyhow!("env ORIENTATION: {e}"))?
            }
        };
        let default_depth_m = match get("DEFAULT_DEPTH_M") {
            None => 1.0,
            Some(v) => parse::<f64>("DEFAULT_DEPTH_M", &v)?,
        };
        if !(default_depth_m.is_finite() && default_depth_m > 0.0) {
            bail!("env DEFAULT_DEPTH_M={default_depth_m}: must be a positive number of metres");
        }
        let max_skew_ms = match get("MAX_SKEW_MS") {
            None => 50.0,
            Some(v) => parse::<f64>("MAX_SKEW_MS", &v)?,
        };
        if !(max_skew_ms.is_finite() && max_skew_ms >= 0.0) {
            bail!("env MAX_SKEW_MS={max_skew_ms}: must be ≥ 0");
        }
        let jpeg_quality = match get("ENCODING").as_deref().map(str::to_ascii_lowercase) {
            None => None,
            Some(e) if e == "rgb8" => None,
            Some(e) if e == "jpeg" => Some(match get("JPEG_QUALITY") {
                None => 90,
                Some(q) => parse::<u8>("JPEG_QUALITY", &q)?.clamp(1, 100),
            }),
            Some(other) => bail!("env ENCODING={other:?}: expected rgb8 or jpeg"),
        };
        let calibration = match get("CALIB") {
            None => None,
            Some(path) => {
                let path = PathBuf::from(path);
                let calibration = AriaCalibration::from_file(&path).context("env CALIB")?;
                Some((path, calibration))
            }
        };
        let linger_s = match get("LINGER_S") {
            None => 1.0,
            Some(v) => parse::<f64>("LINGER_S", &v)?,
        };
        if !(linger_s.is_finite() && linger_s >= 0.0) {
            bail!("env LINGER_S={linger_s}: must be ≥ 0 seconds");
        }
        Ok(Self {
            linger: Duration::from_secs_f64(linger_s),
            orientation,
            default_depth_m,
            max_skew: Duration::from_secs_f64(max_skew_ms / 1000.0),
            jpeg_quality,
            calibration,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lookup(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let pairs: Vec<(String, String)> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |name| {
            pairs
                .iter()
                .find(|(k, _)| k == name)
                .map(|(_, v)| v.clone())
        }
    }

    #[test]
    fn defaults_and_named_errors() {
        let c = ViewConfig::from_lookup(&lookup(&[])).expect("defaults");
        assert_eq!(c.orientation, Orientation::Upright);
        assert_eq!((c.default_depth_m, c.jpeg_quality), (1.0, None));
        let c =
            ViewConfig::from_lookup(&lookup(&[("ENCODING", "JPEG"), ("ORIENTATION", "sensor")]))
                .expect("jpeg");
        assert_eq!(
            (c.jpeg_quality, c.orientation),
            (Some(90), Orientation::Sensor)
        );
        for (k, v) in [
            ("DEFAULT_DEPTH_M", "-1"),
            ("MAX_SKEW_MS", "x"),
            ("ENCODING", "png"),
            ("ORIENTATION", "left"),
            ("CALIB", "/nonexistent/calib.json"),
        ] {
            let e = ViewConfig::from_lookup(&lookup(&[(k, v)])).expect_err(k);
            assert!(format!("{e:#}").contains(k), "{k}: {e:#}");
        }
    }
}
