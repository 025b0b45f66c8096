//! The prompt renderer's settings: the `prompt:` section of the perception YAML (env `CONFIG`),
//! with env `MODE` overriding its `mode`, plus the output encoding and the frame buffer.

use std::path::PathBuf;
use std::str::FromStr;

use anyhow::{Context, bail};
use gaze2act_messages::ImageEncoding;
use gaze2act_node_env::{parse, var};
use gaze2act_perception::{PerceptionConfig, PromptConfig, PromptMode};

/// How `prompted_image` is encoded (env `ENCODING`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputEncoding {
    /// As the input frame: raw stays raw (`mono8` becomes `rgb8`: the prompt has colour),
    /// JPEG stays JPEG. The default.
    Same,
    Rgb8,
    Bgr8,
    Jpeg,
}

impl OutputEncoding {
    /// The encoding to send for an input frame encoded as `input`.
    pub fn for_input(self, input: ImageEncoding) -> ImageEncoding {
        match self {
            OutputEncoding::Same => match input {
                ImageEncoding::Mono8 => ImageEncoding::Rgb8,
                other => other,
            },
            OutputEncoding::Rgb8 => ImageEncoding::Rgb8,
            OutputEncoding::Bgr8 => ImageEncoding::Bgr8,
            OutputEncoding::Jpeg => ImageEncoding::Jpeg,
        }
    }
}

impl FromStr for OutputEncoding {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s.trim().to_ascii_lowercase().as_str() {
            "same" => Self::Same,
            "rgb8" => Self::Rgb8,
            "bgr8" => Self::Bgr8,
            "jpeg" | "jpg" => Self::Jpeg,
            other => bail!("env ENCODING={other:?}: use same, rgb8, bgr8 or jpeg"),
        })
    }
}

#[derive(Debug, Clone)]
pub struct NodeConfig {
    pub config_path: Option<PathBuf>,
    /// The `prompt:` section, `mode` already overridden by env `MODE`.
    pub prompt: PromptConfig,
    pub encoding: OutputEncoding,
    /// JPEG quality 1–100 when the output is JPEG (env `JPEG_QUALITY`, default 90).
    pub jpeg_quality: u8,
    /// Robot frames kept while their targets are on the way, and targets kept while their frame
    /// is (env `FRAME_BUFFER`, default 30).
    pub frame_buffer: usize,
}

impl NodeConfig {
    pub fn from_env() -> anyhow::Result<Self> {
        Self::from_sources(
            var("CONFIG").map(PathBuf::from),
            var("MODE"),
            var("ENCODING"),
            var("JPEG_QUALITY"),
            var("FRAME_BUFFER"),
        )
    }

    fn from_sources(
        config_path: Option<PathBuf>,
        mode: Option<String>,
        encoding: Option<String>,
        jpeg_quality: Option<String>,
        frame_buffer: Option<String>,
    ) -> anyhow::Result<Self> {
        let mut prompt = match &config_path {
            Some(path) => {
                PerceptionConfig::from_yaml_file(path)
                    .with_context(|| format!("perception config (env CONFIG={})", path.display()))?
                    .prompt
            }
            None => PromptConfig::default(),
        };
        if let Some(mode) = mode {
            prompt.mode = PromptMode::from_str(mode.trim()).context("env MODE")?;
        }
        prompt.validate()?;
        let jpeg_quality: u8 = match jpeg_quality {
            Some(s) => parse("JPEG_QUALITY", &s)?,
            None => 90,
        };
        if !(1..=100).contains(&jpeg_quality) {
            bail!("env JPEG_QUALITY={jpeg_quality} must be in 1..=100");
        }
        let frame_buffer = match frame_buffer {
            Some(s) => parse("FRAME_BUFFER", &s)?,
            None => 30,
        };
        if frame_buffer == 0 {
            bail!("env FRAME_BUFFER must be ≥ 1");
        }
        Ok(Self {
            config_path,
            prompt,
            encoding: encoding
                .as_deref()
                .map_or(Ok(OutputEncoding::Same), str::parse)?,
            jpeg_quality,
            frame_buffer,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_comes_from_the_yaml_unless_env_overrides_it() -> anyhow::Result<()> {
        let dir = std::env::temp_dir().join(format!("prompt-renderer-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let path = dir.join("perception.yml");
        std::fs::write(&path, "prompt: { mode: contour+heatmap, sigma_px: 8 }\n")?;
        let c = NodeConfig::from_sources(Some(path.clone()), None, None, None, None)?;
        assert_eq!(
            (c.prompt.mode, c.prompt.sigma_px),
            (PromptMode::ContourHeatmap, 8.0)
        );
        assert_eq!(c.encoding, OutputEncoding::Same);
        let c = NodeConfig::from_sources(
            Some(path),
            Some("none".into()),
            Some("jpeg".into()),
            None,
            Some("4".into()),
        )?;
        assert_eq!(
            (c.prompt.mode, c.encoding, c.frame_buffer),
            (PromptMode::None, OutputEncoding::Jpeg, 4)
        );
        let err = NodeConfig::from_sources(None, Some("outline".into()), None, None, None)
            .expect_err("bad mode");
        assert!(format!("{err:#}").contains("MODE"), "{err:#}");
        assert!(NodeConfig::from_sources(None, None, Some("png".into()), None, None).is_err());
        assert!(NodeConfig::from_sources(None, None, None, Some("0".into()), None).is_err());
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn same_encoding_keeps_raw_raw_and_jpeg_jpeg() {
        let same = OutputEncoding::Same;
        assert_eq!(same.for_input(ImageEncoding::Jpeg), ImageEncoding::Jpeg);
        assert_eq!(same.for_input(ImageEncoding::Bgr8), ImageEncoding::Bgr8);
        assert_eq!(same.for_input(ImageEncoding::Mono8), ImageEncoding::Rgb8);
        assert_eq!(
            OutputEncoding::Rgb8.for_input(ImageEncoding::Jpeg),
            ImageEncoding::Rgb8
        );
    }
}
