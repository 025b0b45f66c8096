//! Turning a [`SimFrame`] into the node's messages and sending them.

use anyhow::Context as _;
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Parameter};
use gaze2act_messages::clock::SIM_TIME_KEY;
use gaze2act_messages::{
    CameraGeometry, Encoded, Gaze, Image, ImageEncoding, Message, PixelPoint, Trigger,
};
use gaze2act_sim::{FrameEncoding, LabelImage, LabelTable, OutputConfig, RgbImage, SimFrame};

/// Ego camera frames.
pub const EGO_IMAGE: &str = "ego_image";
/// Robot camera frames.
pub const ROBOT_IMAGE: &str = "robot_image";
/// Gaze samples in ego pixels.
pub const GAZE: &str = "gaze";
/// Keyword events.
pub const TRIGGER: &str = "trigger";
/// Ground-truth label image of the ego view.
pub const GT_EGO_MASKS: &str = "gt_ego_masks";
/// Ground-truth label image of the robot view.
pub const GT_ROBOT_MASKS: &str = "gt_robot_masks";

/// `frame_id` of the ego frames and masks.
pub const EGO_FRAME_ID: &str = "ego_camera";
/// `frame_id` of the robot frames and masks.
pub const ROBOT_FRAME_ID: &str = "robot_camera";

/// Metadata key of the label names of a mask image (index = pixel value).
pub const LABELS_KEY: &str = "labels";
/// Metadata key of the scripted gaze target on `gt_ego_masks`.
pub const GAZE_TARGET_KEY: &str = "gaze_target";

/// Encodes and sends one step's outputs.
#[derive(Debug)]
pub struct Outputs {
    encoding: FrameEncoding,
    jpeg_quality: u8,
}

impl Outputs {
    pub fn new(output: &OutputConfig) -> Self {
        Self {
            encoding: output.encoding,
            jpeg_quality: output.jpeg_quality,
        }
    }

    /// Sends every message of `frame`, stamped `stamp_ns` on the session clock.
    pub fn send(
        &mut self,
        node: &mut DoraNode,
        frame: &SimFrame,
        labels: &LabelTable,
        stamp_ns: u64,
    ) -> anyhow::Result<()> {
        let messages = frame_messages(frame, labels, self.encoding, self.jpeg_quality, stamp_ns)?;
        for (id, message) in messages {
            let output = DataId::from(id.to_owned());
            gaze2act_node_env::send(node, &output, message.parameters, message.array)?;
        }
        Ok(())
    }
}

/// The messages of one step, in sending order: frames, gaze, triggers, ground truth.
///
/// Every message of the step carries `stamp_ns` (the session clock, the host's UNIX time when
/// the step was rendered: one clock per session, docs/ARCHITECTURE.md) and the simulated time
/// in `sim_time_ns` (for a trigger, the simulated moment it was heard).
pub fn frame_messages(
    frame: &SimFrame,
    labels: &LabelTable,
    encoding: FrameEncoding,
    jpeg_quality: u8,
    stamp_ns: u64,
) -> anyhow::Result<Vec<(&'static str, Encoded)>> {
    let mut messages = Vec::with_capacity(6);
    let stamp = stamp_ns;
    messages.push((
        EGO_IMAGE,
        encode_frame(
            &frame.ego_rgb,
            frame.ego_geometry,
            EGO_FRAME_ID,
            stamp,
            frame.seq,
            encoding,
            jpeg_quality,
        )?,
    ));
    messages.push((
        ROBOT_IMAGE,
        encode_frame(
            &frame.robot_rgb,
            frame.robot_geometry,
            ROBOT_FRAME_ID,
            stamp,
            frame.seq,
            encoding,
            jpeg_quality,
        )?,
    ));
    if let Some(sample) = frame.gaze {
        let gaze = Gaze {
            point: PixelPoint::new(sample.point.u, sample.point.v),
            stamp_ns: stamp,
            confidence: Some(sample.confidence),
            ego_seq: Some(frame.seq),
            frame_id: Some(EGO_FRAME_ID.into()),
        };
        messages.push((GAZE, gaze.encode().context("gaze")?));
    }
    for event in &frame.triggers {
        let trigger = Trigger {
            keyword: event.keyword.clone(),
            slot: event.slot,
            stamp_ns: stamp,
        };
        let mut message = trigger.encode().context("trigger")?;
        message
            .parameters
            .insert(SIM_TIME_KEY.to_owned(), sim_time(event.t_ns));
        messages.push((TRIGGER, message));
    }
    if let Some(mask) = &frame.ego_labels {
        let mut message = encode_labels(mask, labels, EGO_FRAME_ID, stamp, frame.seq)?;
        if let Some(target) = &frame.gaze_target {
            message.parameters.insert(
                GAZE_TARGET_KEY.to_owned(),
                Parameter::String(target.clone()),
            );
        }
        messages.push((GT_EGO_MASKS, message));
    }
    if let Some(mask) = &frame.robot_labels {
        messages.push((
            GT_ROBOT_MASKS,
            encode_labels(mask, labels, ROBOT_FRAME_ID, stamp, frame.seq)?,
        ));
    }
    for (id, message) in &mut messages {
        if *id != TRIGGER {
            message
                .parameters
                .insert(SIM_TIME_KEY.to_owned(), sim_time(frame.t_ns));
        }
    }
    Ok(messages)
}

fn sim_time(t_ns: u64) -> Parameter {
    Parameter::Integer(i64::try_from(t_ns).unwrap_or(i64::MAX))
}

fn encode_frame(
    rgb: &RgbImage,
    camera: CameraGeometry,
    frame_id: &str,
    stamp_ns: u64,
    seq: u64,
    encoding: FrameEncoding,
    jpeg_quality: u8,
) -> anyhow::Result<Encoded> {
    let mut image = match encoding {
        FrameEncoding::Jpeg => Image::jpeg_from_rgb8(
            rgb.width,
            rgb.height,
            &rgb.data,
            jpeg_quality,
            frame_id,
            stamp_ns,
            seq,
        )
        .with_context(|| format!("JPEG-encoding {frame_id}"))?,
        FrameEncoding::Rgb8 => Image::from_rgb8(
            rgb.width,
            rgb.height,
            rgb.data.clone(),
            frame_id,
            stamp_ns,
            seq,
        ),
    };
    image.camera = Some(camera);
    image
        .encode()
        .with_context(|| format!("encoding {frame_id}"))
}

/// A mono8 [`Image`] of label ids plus the `labels` metadata naming them.
pub fn encode_labels(
    mask: &LabelImage,
    labels: &LabelTable,
    frame_id: &str,
    stamp_ns: u64,
    seq: u64,
) -> anyhow::Result<Encoded> {
    let image = Image {
        width: mask.width,
        height: mask.height,
        encoding: ImageEncoding::Mono8,
        data: mask.data.clone(),
        frame_id: frame_id.to_owned(),
        stamp_ns,
        seq,
        camera: None,
    };
    let mut message = image
        .encode()
        .with_context(|| format!("encoding the {frame_id} label image"))?;
    message.parameters.insert(
        LABELS_KEY.to_owned(),
        Parameter::ListString(labels.names().to_vec()),
    );
    Ok(message)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn label_images_carry_their_label_names() {
        let mask = LabelImage {
            width: 2,
            height: 1,
            data: vec![0, 1],
        };
        let table = test_table();
        let message = encode_labels(&mask, &table, EGO_FRAME_ID, 5, 9).expect("encodes");
        let image = Image::decode(GT_EGO_MASKS, message.array.as_ref(), &message.parameters)
            .expect("decodes");
        assert_eq!(
            (image.encoding, image.data.as_slice(), image.seq),
            (ImageEncoding::Mono8, &[0u8, 1][..], 9)
        );
        match message.parameters.get(LABELS_KEY) {
            Some(Parameter::ListString(names)) => assert_eq!(names, table.names()),
            other => panic!("labels metadata: {other:?}"),
        }
    }

    fn test_table() -> LabelTable {
        LabelTable::from_names(["table"]).expect("table")
    }
}
