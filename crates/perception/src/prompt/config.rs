//! What the prompt renderer draws and how: one YAML-loadable [`PromptConfig`].

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::PerceptionError;

/// Which visual prompt is drawn (paper App. "Gaze Prompt Design"): a contour for object-level
/// tasks, contour plus heatmap for part-level tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum PromptMode {
    /// Contour along the mask boundary, one colour per slot.
    #[default]
    #[serde(rename = "contour")]
    Contour,
    /// Gaussian heatmap inside the mask at `p_t` (only when `p_t ∈ m_t`).
    #[serde(rename = "heatmap")]
    Heatmap,
    /// Both; the contour is drawn over the heatmap.
    #[serde(rename = "contour+heatmap")]
    ContourHeatmap,
    /// Nothing: the frame is passed through untouched.
    #[serde(rename = "none")]
    None,
}

impl PromptMode {
    pub const ALL: [PromptMode; 4] = [
        PromptMode::Contour,
        PromptMode::Heatmap,
        PromptMode::ContourHeatmap,
        PromptMode::None,
    ];

    /// The name used in YAML and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            PromptMode::Contour => "contour",
            PromptMode::Heatmap => "heatmap",
            PromptMode::ContourHeatmap => "contour+heatmap",
            PromptMode::None => "none",
        }
    }

    pub fn draws_contour(self) -> bool {
        matches!(self, PromptMode::Contour | PromptMode::ContourHeatmap)
    }

    pub fn draws_heatmap(self) -> bool {
        matches!(self, PromptMode::Heatmap | PromptMode::ContourHeatmap)
    }
}

impl fmt::Display for PromptMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for PromptMode {
    type Err = PerceptionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PromptMode::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| {
                PerceptionError::Config(format!(
                    "unknown prompt mode `{s}`: use contour, heatmap, contour+heatmap or none"
                ))
            })
    }
}

/// Where the contour band lies relative to the mask boundary. Distances are Chebyshev (a square
/// neighbourhood); pixels outside the image count as outside the mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContourPlacement {
    /// Centred on the boundary pixels like `cv2.drawContours`: `⌈t/2⌉` pixels on the inside
    /// (the boundary pixels themselves and inwards) and `⌊t/2⌋` outside.
    #[default]
    #[serde(alias = "centered")]
    Centred,
    /// `t` pixels inwards from (and including) the boundary pixels; nothing outside the mask.
    Inside,
    /// `t` pixels just outside the mask; the object itself stays untouched.
    Outside,
}

impl ContourPlacement {
    /// (inside, outside) band widths in pixels for thickness `t`.
    pub(crate) fn split(self, t: u32) -> (u32, u32) {
        match self {
            ContourPlacement::Centred => (t.div_ceil(2), t / 2),
            ContourPlacement::Inside => (t, 0),
            ContourPlacement::Outside => (0, t),
        }
    }
}

/// The colour map applied to the heatmap value `H ∈ [0, 1]` (quantised to 256 levels).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColourMap {
    /// MATLAB/OpenCV-style jet: dark blue (0) → cyan → yellow → dark red (1).
    #[default]
    Jet,
    /// Black → red → yellow → white.
    Hot,
}

/// Prompt renderer settings. Every field has a default, so `{}` is a valid config; unknown keys
/// are rejected so that typos do not silently fall back to defaults.
///
/// ```yaml
/// mode: contour+heatmap       # contour | heatmap | contour+heatmap | none
/// thickness_px: 3
/// contour_placement: centred  # centred | inside | outside
/// slot_colours: [[0, 255, 0], [255, 0, 255]]
/// sigma_px: 12.0
/// heatmap_alpha: 0.6
/// heatmap_cutoff_sigmas: 3.0
/// colour_map: jet             # jet | hot
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PromptConfig {
    /// Which prompt to draw. Default `contour` (the paper's object-level prompt).
    pub mode: PromptMode,
    /// Contour band width in pixels, 1–64. Default 3.
    pub thickness_px: u32,
    /// Where the band lies relative to the boundary. Default `centred` (as `cv2.drawContours`).
    pub contour_placement: ContourPlacement,
    /// Contour colour (RGB) per target slot; slot `i` uses entry `i % len`. Default green,
    /// magenta, sky blue, amber. Must not be empty.
    pub slot_colours: Vec<[u8; 3]>,
    /// Gaussian σ of the heatmap in pixels, > 0. Default 12 (≈ 1/50 of a 640-pixel-wide frame, so
    /// the spot marks a part of a typical 100–150-pixel object rather than all of it).
    pub sigma_px: f32,
    /// Opacity at the heatmap's peak, 0–1; a pixel gets `heatmap_alpha · H` of the colour-mapped
    /// value, so the heatmap fades smoothly into the image. Default 0.6.
    pub heatmap_alpha: f32,
    /// Radius of the drawn heatmap in σ, > 0; beyond it (where `H < e^{-k²/2}`, 1.1 % at k = 3)
    /// no pixel is touched. Default 3.
    pub heatmap_cutoff_sigmas: f32,
    /// Colour map for the heatmap. Default `jet` (as `cv2.COLORMAP_JET`).
    pub colour_map: ColourMap,
}

impl Default for PromptConfig {
    fn default() -> Self {
        Self {
            mode: PromptMode::default(),
            thickness_px: 3,
            contour_placement: ContourPlacement::default(),
            slot_colours: vec![[0, 255, 0], [255, 0, 255], [0, 160, 255], [255, 191, 0]],
            sigma_px: 12.0,
            heatmap_alpha: 0.6,
            heatmap_cutoff_sigmas: 3.0,
            colour_map: ColourMap::default(),
        }
    }
}

/// Largest accepted contour thickness.
pub const MAX_THICKNESS_PX: u32 = 64;

impl PromptConfig {
    /// Parses and validates a YAML document.
    pub fn from_yaml(text: &str) -> Result<Self, PerceptionError> {
        let config: PromptConfig = serde_yaml::from_str(text)
            .map_err(|e| PerceptionError::Config(format!("prompt: {e}")))?;
        config.validate()?;
        Ok(config)
    }

    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        let bad = |reason: String| Err(PerceptionError::Config(format!("prompt: {reason}")));
        if !(1..=MAX_THICKNESS_PX).contains(&self.thickness_px) {
            return bad(format!(
                "thickness_px is {}, must be 1–{MAX_THICKNESS_PX}",
                self.thickness_px
            ));
        }
        if self.slot_colours.is_empty() {
            return bad("slot_colours is empty, give at least one [r, g, b]".into());
        }
        if !(self.sigma_px.is_finite() && self.sigma_px > 0.0) {
            return bad(format!("sigma_px is {}, must be > 0", self.sigma_px));
        }
        if !(0.0..=1.0).contains(&self.heatmap_alpha) {
            return bad(format!(
                "heatmap_alpha is {}, must be within 0–1",
                self.heatmap_alpha
            ));
        }
        if !(self.heatmap_cutoff_sigmas.is_finite() && self.heatmap_cutoff_sigmas > 0.0) {
            return bad(format!(
                "heatmap_cutoff_sigmas is {}, must be > 0",
                self.heatmap_cutoff_sigmas
            ));
        }
        Ok(())
    }

    /// The contour colour of a slot (the list cycles).
    pub fn slot_colour(&self, slot: u8) -> [u8; 3] {
        let n = self.slot_colours.len().max(1);
        self.slot_colours
            .get(usize::from(slot) % n)
            .copied()
            .unwrap_or([0, 255, 0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_names_round_trip_through_serde_and_from_str() {
        for mode in PromptMode::ALL {
            assert_eq!(mode.as_str().parse::<PromptMode>().unwrap(), mode);
            let yaml = serde_yaml::to_string(&mode).unwrap();
            assert_eq!(yaml.trim(), mode.as_str());
            assert_eq!(serde_yaml::from_str::<PromptMode>(&yaml).unwrap(), mode);
        }
        assert!("contour_heatmap".parse::<PromptMode>().is_err());
    }

    #[test]
    fn yaml_defaults_and_validation() {
        let c = PromptConfig::from_yaml("{}").unwrap();
        assert_eq!(c, PromptConfig::default());
        let c = PromptConfig::from_yaml(
            "mode: contour+heatmap\nsigma_px: 20\ncontour_placement: centered\n",
        )
        .unwrap();
        assert_eq!(c.mode, PromptMode::ContourHeatmap);
        assert_eq!(c.sigma_px, 20.0);
        let err = PromptConfig::from_yaml("thickness: 3")
            .unwrap_err()
            .to_string();
        assert!(err.contains("thickness"), "{err}");
        for bad in [
            "thickness_px: 0",
            "slot_colours: []",
            "sigma_px: -1",
            "heatmap_alpha: 1.5",
            "heatmap_cutoff_sigmas: 0",
        ] {
            assert!(PromptConfig::from_yaml(bad).is_err(), "{bad} accepted");
        }
    }

    #[test]
    fn slot_colours_cycle() {
        let c = PromptConfig {
            slot_colours: vec![[1, 2, 3], [4, 5, 6]],
            ..PromptConfig::default()
        };
        assert_eq!(c.slot_colour(0), [1, 2, 3]);
        assert_eq!(c.slot_colour(1), [4, 5, 6]);
        assert_eq!(c.slot_colour(2), [1, 2, 3]);
    }

    #[test]
    fn placement_splits_thickness() {
        assert_eq!(ContourPlacement::Centred.split(3), (2, 1));
        assert_eq!(ContourPlacement::Centred.split(1), (1, 0));
        assert_eq!(ContourPlacement::Centred.split(4), (2, 2));
        assert_eq!(ContourPlacement::Inside.split(3), (3, 0));
        assert_eq!(ContourPlacement::Outside.split(3), (0, 3));
    }
}
