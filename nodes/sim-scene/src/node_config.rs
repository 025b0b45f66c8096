//! Node configuration: the scene YAML path plus environment overrides of its `output` section.

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use gaze2act_sim::{FrameEncoding, SceneConfig};

/// Default scene when neither `SCENE` nor an argument is given.
const DEFAULT_SCENE: &str = "configs/sim/scene-default.yml";

/// Everything the node needs to start.
#[derive(Debug, Clone)]
pub struct NodeConfig {
    pub scene: SceneConfig,
}

impl NodeConfig {
    /// Reads the scene from `SCENE` (env) or the first argument (`args:` in the dataflow), falling
    /// back to `configs/sim/scene-default.yml`; then applies `ENCODING` (`jpeg`|`rgb8`),
    /// `JPEG_QUALITY` (1..=100) and `LOOP` (`true`|`false`) from the environment.
    pub fn from_env_and_args() -> anyhow::Result<Self> {
        let path = std::env::var_os("SCENE")
            .map(PathBuf::from)
            .or_else(|| std::env::args_os().nth(1).map(PathBuf::from))
            .unwrap_or_else(|| PathBuf::from(DEFAULT_SCENE));
        let mut scene = SceneConfig::from_yaml_file(&path).with_context(|| {
            format!(
                "scene config {} (set SCENE=<path> or the node's args)",
                path.display()
            )
        })?;
        apply_overrides(&mut scene, |key| std::env::var(key).ok())?;
        Ok(Self { scene })
    }
}

/// Applies the environment overrides read through `var`.
fn apply_overrides(
    scene: &mut SceneConfig,
    var: impl Fn(&str) -> Option<String>,
) -> anyhow::Result<()> {
    if let Some(value) = var("ENCODING") {
        scene.output.encoding = match value.trim().to_ascii_lowercase().as_str() {
            "jpeg" | "jpg" => FrameEncoding::Jpeg,
            "rgb8" => FrameEncoding::Rgb8,
            other => bail!("ENCODING={other:?}: expected `jpeg` or `rgb8`"),
        };
    }
    if let Some(value) = var("JPEG_QUALITY") {
        let quality: u8 = value
            .trim()
            .parse()
            .ok()
            .filter(|q| (1..=100).contains(q))
            .with_context(|| format!("JPEG_QUALITY={value:?}: expected an integer in 1..=100"))?;
        scene.output.jpeg_quality = quality;
    }
    if let Some(value) = var("LOOP") {
        scene.output.loop_episode = gaze2act_node_env::parse_bool("LOOP", &value)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> SceneConfig {
        SceneConfig::from_yaml_str("objects: []\n").expect("minimal scene")
    }

    #[test]
    fn overrides_apply_and_bad_values_fail() {
        let mut s = scene();
        let vars = |key: &str| match key {
            "ENCODING" => Some("rgb8".to_owned()),
            "JPEG_QUALITY" => Some("70".to_owned()),
            "LOOP" => Some("true".to_owned()),
            _ => None,
        };
        apply_overrides(&mut s, vars).expect("valid overrides");
        assert_eq!(s.output.encoding, FrameEncoding::Rgb8);
        assert_eq!(s.output.jpeg_quality, 70);
        assert!(s.output.loop_episode);

        let err = apply_overrides(&mut scene(), |k| {
            (k == "JPEG_QUALITY").then(|| "0".to_owned())
        })
        .expect_err("quality 0");
        assert!(err.to_string().contains("JPEG_QUALITY"));
        let err = apply_overrides(&mut scene(), |k| {
            (k == "ENCODING").then(|| "png".to_owned())
        })
        .expect_err("png");
        assert!(err.to_string().contains("ENCODING"));
    }
}
