//! Foxglove mirrors of image topics: `foxglove.RawImage` (rgb8/bgr8/mono8) and
//! `foxglove.CompressedImage` (jpeg), protobuf-encoded, so Foxglove shows the frames.

use arrow::array::Array;
use dora_message::metadata::{MetadataParameters, Parameter};
use foxglove::Encode;
use foxglove::schemas::{CompressedImage, RawImage, Timestamp};
use gaze2act_messages::{DecodeError, Image, ImageEncoding, Message};

/// The encodings that make a topic an image topic.
const IMAGE_ENCODINGS: [&str; 4] = ["rgb8", "bgr8", "mono8", "jpeg"];

/// Whether a message's parameters mark it as an image: an `encoding` string parameter whose
/// value is one of `rgb8`, `bgr8`, `mono8`, `jpeg`. (Width, height and the payload are then
/// checked by [`Image::decode`]; a failure there skips the Foxglove copy with a warning.)
pub fn is_image(parameters: &MetadataParameters) -> bool {
    matches!(parameters.get("encoding"), Some(Parameter::String(e)) if IMAGE_ENCODINGS.contains(&e.to_ascii_lowercase().as_str()))
}

/// Which Foxglove schema a mirror uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum FoxgloveKind {
    Raw,
    Compressed,
}

impl FoxgloveKind {
    pub(crate) fn schema(self) -> Option<foxglove::Schema> {
        match self {
            Self::Raw => RawImage::get_schema(),
            Self::Compressed => CompressedImage::get_schema(),
        }
    }
}

/// A Foxglove-encoded copy of one image message.
pub(crate) struct FoxgloveImage {
    pub kind: FoxgloveKind,
    pub bytes: Vec<u8>,
}

/// Decodes `array` + `parameters` as an [`Image`] and encodes its Foxglove copy.
/// `fallback_stamp_ns` is used when the image carries no capture time (`stamp_ns == 0`).
pub(crate) fn to_foxglove(
    topic: &str,
    array: &dyn Array,
    parameters: &MetadataParameters,
    fallback_stamp_ns: u64,
) -> Result<FoxgloveImage, DecodeError> {
    let image = Image::decode(topic, array, parameters)?;
    let stamp = if image.stamp_ns == 0 {
        fallback_stamp_ns
    } else {
        image.stamp_ns
    };
    let timestamp = Some(timestamp(stamp));
    let mut bytes = Vec::with_capacity(image.data.len() + 128);
    let encoded = match image.encoding {
        ImageEncoding::Jpeg => {
            let msg = CompressedImage {
                timestamp,
                frame_id: image.frame_id,
                data: image.data.into(),
                format: "jpeg".to_owned(),
            };
            msg.encode(&mut bytes).map(|()| FoxgloveKind::Compressed)
        }
        raw => {
            let channels = raw.channels().unwrap_or(1) as u32;
            let msg = RawImage {
                timestamp,
                frame_id: image.frame_id,
                width: image.width,
                height: image.height,
                encoding: raw.as_str().to_owned(),
                step: image.width * channels,
                data: image.data.into(),
            };
            msg.encode(&mut bytes).map(|()| FoxgloveKind::Raw)
        }
    };
    // Encoding into a growable Vec cannot run out of space.
    let kind = encoded.map_err(|e| DecodeError::Invalid {
        topic: topic.to_owned(),
        field: "data".to_owned(),
        reason: format!("protobuf encoding failed: {e}"),
    })?;
    Ok(FoxgloveImage { kind, bytes })
}

fn timestamp(ns: u64) -> Timestamp {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::Decode;

    #[test]
    fn rgb_frame_becomes_a_raw_image() -> Result<(), Box<dyn std::error::Error>> {
        let image = Image::from_rgb8(2, 1, vec![1, 2, 3, 4, 5, 6], "cam", 5_000_000_001, 3);
        let enc = image.encode()?;
        let fox = to_foxglove("robot_image", enc.array.as_ref(), &enc.parameters, 0)?;
        assert_eq!(fox.kind, FoxgloveKind::Raw);
        let raw = RawImage::decode(fox.bytes.as_slice())?;
        assert_eq!((raw.width, raw.height, raw.step), (2, 1, 6));
        assert_eq!(raw.encoding, "rgb8");
        assert_eq!(raw.frame_id, "cam");
        assert_eq!(raw.data.as_ref(), &[1, 2, 3, 4, 5, 6]);
        assert_eq!(raw.timestamp.map(|t| t.total_nanos()), Some(5_000_000_001));
        Ok(())
    }

    #[test]
    fn bad_metadata_names_the_field() -> Result<(), Box<dyn std::error::Error>> {
        let image = Image::from_rgb8(2, 1, vec![1, 2, 3, 4, 5, 6], "cam", 1, 3);
        let mut enc = image.encode()?;
        enc.parameters.insert("width".into(), Parameter::Integer(3));
        assert!(is_image(&enc.parameters));
        let err = to_foxglove("robot_image", enc.array.as_ref(), &enc.parameters, 0)
            .err()
            .ok_or("expected an error")?;
        let text = err.to_string();
        assert!(
            text.contains("robot_image") && text.contains("data"),
            "{text}"
        );
        Ok(())
    }
}
