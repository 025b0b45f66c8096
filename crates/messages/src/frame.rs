//! Camera frames: raw `rgb8`/`bgr8`/`mono8` pixels or a JPEG, with the dora node-hub metadata keys.

use std::io::Cursor;
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, UInt8Array};
use arrow::datatypes::DataType;

use crate::geometry::CameraGeometry;
use crate::params::{Fields, ParamsBuilder};
use crate::{DecodeError, EncodeError, Encoded, Message, MetadataParameters};

/// How an [`Image`]'s bytes are laid out (metadata key `encoding`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ImageEncoding {
    Rgb8,
    Bgr8,
    Mono8,
    Jpeg,
}

impl ImageEncoding {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Rgb8 => "rgb8",
            Self::Bgr8 => "bgr8",
            Self::Mono8 => "mono8",
            Self::Jpeg => "jpeg",
        }
    }

    /// Parses the metadata spelling; dora hub nodes write these in lower case.
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "rgb8" => Some(Self::Rgb8),
            "bgr8" => Some(Self::Bgr8),
            "mono8" => Some(Self::Mono8),
            "jpeg" | "jpg" => Some(Self::Jpeg),
            _ => None,
        }
    }

    /// Bytes per pixel of a raw encoding; `None` for compressed ones.
    pub fn channels(self) -> Option<usize> {
        match self {
            Self::Rgb8 | Self::Bgr8 => Some(3),
            Self::Mono8 => Some(1),
            Self::Jpeg => None,
        }
    }
}

/// One camera frame. `data` is row-major HWC for raw encodings, the JPEG file bytes otherwise.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub encoding: ImageEncoding,
    pub data: Vec<u8>,
    /// The camera the frame comes from, e.g. `aria/rgb` or `robot/head`.
    pub frame_id: String,
    /// Capture time in nanoseconds (the source's clock; UNIX epoch for live devices).
    pub stamp_ns: u64,
    /// Frame counter of the source, increasing by one per frame.
    pub seq: u64,
    /// The camera's pinhole model and gravity in its frame, where the source knows them
    /// (metadata keys `camera_focal_px`, `camera_principal_px`, `camera_gravity`: all or none).
    pub camera: Option<CameraGeometry>,
}

/// Largest side accepted; larger values are corrupt metadata, not cameras.
const MAX_SIDE: i64 = 16_384;

impl Image {
    /// A raw RGB frame; `data.len()` must be `width * height * 3`.
    pub fn from_rgb8(
        width: u32,
        height: u32,
        data: Vec<u8>,
        frame_id: impl Into<String>,
        stamp_ns: u64,
        seq: u64,
    ) -> Self {
        Self {
            width,
            height,
            encoding: ImageEncoding::Rgb8,
            data,
            frame_id: frame_id.into(),
            stamp_ns,
            seq,
            camera: None,
        }
    }

    /// Compresses a raw RGB frame to JPEG at `quality` (1–100).
    pub fn jpeg_from_rgb8(
        width: u32,
        height: u32,
        rgb: &[u8],
        quality: u8,
        frame_id: impl Into<String>,
        stamp_ns: u64,
        seq: u64,
    ) -> Result<Self, EncodeError> {
        let invalid = |reason: String| EncodeError::Invalid {
            kind: "image",
            field: "data".into(),
            reason,
        };
        let expected = width as usize * height as usize * 3;
        if rgb.len() != expected || expected == 0 {
            return Err(invalid(format!(
                "{} bytes for a {width}×{height} rgb8 frame (expected {expected}, non-zero)",
                rgb.len()
            )));
        }
        let mut data = Vec::new();
        let encoder =
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut data, quality.clamp(1, 100));
        image::ImageEncoder::write_image(
            encoder,
            rgb,
            width,
            height,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| invalid(format!("JPEG encoding failed: {e}")))?;
        Ok(Self {
            width,
            height,
            encoding: ImageEncoding::Jpeg,
            data,
            frame_id: frame_id.into(),
            stamp_ns,
            seq,
            camera: None,
        })
    }

    /// The frame as raw RGB (`width * height * 3` bytes), decoding or converting as needed.
    pub fn to_rgb8(&self) -> Result<image::RgbImage, DecodeError> {
        let invalid = |reason: String| DecodeError::Invalid {
            topic: self.frame_id.clone(),
            field: "data".into(),
            reason,
        };
        let (w, h) = (self.width, self.height);
        let rgb = match self.encoding {
            ImageEncoding::Rgb8 => image::RgbImage::from_raw(w, h, self.data.clone()),
            ImageEncoding::Bgr8 => image::RgbImage::from_raw(
                w,
                h,
                self.data
                    .chunks_exact(3)
                    .flat_map(|p| [p[2], p[1], p[0]])
                    .collect(),
            ),
            ImageEncoding::Mono8 => image::GrayImage::from_raw(w, h, self.data.clone())
                .map(|g| image::DynamicImage::ImageLuma8(g).to_rgb8()),
            ImageEncoding::Jpeg => {
                let decoded =
                    image::load_from_memory_with_format(&self.data, image::ImageFormat::Jpeg)
                        .map_err(|e| invalid(format!("JPEG does not decode: {e}")))?
                        .to_rgb8();
                if decoded.dimensions() != (w, h) {
                    return Err(invalid(format!(
                        "JPEG is {}×{} but metadata says {w}×{h}",
                        decoded.width(),
                        decoded.height()
                    )));
                }
                Some(decoded)
            }
        };
        rgb.ok_or_else(|| {
            invalid(format!(
                "{} bytes do not fill {w}×{h} {}",
                self.data.len(),
                self.encoding.as_str()
            ))
        })
    }
}

/// Reads the width and height from a JPEG header without decoding the pixels.
fn jpeg_dimensions(data: &[u8]) -> Option<(u32, u32)> {
    image::ImageReader::with_format(Cursor::new(data), image::ImageFormat::Jpeg)
        .into_dimensions()
        .ok()
}

impl Message for Image {
    fn encode(&self) -> Result<Encoded, EncodeError> {
        let parameters = ParamsBuilder::default()
            .str("encoding", self.encoding.as_str())
            .int("width", self.width)
            .int("height", self.height)
            .str("frame_id", &self.frame_id)
            .u64("stamp_ns", self.stamp_ns)
            .u64("seq", self.seq);
        let parameters = match &self.camera {
            Some(c) => parameters
                .list_float("camera_focal_px", c.focal_px.map(f64::from).to_vec())
                .list_float(
                    "camera_principal_px",
                    c.principal_px.map(f64::from).to_vec(),
                )
                .list_float("camera_gravity", c.gravity.map(f64::from).to_vec()),
            None => parameters,
        }
        .build();
        let array: ArrayRef = Arc::new(UInt8Array::from(self.data.clone()));
        Ok(Encoded { array, parameters })
    }

    fn decode(
        topic: &str,
        array: &dyn Array,
        parameters: &MetadataParameters,
    ) -> Result<Self, DecodeError> {
        let f = Fields::new(topic, parameters);
        let bytes = f.payload::<UInt8Array>(array, &DataType::UInt8, "UInt8 (image bytes)")?;
        if bytes.null_count() > 0 {
            return Err(f.invalid(
                "data",
                format!("{} null bytes in the payload", bytes.null_count()),
            ));
        }
        let encoding_str = f.str("encoding")?;
        let encoding = ImageEncoding::parse(encoding_str).ok_or_else(|| {
            f.invalid(
                "encoding",
                format!("`{encoding_str}` is not one of rgb8, bgr8, mono8, jpeg"),
            )
        })?;
        let width = f.int_in("width", 1, MAX_SIDE)? as u32;
        let height = f.int_in("height", 1, MAX_SIDE)? as u32;
        let data = bytes.values().to_vec();
        match encoding.channels() {
            Some(c) => {
                let expected = width as usize * height as usize * c;
                if data.len() != expected {
                    return Err(f.wrong_length("data", expected, data.len()));
                }
            }
            None => match jpeg_dimensions(&data) {
                Some(dims) if dims == (width, height) => {}
                Some((w, h)) => {
                    return Err(f.invalid(
                        "width/height",
                        format!("JPEG header says {w}×{h}, metadata {width}×{height}"),
                    ));
                }
                None => {
                    return Err(f.invalid(
                        "data",
                        format!("{} bytes are not a readable JPEG", data.len()),
                    ));
                }
            },
        }
        Ok(Self {
            width,
            height,
            encoding,
            data,
            frame_id: f.str("frame_id")?.to_owned(),
            stamp_ns: f.u64("stamp_ns")?,
            seq: f.u64("seq")?,
            camera: decode_camera(&f)?,
        })
    }
}

/// The optional camera keys: all three or none, each of its length, describing a camera.
fn decode_camera(f: &Fields) -> Result<Option<CameraGeometry>, DecodeError> {
    const KEYS: [&str; 3] = ["camera_focal_px", "camera_principal_px", "camera_gravity"];
    let present: Vec<&str> = KEYS.into_iter().filter(|k| f.get(k).is_some()).collect();
    if present.is_empty() {
        return Ok(None);
    }
    if let Some(missing) = KEYS.iter().find(|k| !present.contains(k)) {
        return Err(f.invalid(
            missing,
            format!(
                "missing while {} is set: the camera keys come together",
                present.join(", ")
            ),
        ));
    }
    let list = |key: &str, n: usize| -> Result<Vec<f32>, DecodeError> {
        let v = f.list_float(key)?;
        if v.len() != n {
            return Err(f.wrong_length(key, n, v.len()));
        }
        Ok(v.into_iter().map(|x| x as f32).collect())
    };
    let (focal, principal, gravity) = (list(KEYS[0], 2)?, list(KEYS[1], 2)?, list(KEYS[2], 3)?);
    let camera = CameraGeometry {
        focal_px: [focal[0], focal[1]],
        principal_px: [principal[0], principal[1]],
        gravity: [gravity[0], gravity[1], gravity[2]],
    };
    match camera.problem() {
        Some(problem) => Err(f.invalid("camera_focal_px/camera_gravity", problem)),
        None => Ok(Some(camera)),
    }
}
