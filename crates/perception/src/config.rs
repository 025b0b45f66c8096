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
//!
//! A file may start from another: `extends: other.yml` (relative to the file) takes that file's
//! settings and overrides them key by key. Mappings merge; anything else replaces; a mapping
//! naming another `backend:` than the base's replaces it whole (its keys are the new
//! backend's). An ablation is then the few keys it changes.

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

    /// The settings of the file at `path`, after its `extends:` chain.
    pub fn from_yaml_file(path: impl AsRef<Path>) -> Result<Self, PerceptionError> {
        let path = path.as_ref();
        let value = extended_yaml(path, 0)?;
        if value.is_null() {
            return Ok(Self::default());
        }
        serde_yaml::from_value(value)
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

/// Most `extends:` steps from one file: a longer chain is taken for a cycle.
const MAX_EXTENDS: usize = 8;

/// The YAML of the file at `path` on top of the file it `extends:`, if any.
fn extended_yaml(path: &Path, depth: usize) -> Result<serde_yaml::Value, PerceptionError> {
    let named =
        |e: &dyn std::fmt::Display| PerceptionError::Config(format!("{}: {e}", path.display()));
    if depth > MAX_EXTENDS {
        return Err(named(&format!(
            "more than {MAX_EXTENDS} `extends:` steps (do two files extend each other?)"
        )));
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| PerceptionError::Config(format!("reading {}: {e}", path.display())))?;
    let mut value: serde_yaml::Value = serde_yaml::from_str(&text).map_err(|e| named(&e))?;
    let Some(base) = value.as_mapping_mut().and_then(|m| m.remove("extends")) else {
        return Ok(value);
    };
    let Some(base) = base.as_str() else {
        return Err(named(
            &"`extends:` must name a file, e.g. `extends: perception-sim-sam.yml`",
        ));
    };
    let base = path.parent().unwrap_or(Path::new(".")).join(base);
    let mut merged = extended_yaml(&base, depth + 1)?;
    gaze2act_messages::yaml::overlay(&mut merged, value);
    Ok(merged)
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

    #[test]
    fn a_file_extends_another_key_by_key() {
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, text: &str| {
            let path = dir.path().join(name);
            std::fs::write(&path, text).unwrap();
            path
        };
        write(
            "base.yml",
            "grounding:\n  segmenter: { backend: graph, thresholds: [50] }\n  twin_margin: 0.2\n\
             tracker: { hold_s: 2.0 }\n",
        );
        // Overrides one key and keeps the rest; a new backend replaces the old one's keys.
        let child = write(
            "child.yml",
            "extends: base.yml\ngrounding:\n  twin_margin: 0.3\n  \
             refine_segmenter: { backend: graph, max_side: 200 }\n",
        );
        let c = PerceptionConfig::from_yaml_file(&child).unwrap();
        assert_eq!(c.grounding.twin_margin, 0.3);
        assert_eq!(c.tracker.hold_s, 2.0);
        let crate::segment::SegmenterConfig::Graph(g) = &c.grounding.segmenter else {
            panic!("{:?}", c.grounding.segmenter)
        };
        assert_eq!(g.thresholds, vec![50.0]);
        assert!(c.grounding.refine_segmenter.is_some());
        let swapped = write(
            "swapped.yml",
            "extends: base.yml\ngrounding:\n  segmenter: { backend: sim_sam, model: m }\n",
        );
        let c = PerceptionConfig::from_yaml_file(&swapped).unwrap();
        assert!(matches!(
            c.grounding.segmenter,
            crate::segment::SegmenterConfig::SimSam(_)
        ));
        // A missing base, a cycle and a base that is not a file name are named.
        let orphan = write("orphan.yml", "extends: nowhere.yml\n");
        let err = PerceptionConfig::from_yaml_file(&orphan)
            .unwrap_err()
            .to_string();
        assert!(err.contains("nowhere.yml"), "{err}");
        write("a.yml", "extends: b.yml\n");
        let b = write("b.yml", "extends: a.yml\n");
        let err = PerceptionConfig::from_yaml_file(&b)
            .unwrap_err()
            .to_string();
        assert!(err.contains("extends"), "{err}");
        let odd = write("odd.yml", "extends: [base.yml]\n");
        let err = PerceptionConfig::from_yaml_file(&odd)
            .unwrap_err()
            .to_string();
        assert!(err.contains("must name a file"), "{err}");
    }

    #[test]
    fn every_shipped_perception_config_loads() {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut loaded = 0;
        for entry in std::fs::read_dir(&configs).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if name.starts_with("perception") && name.ends_with(".yml") {
                let config = PerceptionConfig::from_yaml_file(&path)
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
                config.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
                loaded += 1;
            }
        }
        assert!(
            loaded >= 4,
            "only {loaded} perception configs in {}",
            configs.display()
        );
        let refine =
            PerceptionConfig::from_yaml_file(configs.join("perception-sim-sam-refine.yml"));
        let mut base =
            PerceptionConfig::from_yaml_file(configs.join("perception-sim-sam.yml")).unwrap();
        let mut refine = refine.unwrap();
        assert_ne!(
            refine.grounding.refine_segmenter.take(),
            base.grounding.refine_segmenter.take(),
            "the refine config names another refiner than the learned one"
        );
        assert_eq!(
            refine, base,
            "the refine config is the learned one but for its refiner"
        );
    }
}
