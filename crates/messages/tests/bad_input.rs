//! Each kind of bad input is a typed error naming the topic and the field, never a panic.

use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, Float32Array, Float64Array, Int32Array, StringArray, StructArray, UInt8Array,
};
use gaze2act_messages::{
    ActionChunk, DecodeError, Gaze, Image, JointLayout, Message, MetadataParameters, Parameter,
    PixelBox, RleMask, RobotState, Target, TargetStatus, Targets, Trigger,
};

fn image_params(encoding: &str, width: i64, height: i64) -> MetadataParameters {
    let mut p = MetadataParameters::new();
    p.insert("encoding".into(), Parameter::String(encoding.into()));
    p.insert("width".into(), Parameter::Integer(width));
    p.insert("height".into(), Parameter::Integer(height));
    p.insert("frame_id".into(), Parameter::String("cam".into()));
    p.insert("stamp_ns".into(), Parameter::Integer(1));
    p.insert("seq".into(), Parameter::Integer(0));
    p
}

fn bytes(n: usize) -> ArrayRef {
    Arc::new(UInt8Array::from(vec![0u8; n]))
}

/// The error's message names the topic and contains `needle` (the field).
fn assert_names(err: &DecodeError, needle: &str) {
    let text = err.to_string();
    assert!(text.starts_with("cam/topic:"), "{text}");
    assert!(text.contains(needle), "`{needle}` not in: {text}");
}

fn decode_image(array: &ArrayRef, params: &MetadataParameters) -> Result<Image, DecodeError> {
    Image::decode("cam/topic", array.as_ref(), params)
}

#[test]
fn image_wrong_length() {
    let err = decode_image(&bytes(11), &image_params("rgb8", 2, 2)).unwrap_err();
    assert!(
        matches!(
            err,
            DecodeError::WrongLength {
                expected: 12,
                found: 11,
                ..
            }
        ),
        "{err}"
    );
    assert_names(&err, "data");
}

#[test]
fn image_wrong_dtype() {
    let floats: ArrayRef = Arc::new(Float32Array::from(vec![0.0; 12]));
    let err = decode_image(&floats, &image_params("rgb8", 2, 2)).unwrap_err();
    assert!(matches!(err, DecodeError::WrongDataType { .. }), "{err}");
    assert_names(&err, "Float32");
}

#[test]
fn image_missing_and_ill_typed_metadata() {
    for key in ["encoding", "width", "height", "frame_id", "stamp_ns", "seq"] {
        let mut p = image_params("rgb8", 2, 2);
        p.remove(key);
        let err = decode_image(&bytes(12), &p).unwrap_err();
        assert!(
            matches!(err, DecodeError::MissingField { .. }),
            "{key}: {err}"
        );
        assert_names(&err, key);
    }
    let mut p = image_params("rgb8", 2, 2);
    p.insert("width".into(), Parameter::String("two".into()));
    let err = decode_image(&bytes(12), &p).unwrap_err();
    assert!(matches!(err, DecodeError::WrongType { .. }), "{err}");
    assert_names(&err, "width");
    let err = decode_image(&bytes(12), &image_params("yuv420", 2, 2)).unwrap_err();
    assert_names(&err, "encoding");
    let mut p = image_params("rgb8", 2, 2);
    p.insert("stamp_ns".into(), Parameter::Integer(-5));
    assert_names(&decode_image(&bytes(12), &p).unwrap_err(), "stamp_ns");
}

#[test]
fn image_zero_size() {
    for (w, h) in [(0, 4), (4, 0), (0, 0)] {
        let err = decode_image(&bytes(0), &image_params("rgb8", w, h)).unwrap_err();
        assert_names(&err, if w == 0 { "width" } else { "height" });
    }
}

#[test]
fn image_bad_jpeg() {
    let err = decode_image(&bytes(100), &image_params("jpeg", 4, 4)).unwrap_err();
    assert_names(&err, "JPEG");
    let good = Image::jpeg_from_rgb8(8, 8, &[100; 8 * 8 * 3], 80, "cam", 1, 0).unwrap();
    let encoded = good.encode().unwrap();
    let mut params = encoded.parameters.clone();
    params.insert("width".into(), Parameter::Integer(16));
    let err = decode_image(&encoded.array, &params).unwrap_err();
    assert_names(&err, "width");
    // A truncated JPEG whose header still reads is caught when the pixels are decoded.
    let cut = Image {
        data: good.data[..good.data.len() / 2].to_vec(),
        ..good
    };
    assert!(cut.to_rgb8().is_err());
}

#[test]
fn image_camera_keys_come_together_and_describe_a_camera() {
    let good = Image::from_rgb8(1, 1, vec![1, 2, 3], "robot/head", 1, 0);
    let encoded = good.encode().unwrap();
    let with = |pairs: &[(&str, Vec<f64>)]| {
        let mut params = encoded.parameters.clone();
        for (k, v) in pairs {
            params.insert((*k).into(), Parameter::ListFloat(v.clone()));
        }
        decode_image(&encoded.array, &params)
    };
    let focal = ("camera_focal_px", vec![500.0, 500.0]);
    let principal = ("camera_principal_px", vec![320.0, 240.0]);
    let gravity = ("camera_gravity", vec![0.0, 1.0, 0.0]);
    assert!(with(&[focal.clone(), principal.clone(), gravity.clone()]).is_ok());
    let err = with(&[focal.clone(), principal.clone()]).unwrap_err();
    assert_names(&err, "camera_gravity");
    let err = with(&[
        focal.clone(),
        principal.clone(),
        ("camera_gravity", vec![0.0; 3]),
    ])
    .unwrap_err();
    assert_names(&err, "zero");
    let err = with(&[("camera_focal_px", vec![500.0]), principal, gravity]).unwrap_err();
    assert_names(&err, "camera_focal_px");
}

fn gaze_params() -> MetadataParameters {
    let mut p = MetadataParameters::new();
    p.insert("stamp_ns".into(), Parameter::Integer(3));
    p
}

#[test]
fn gaze_nan_wrong_length_and_dtype() {
    let nan: ArrayRef = Arc::new(Float32Array::from(vec![f32::NAN, 2.0]));
    let err = Gaze::decode("cam/topic", nan.as_ref(), &gaze_params()).unwrap_err();
    assert!(matches!(err, DecodeError::NotFinite { .. }), "{err}");
    assert_names(&err, "`u`");
    let three: ArrayRef = Arc::new(Float32Array::from(vec![1.0, 2.0, 3.0]));
    let err = Gaze::decode("cam/topic", three.as_ref(), &gaze_params()).unwrap_err();
    assert!(
        matches!(
            err,
            DecodeError::WrongLength {
                expected: 2,
                found: 3,
                ..
            }
        ),
        "{err}"
    );
    let doubles: ArrayRef = Arc::new(Float64Array::from(vec![1.0, 2.0]));
    let err = Gaze::decode("cam/topic", doubles.as_ref(), &gaze_params()).unwrap_err();
    assert!(matches!(err, DecodeError::WrongDataType { .. }), "{err}");
    let ok: ArrayRef = Arc::new(Float32Array::from(vec![1.0, 2.0]));
    let mut p = gaze_params();
    p.insert("confidence".into(), Parameter::Float(f64::NAN));
    assert_names(
        &Gaze::decode("cam/topic", ok.as_ref(), &p).unwrap_err(),
        "confidence",
    );
    p.insert("confidence".into(), Parameter::Float(1.5));
    assert_names(
        &Gaze::decode("cam/topic", ok.as_ref(), &p).unwrap_err(),
        "confidence",
    );
    let err = Gaze::decode("cam/topic", ok.as_ref(), &MetadataParameters::new()).unwrap_err();
    assert_names(&err, "stamp_ns");
}

#[test]
fn trigger_bad_inputs() {
    let empty: ArrayRef = Arc::new(StringArray::from(vec!["  "]));
    let mut p = gaze_params();
    p.insert("slot".into(), Parameter::Integer(0));
    assert_names(
        &Trigger::decode("cam/topic", empty.as_ref(), &p).unwrap_err(),
        "keyword",
    );
    let ok: ArrayRef = Arc::new(StringArray::from(vec!["pick"]));
    p.insert("slot".into(), Parameter::Integer(200));
    assert_names(
        &Trigger::decode("cam/topic", ok.as_ref(), &p).unwrap_err(),
        "slot",
    );
    p.insert("slot".into(), Parameter::Float(1.0));
    let err = Trigger::decode("cam/topic", ok.as_ref(), &p).unwrap_err();
    assert!(matches!(err, DecodeError::WrongType { .. }), "{err}");
    let ints: ArrayRef = Arc::new(Int32Array::from(vec![1]));
    assert!(Trigger::decode("cam/topic", ints.as_ref(), &p).is_err());
}

fn one_target(mask: RleMask) -> Targets {
    Targets {
        targets: vec![Target {
            slot: 0,
            status: TargetStatus::Grounded,
            bbox: mask.bbox().unwrap_or(PixelBox {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            }),
            mask,
            point: None,
            point_in_mask: false,
            score: 0.5,
            margin: 0.1,
            stamp_ns: 1,
        }],
        stamp_ns: 1,
        frame_seq: None,
        trigger_stamp_ns: None,
    }
}

/// Replaces one column of an encoded targets struct.
fn with_column(encoded: &ArrayRef, name: &str, column: ArrayRef) -> ArrayRef {
    let rows = encoded
        .as_any()
        .downcast_ref::<StructArray>()
        .expect("targets encode as a struct");
    let (fields, mut columns, nulls) = rows.clone().into_parts();
    let i = fields
        .iter()
        .position(|f| f.name() == name)
        .expect("column exists");
    columns[i] = column;
    let fields: Vec<_> = fields
        .iter()
        .zip(&columns)
        .map(|(f, c)| {
            Arc::new(
                f.as_ref()
                    .clone()
                    .with_data_type(c.data_type().clone())
                    .with_nullable(true),
            )
        })
        .collect();
    Arc::new(StructArray::new(fields.into(), columns, nulls))
}

#[test]
fn rle_that_does_not_cover_the_image() {
    assert!(RleMask::from_counts(4, 4, vec![3, 4]).is_err());
    assert!(RleMask::from_counts(0, 4, vec![]).is_err());
    let encoded = one_target(RleMask::from_bitmap(2, 2, &[0, 1, 1, 0]).unwrap())
        .encode()
        .unwrap();
    let bad = with_column(
        &encoded.array,
        "width",
        Arc::new(arrow::array::UInt32Array::from(vec![3u32])),
    );
    let err = Targets::decode("cam/topic", bad.as_ref(), &encoded.parameters).unwrap_err();
    assert_names(&err, "targets[0].rle");
    assert!(err.to_string().contains("cover"), "{err}");
}

#[test]
fn targets_bad_columns_and_values() {
    let encoded = one_target(RleMask::from_bitmap(2, 2, &[0, 1, 1, 0]).unwrap())
        .encode()
        .unwrap();
    let bad = with_column(
        &encoded.array,
        "score",
        Arc::new(Float32Array::from(vec![f32::NAN])),
    );
    assert_names(
        &Targets::decode("cam/topic", bad.as_ref(), &encoded.parameters).unwrap_err(),
        "score",
    );
    let bad = with_column(
        &encoded.array,
        "status",
        Arc::new(StringArray::from(vec!["flying"])),
    );
    assert_names(
        &Targets::decode("cam/topic", bad.as_ref(), &encoded.parameters).unwrap_err(),
        "status",
    );
    let bad = with_column(
        &encoded.array,
        "bbox_x1",
        Arc::new(arrow::array::UInt32Array::from(vec![9u32])),
    );
    assert_names(
        &Targets::decode("cam/topic", bad.as_ref(), &encoded.parameters).unwrap_err(),
        "bbox",
    );
    let bad = with_column(
        &encoded.array,
        "slot",
        Arc::new(StringArray::from(vec!["0"])),
    );
    assert_names(
        &Targets::decode("cam/topic", bad.as_ref(), &encoded.parameters).unwrap_err(),
        "slot",
    );
    let plain: ArrayRef = Arc::new(UInt8Array::from(vec![1u8]));
    let err = Targets::decode("cam/topic", plain.as_ref(), &encoded.parameters).unwrap_err();
    assert!(matches!(err, DecodeError::WrongDataType { .. }), "{err}");
}

#[test]
fn action_chunk_bad_inputs() {
    let layout = JointLayout::new([("left_arm", 2)]);
    let chunk = ActionChunk {
        layout: layout.clone(),
        horizon: 2,
        values: vec![0.0; 4],
        lower: vec![-1.0; 2],
        upper: vec![1.0; 2],
        dt: 0.02,
        stamp_ns: 1,
    };
    let encoded = chunk.encode().unwrap();
    let short: ArrayRef = Arc::new(Float32Array::from(vec![0.0; 3]));
    let err = ActionChunk::decode("cam/topic", short.as_ref(), &encoded.parameters).unwrap_err();
    assert!(
        matches!(
            err,
            DecodeError::WrongLength {
                expected: 4,
                found: 3,
                ..
            }
        ),
        "{err}"
    );
    let nan: ArrayRef = Arc::new(Float32Array::from(vec![0.0, f32::NAN, 0.0, 0.0]));
    assert_names(
        &ActionChunk::decode("cam/topic", nan.as_ref(), &encoded.parameters).unwrap_err(),
        "values[1]",
    );
    for key in ["joint_groups", "group_dims", "joint_lower", "dt", "horizon"] {
        let mut p = encoded.parameters.clone();
        p.remove(key);
        assert_names(
            &ActionChunk::decode("cam/topic", encoded.array.as_ref(), &p).unwrap_err(),
            key,
        );
    }
    let mut p = encoded.parameters.clone();
    p.insert("group_dims".into(), Parameter::ListInt(vec![3]));
    assert!(ActionChunk::decode("cam/topic", encoded.array.as_ref(), &p).is_err());
    assert!(
        ActionChunk {
            values: vec![f32::INFINITY; 4],
            ..chunk.clone()
        }
        .encode()
        .is_err()
    );
    assert!(ActionChunk { dt: 0.0, ..chunk }.encode().is_err());
    let state = RobotState {
        layout,
        positions: vec![0.0; 2],
        velocities: vec![0.0; 2],
        stamp_ns: 0,
    };
    let enc = state.encode().unwrap();
    let odd: ArrayRef = Arc::new(Float32Array::from(vec![0.0; 3]));
    assert_names(
        &RobotState::decode("cam/topic", odd.as_ref(), &enc.parameters).unwrap_err(),
        "velocities",
    );
    assert!(odd.len() == 3);
}
