//! `gaze2act aria project`: eye gaze (yaw, pitch, depth in the CPF) to an Aria RGB pixel with a
//! device's calibration — the projection `nodes/aria-view` applies live, for checking a
//! calibration or a recording by hand.

use std::io::{BufRead, Write};
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use gaze2act_aria::{AriaCalibration, EyeGaze, GazeProjector, Orientation};
use nalgebra::Vector3;
use serde::Deserialize;
use serde_json::json;

#[derive(Args)]
pub struct AriaArgs {
    #[command(subcommand)]
    command: AriaCommand,
}

#[derive(Subcommand)]
enum AriaCommand {
    /// Project gaze to an RGB pixel: prints `{"pixel":[u,v]}`, or `{"pixel":null}` when the
    /// gaze falls outside the camera's valid image circle.
    ///
    /// CALIB.json holds the RGB FISHEYE624 parameters, image size, T_device_rgb and
    /// T_device_cpf (write one from a VRS or a live device with
    /// `bin/aria-capture write-calib`, see nodes/aria-capture/README.md).
    ///
    /// Pixels are in the sensor's orientation unless --upright (the view nodes/aria-view sends
    /// by default: turned 90° clockwise).
    ///
    /// Examples:
    ///   gaze2act aria project --calib calib.json --gaze -0.3657,-0.1220,1.0
    ///   gaze2act aria project --calib calib.json --gaze 0.1,-0.2,      # depth unknown: --default-depth
    ///   gaze2act aria project --calib calib.json --batch gaze.jsonl    # {"yaw":…,"pitch":…,"depth_m":…} per line
    Project(ProjectArgs),
}

#[derive(Args)]
struct ProjectArgs {
    /// The calibration file (JSON).
    #[arg(long)]
    calib: PathBuf,
    /// One sample: YAW,PITCH,DEPTH (radians, radians, metres; an empty or 0 depth is unknown).
    #[arg(
        long,
        value_name = "YAW,PITCH,DEPTH",
        conflicts_with = "batch",
        required_unless_present = "batch"
    )]
    gaze: Option<String>,
    /// Many samples: a JSON-lines file (`-` for stdin) of `{"yaw": rad, "pitch": rad,
    /// "depth_m": m?, "origin_cpf": [x, y, z]?}`; one output line per input line.
    #[arg(long)]
    batch: Option<PathBuf>,
    /// Depth for samples without one, metres.
    #[arg(long, default_value_t = 1.0)]
    default_depth: f64,
    /// Pixels of the upright view instead of the sensor's orientation.
    #[arg(long)]
    upright: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BatchLine {
    yaw: f64,
    pitch: f64,
    #[serde(default)]
    depth_m: Option<f64>,
    #[serde(default)]
    origin_cpf: Option<[f64; 3]>,
    /// Passed through to the output line, to pair answers with questions.
    #[serde(default)]
    id: Option<serde_json::Value>,
}

pub fn run(args: AriaArgs) -> Result<()> {
    match args.command {
        AriaCommand::Project(args) => project(args),
    }
}

fn project(args: ProjectArgs) -> Result<()> {
    let calibration = AriaCalibration::from_file(&args.calib)?;
    let orientation = if args.upright {
        Orientation::Upright
    } else {
        Orientation::Sensor
    };
    let projector = GazeProjector::new(calibration, orientation, args.default_depth)
        .context("--default-depth")?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    if let Some(text) = &args.gaze {
        let gaze = parse_triple(text).with_context(|| format!("--gaze {text:?}"))?;
        writeln!(out, "{}", answer(&projector, &gaze, None))?;
        return Ok(());
    }
    let path = args
        .batch
        .as_ref()
        .expect("clap requires --gaze or --batch");
    let reader: Box<dyn BufRead> = if path.as_os_str() == "-" {
        Box::new(std::io::stdin().lock())
    } else {
        let file = std::fs::File::open(path)
            .with_context(|| format!("cannot open --batch {}", path.display()))?;
        Box::new(std::io::BufReader::new(file))
    };
    let mut bad = 0usize;
    for (number, line) in reader.lines().enumerate() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        if line.trim().is_empty() {
            continue;
        }
        // A bad line answers with its error and the batch goes on, so outputs stay in step.
        match parse_line(&line) {
            Ok((gaze, id)) => writeln!(out, "{}", answer(&projector, &gaze, id))?,
            Err(e) => {
                bad += 1;
                let message = format!("line {}: {e:#}", number + 1);
                eprintln!("{message}");
                writeln!(out, "{}", json!({ "pixel": null, "error": message }))?;
            }
        }
    }
    if bad > 0 {
        bail!("{bad} line(s) of {} could not be read", path.display());
    }
    Ok(())
}

fn answer(projector: &GazeProjector, gaze: &EyeGaze, id: Option<serde_json::Value>) -> String {
    let pixel = projector.pixel_f64(gaze);
    let mut value = json!({ "pixel": pixel });
    if let Some(id) = id {
        value["id"] = id;
    }
    value.to_string()
}

/// A sample checked as the `raw_gaze` topic checks it; depth 0 is unknown, as on the wire.
fn sample(yaw: f64, pitch: f64, depth: Option<f64>, origin: [f64; 3]) -> Result<EyeGaze> {
    let gaze = EyeGaze {
        yaw_rad: yaw,
        pitch_rad: pitch,
        depth_m: depth.filter(|&d| d != 0.0),
        origin_cpf: Vector3::from(origin),
        stamp_ns: 0,
        confidence: None,
        source: None,
    };
    gaze.check().map_err(anyhow::Error::msg)?;
    Ok(gaze)
}

fn parse_triple(text: &str) -> Result<EyeGaze> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let number = |name: &str, s: &str| -> Result<f64> {
        s.parse::<f64>()
            .with_context(|| format!("{name} {s:?} is not a number"))
    };
    match parts.as_slice() {
        [yaw, pitch] => sample(number("yaw", yaw)?, number("pitch", pitch)?, None, [0.0; 3]),
        [yaw, pitch, depth] => {
            let depth = if depth.is_empty() {
                None
            } else {
                Some(number("depth", depth)?)
            };
            sample(
                number("yaw", yaw)?,
                number("pitch", pitch)?,
                depth,
                [0.0; 3],
            )
        }
        _ => bail!("expected YAW,PITCH,DEPTH (radians, radians, metres)"),
    }
}

fn parse_line(line: &str) -> Result<(EyeGaze, Option<serde_json::Value>)> {
    let l: BatchLine = serde_json::from_str(line).context("not a gaze line")?;
    let gaze = sample(l.yaw, l.pitch, l.depth_m, l.origin_cpf.unwrap_or([0.0; 3]))?;
    Ok((gaze, l.id))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triples_and_lines_parse_with_named_errors() {
        let g = parse_triple("-0.3,0.1,0.5").expect("triple");
        assert_eq!((g.yaw_rad, g.pitch_rad, g.depth_m), (-0.3, 0.1, Some(0.5)));
        assert_eq!(
            parse_triple("0.1, 0.2,").expect("empty depth").depth_m,
            None
        );
        assert_eq!(parse_triple("0.1,0.2,0").expect("zero depth").depth_m, None);
        assert!(format!("{:#}", parse_triple("0.1,x,1").expect_err("x")).contains("pitch"));
        assert!(parse_triple("0.1,0.2,-1").is_err());
        assert!(parse_triple("1").is_err());
        assert!(parse_triple("NaN,0,1").is_err());
        let (g, id) =
            parse_line(r#"{"yaw":0.1,"pitch":-0.2,"origin_cpf":[0.01,0,0],"id":7}"#).expect("line");
        assert_eq!((g.origin_cpf.x, id), (0.01, Some(json!(7))));
        assert!(parse_line(r#"{"yaw":0.1}"#).is_err());
        assert!(parse_line(r#"{"yaw":0.1,"pitch":0,"depht_m":1}"#).is_err());
    }
}
