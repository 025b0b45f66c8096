//! The perception config file: one YAML with a section per stage, shared by the nodes and the
//! CLI (`--config FILE` / `CONFIG=FILE`). Every section and key is optional.
//!
//! ```yaml
//! grounding:
//!   features: { backend: handcrafted, patch_px: 8, scales: [0, 1, 2] }
//!   segmenter: { backend: graph, thresholds: [100, 300] }
//!   twin_margin: 0.05
//! fixation: { max_velocity_px_s: 400, min_duration_s: 0.1 }
//! prompt: { mode: contour+heatmap, thickness_px: 3, sigma_px: 12 }
//! tracker: { search_radius_px: 24, hold_s: 1.0 }
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::PerceptionError;
use crate::fixation::FixationConfig;
use crate::grounding::GroundingConfig;
use crate::prompt::PromptConfig;
use crate::tracker::TrackerConfig;

/// All perception settings.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionConfig {
    pub grounding: GroundingConfig,
    pub fixation: FixationConfig,
    pub prompt: PromptConfig,
    pub tracker: TrackerConfig,
}

impl PerceptionConfig {
    pub fn from_yaml_str(text: &str) -> Result<Self, PerceptionError> {
        if text.trim().is_empty() {
            return Ok(Self::default());
        }
        serde_yaml::from_str(text).map_err(|e| PerceptionError::Config(e.to_string()))
    }

    pub fn from_yaml_file(path: impl AsRef<Path>) -> Result<Self, PerceptionError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| PerceptionError::Config(format!("reading {}: {e}", path.display())))?;
        Self::from_yaml_str(&text)
            .map_err(|e| PerceptionError::Config(format!("{}: {e}", path.display())))
    }

    /// The settings of the file at `path`, or the defaults without one (a `--config` flag).
    pub fn from_optional_file(path: Option<&Path>) -> Result<Self, PerceptionError> {
        path.map_or_else(|| Ok(Self::default()), Self::from_yaml_file)
    }

    /// Checks the values serde cannot (ranges, combinations).
    pub fn validate(&self) -> Result<(), PerceptionError> {
        self.prompt.validate()?;
        self.tracker.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_yaml_keeps_defaults_and_unknown_keys_fail() {
        let c = PerceptionConfig::from_yaml_str("grounding: { twin_margin: 0.1 }").unwrap();
        assert_eq!(c.grounding.twin_margin, 0.1);
        assert_eq!(c.grounding.fine_radius, 1);
        let c = PerceptionConfig::from_yaml_str(
            "grounding: { features: { backend: handcrafted, patch_px: 4 } }",
        )
        .unwrap();
        assert!(
            matches!(c.grounding.features, crate::features::FeaturesConfig::Handcrafted(ref h) if h.patch_px == 4)
        );
        let err = PerceptionConfig::from_yaml_str("grounding: { twin_margn: 0.1 }").unwrap_err();
        assert!(err.to_string().contains("twin_margn"), "{err}");
        assert!(
            PerceptionConfig::from_yaml_str("grounding: { features: { backend: dino } }").is_err()
        );
    }
}
