//! Shared fixtures of the integration tests.
#![allow(dead_code)]

use std::path::Path;
use std::sync::Arc;

use arrow::array::{ArrayRef, Float32Array, Int64Array, StringArray, StructArray};
use arrow::datatypes::{DataType, Field};
use gaze2act_messages::{Image, Message, MetadataParameters, Parameter};
use gaze2act_recording::{MessageRecord, RecordedMessage, RecordingWriter, WriterOptions};

pub type TestResult = Result<(), Box<dyn std::error::Error>>;

/// A message as the tests write it.
pub struct Sample {
    pub topic: &'static str,
    pub source: &'static str,
    pub parameters: MetadataParameters,
    pub array: ArrayRef,
}

pub fn every_parameter() -> MetadataParameters {
    let ts = chrono::DateTime::from_timestamp(1_700_000_000, 987_654_321).expect("valid time");
    MetadataParameters::from([
        ("b".to_owned(), Parameter::Bool(false)),
        ("i".to_owned(), Parameter::Integer(-42)),
        ("s".to_owned(), Parameter::String("robot/head".to_owned())),
        ("li".to_owned(), Parameter::ListInt(vec![7, 7, 7])),
        ("f".to_owned(), Parameter::Float(std::f64::consts::PI)),
        (
            "lf".to_owned(),
            Parameter::ListFloat(vec![0.1, -0.0, 1e300]),
        ),
        (
            "ls".to_owned(),
            Parameter::ListString(vec!["left_arm".into(), "right_arm".into()]),
        ),
        ("t".to_owned(), Parameter::Timestamp(ts)),
    ])
}

/// A mix of topics and Arrow types, `n` rounds of them.
pub fn samples(n: usize) -> Vec<Sample> {
    let mut out = Vec::new();
    for i in 0..n {
        let ints: ArrayRef = Arc::new(Int64Array::from(vec![i as i64, 1]));
        let names: ArrayRef = Arc::new(StringArray::from(vec!["cup", "plate"]));
        let targets = StructArray::from(vec![
            (Arc::new(Field::new("slot", DataType::Int64, true)), ints),
            (Arc::new(Field::new("name", DataType::Utf8, true)), names),
        ]);
        let mut params = every_parameter();
        params.insert("n".to_owned(), Parameter::Integer(i as i64));
        out.push(Sample {
            topic: "gaze",
            source: "aria-capture/gaze",
            parameters: params.clone(),
            array: Arc::new(Float32Array::from(vec![i as f32 + 0.5, 240.25])),
        });
        out.push(Sample {
            topic: "trigger",
            source: "voice-trigger/trigger",
            parameters: params.clone(),
            array: Arc::new(StringArray::from(vec![format!("take {i}")])),
        });
        out.push(Sample {
            topic: "targets",
            source: "grounding/targets",
            parameters: params,
            array: Arc::new(targets),
        });
        let image = Image::from_rgb8(
            4,
            3,
            (0..36).map(|v| (v + i) as u8).collect(),
            "robot/head",
            1_000 + i as u64,
            i as u64,
        );
        let enc = image.encode().expect("valid image");
        out.push(Sample {
            topic: "robot_image",
            source: "realsense-capture/image",
            parameters: enc.parameters,
            array: enc.array,
        });
    }
    out
}

/// Writes `samples` with log times 10 ms apart from `t0` and returns the log times.
pub fn write(
    path: &Path,
    options: WriterOptions,
    samples: &[Sample],
) -> Result<Vec<u64>, gaze2act_recording::RecordingError> {
    let mut writer: RecordingWriter = options.create(path)?;
    let t0 = 1_700_000_000_000_000_000u64;
    let mut times = Vec::new();
    for (i, s) in samples.iter().enumerate() {
        let t = t0 + i as u64 * 10_000_000;
        writer.write(&MessageRecord {
            topic: s.topic,
            source: s.source,
            log_time_ns: t,
            publish_time_ns: t - 1_000,
            parameters: &s.parameters,
            array: s.array.as_ref(),
        })?;
        times.push(t);
    }
    writer.finish()?;
    Ok(times)
}

/// Bit-exact comparison of a read message with the sample it came from.
pub fn same(sample: &Sample, msg: &RecordedMessage) -> bool {
    let json = |p: &MetadataParameters| gaze2act_recording::parameters_to_json(p).ok();
    msg.topic == sample.topic
        && msg.source == sample.source
        && msg.array.to_data() == sample.array.to_data()
        && json(&msg.parameters) == json(&sample.parameters)
        && msg.parameters == sample.parameters
}
