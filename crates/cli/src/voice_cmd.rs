//! `gaze2act voice detect|devices`: run the voice trigger's keyword spotter on a recording, the
//! way a user tunes a keyword's threshold offline, and list the microphones it could use.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use gaze2act_voice::{DEFAULT_THRESHOLD, Keyword, KeywordSpotter, SpotterConfig, audio, mic};
use serde_json::json;

#[derive(Args)]
pub struct VoiceArgs {
    #[command(subcommand)]
    command: VoiceCommand,
}

#[derive(Subcommand)]
enum VoiceCommand {
    /// Spot keywords in a recording: one JSON line per detection,
    /// `{"keyword":…,"t_s":…,"start_s":…,"end_s":…}`, in seconds from the start of the file:
    /// t_s when the spotter fired (where the live node would send the trigger), start_s and
    /// end_s the phrase itself.
    ///
    /// The audio is a 16 kHz WAV (several channels are averaged) or a headerless .raw of 16 kHz
    /// mono signed 16-bit little-endian samples. Raise a keyword's threshold (1e-5, 1, 1e10)
    /// until false alarms in recordings without it stop; lower it (1e-10, 1e-20, 1e-30) while
    /// it is missed where it is said. Put the value in configs/voice-trigger.yml.
    #[command(after_help = "Examples:
  gaze2act voice detect --audio /usr/share/pocketsphinx/test/data/goforward.raw --keyword 'go forward'
      {\"keyword\":\"go forward\",\"t_s\":1.4,\"start_s\":0.45,\"end_s\":1.22}
  gaze2act voice detect --audio me.wav --keyword handover --keyword place --threshold 1e-20
  gaze2act voice detect --audio me.wav --keyword handover/1e-20 --keyword place/1e-18")]
    Detect(DetectArgs),
    /// List the capture devices the microphone source can open (names for `device:`).
    Devices,
}

#[derive(Args)]
struct DetectArgs {
    /// The recording (.wav or .raw).
    #[arg(long)]
    audio: PathBuf,
    /// A phrase to spot, as dictionary words; `PHRASE/THRESHOLD` gives it its own threshold.
    /// Repeat for several.
    #[arg(long = "keyword", required = true, value_name = "PHRASE")]
    keywords: Vec<String>,
    /// Threshold of the keywords without their own (PocketSphinx's default is 1).
    #[arg(long, default_value_t = DEFAULT_THRESHOLD)]
    threshold: f64,
    /// Acoustic model folder (default: Debian's en-us model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Pronunciation dictionary (default: Debian's cmudict-en-us.dict).
    #[arg(long)]
    dict: Option<PathBuf>,
    /// Drop a repeat of the same keyword within this many seconds (as the node does).
    #[arg(long, default_value_t = 1.0)]
    debounce: f64,
}

pub fn run(args: VoiceArgs) -> Result<()> {
    match args.command {
        VoiceCommand::Detect(a) => detect(a),
        VoiceCommand::Devices => {
            let devices = mic::input_devices()?;
            if devices.is_empty() {
                eprintln!("no capture devices (`arecord -l` lists what ALSA sees)");
            }
            for d in devices {
                println!("{d}");
            }
            Ok(())
        }
    }
}

/// `PHRASE` or `PHRASE/THRESHOLD`.
fn keyword(arg: &str, default_threshold: f64) -> Result<Keyword> {
    match arg.rsplit_once('/') {
        Some((phrase, threshold)) => {
            let threshold: f64 = threshold.trim().parse().with_context(|| {
                format!(
                    "--keyword {arg:?}: {threshold:?} after '/' is not a threshold such as 1e-20"
                )
            })?;
            Ok(Keyword::new(phrase, threshold))
        }
        None => Ok(Keyword::new(arg, default_threshold)),
    }
}

fn detect(a: DetectArgs) -> Result<()> {
    let keywords = a
        .keywords
        .iter()
        .map(|k| keyword(k, a.threshold))
        .collect::<Result<Vec<_>>>()?;
    let mut config = SpotterConfig::new(keywords);
    config.debounce_s = a.debounce;
    if let Some(model) = a.model {
        config.model = model;
    }
    if let Some(dict) = a.dict {
        config.dict = dict;
    }
    let samples = audio::read_audio(&a.audio)?;
    if samples.is_empty() {
        bail!("`{}` holds no audio", a.audio.display());
    }
    let mut spotter = KeywordSpotter::new(&config)?;
    for d in spotter.detect_all(&samples)? {
        // Frames are 10 ms: two decimals say all there is.
        let s = |t: f64| (t * 100.0).round() / 100.0;
        println!(
            "{}",
            json!({
                "keyword": d.keyword,
                "t_s": s(d.confirmed_s),
                "start_s": s(d.start_s),
                "end_s": s(d.t_s),
            })
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyword_arguments_take_an_optional_threshold() -> Result<()> {
        assert_eq!(keyword("go forward", 1.0)?, Keyword::new("go forward", 1.0));
        assert_eq!(keyword("place/1e-18", 1.0)?, Keyword::new("place", 1e-18));
        let err = format!(
            "{:#}",
            keyword("place/often", 1.0).expect_err("bad threshold")
        );
        assert!(err.contains("often"), "{err}");
        Ok(())
    }
}
