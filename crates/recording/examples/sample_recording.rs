//! Writes a small synthetic recording: `cargo run --release -p gaze2act-recording --example
//! sample_recording -- OUT.mcap [SECONDS]` (640×480 rgb8 frames at 30 Hz, JPEG frames at 10 Hz,
//! gaze at 100 Hz, a keyword trigger and a struct, every `Parameter` variant on the gaze topic).

use std::sync::Arc;

use arrow::array::{ArrayRef, Float32Array, Int64Array, StringArray, StructArray};
use arrow::datatypes::{DataType, Field};
use gaze2act_messages::{Image, Message, MetadataParameters, Parameter};
use gaze2act_recording::{MessageRecord, RecordingWriter};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or("usage: sample_recording OUT.mcap [SECONDS]")?;
    let seconds: f64 = args.next().map_or(Ok(2.0), |s| s.parse())?;
    let mut writer = RecordingWriter::create(&path)?;
    let t0 = gaze2act_recording::now_ns();
    let end_ms = (seconds * 1000.0) as u64;
    for ms in 0..end_ms {
        let t = t0 + ms * 1_000_000;
        let mut write = |topic: &str, parameters: &MetadataParameters, array: &ArrayRef| {
            writer.write(&MessageRecord {
                topic,
                source: "sample/source",
                log_time_ns: t,
                publish_time_ns: t - 250_000,
                parameters,
                array: array.as_ref(),
            })
        };
        if ms % 10 == 0 {
            let mut p = MetadataParameters::from([
                ("stamp_ns".to_owned(), Parameter::Integer(t as i64)),
                (
                    "confidence".to_owned(),
                    Parameter::Float(0.1 + ms as f64 / 7.0),
                ),
                ("flag".to_owned(), Parameter::Bool(ms % 20 == 0)),
                ("ids".to_owned(), Parameter::ListInt(vec![ms as i64, -1])),
                (
                    "range".to_owned(),
                    Parameter::ListFloat(vec![-0.5, f64::NAN]),
                ),
                (
                    "groups".to_owned(),
                    Parameter::ListString(vec!["left_arm".into()]),
                ),
                ("frame".to_owned(), Parameter::String("aria/rgb".into())),
            ]);
            if let Some(ts) = timestamp_param(t) {
                p.insert("wall".to_owned(), ts);
            }
            let gaze: ArrayRef = Arc::new(Float32Array::from(vec![ms as f32 * 0.25, 240.5]));
            write("gaze", &p, &gaze)?;
        }
        if ms % 33 == 0 {
            let seq = ms / 33;
            let rgb: Vec<u8> = (0..640 * 480 * 3)
                .map(|i| ((i / 3 + seq as usize * 7) % 251) as u8)
                .collect();
            let enc = Image::from_rgb8(640, 480, rgb, "robot/head", t, seq).encode()?;
            write("robot_image", &enc.parameters, &enc.array)?;
        }
        if ms % 100 == 0 {
            let rgb: Vec<u8> = (0..160 * 120 * 3).map(|i| (i % 256) as u8).collect();
            let enc =
                Image::jpeg_from_rgb8(160, 120, &rgb, 80, "aria/rgb", t, ms / 100)?.encode()?;
            write("ego_image", &enc.parameters, &enc.array)?;
        }
        if ms % 500 == 0 {
            let p = MetadataParameters::from([("slot".to_owned(), Parameter::Integer(0))]);
            let kw: ArrayRef = Arc::new(StringArray::from(vec!["handover"]));
            write("trigger", &p, &kw)?;
            let slots: ArrayRef = Arc::new(Int64Array::from(vec![0, 1]));
            let names: ArrayRef = Arc::new(StringArray::from(vec![Some("cup"), None]));
            let targets: ArrayRef = Arc::new(StructArray::from(vec![
                (Arc::new(Field::new("slot", DataType::Int64, true)), slots),
                (Arc::new(Field::new("name", DataType::Utf8, true)), names),
            ]));
            write("targets", &MetadataParameters::new(), &targets)?;
        }
    }
    let stats = writer.finish()?;
    println!(
        "wrote {} messages ({} bytes) to {path}",
        stats.messages, stats.bytes
    );
    Ok(())
}

/// A `Parameter::Timestamp` at `ns` since the UNIX epoch.
fn timestamp_param(ns: u64) -> Option<Parameter> {
    let ns = i64::try_from(ns).ok()?;
    Some(Parameter::Timestamp(
        chrono::DateTime::from_timestamp_nanos(ns),
    ))
}
