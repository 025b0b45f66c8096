//! The orientation the ego view is sent in, applied to frames and gaze pixels alike.
//!
//! Aria's RGB sensor is mounted rotated: its raw images show the world turned 90°
//! counter-clockwise. The upright view turns them 90° clockwise (projectaria_tools'
//! `np.rot90(image, k=3)` with `rotate_camera_calib_cw90deg`), which maps the sensor pixel
//! `(u, v)` of a `W×H` sensor to `(H − 1 − v, u)` in an `H×W` image.

use gaze2act_messages::{Image, PixelPoint};

use crate::{AriaError, SensorPixel};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Orientation {
    /// As the sensor reads out (what projectaria_tools' goldens use).
    Sensor,
    /// Turned 90° clockwise: people and tables the right way up, as the grounding stage expects.
    #[default]
    Upright,
}

impl Orientation {
    pub fn parse(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "sensor" | "raw" => Ok(Self::Sensor),
            "upright" => Ok(Self::Upright),
            other => Err(format!(
                "orientation {other:?} must be `upright` or `sensor`"
            )),
        }
    }
}

/// The ego view of one sensor size in one orientation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct View {
    pub orientation: Orientation,
    pub sensor_width: u32,
    pub sensor_height: u32,
}

impl View {
    /// Width and height of the images this view sends.
    pub fn size(&self) -> (u32, u32) {
        match self.orientation {
            Orientation::Sensor => (self.sensor_width, self.sensor_height),
            Orientation::Upright => (self.sensor_height, self.sensor_width),
        }
    }

    /// A sensor pixel in this view's image.
    pub fn pixel(&self, px: SensorPixel) -> PixelPoint {
        let [u, v] = self.pixel_f64(px);
        PixelPoint::new(u as f32, v as f32)
    }

    /// [`Self::pixel`] at full precision, for tools that print it.
    pub fn pixel_f64(&self, px: SensorPixel) -> [f64; 2] {
        match self.orientation {
            Orientation::Sensor => [px.u, px.v],
            Orientation::Upright => [f64::from(self.sensor_height) - 1.0 - px.v, px.u],
        }
    }

    /// A sensor-orientation frame turned into this view. Raw encodings only (`rgb8`, `bgr8`,
    /// `mono8`): a JPEG would have to be decoded first, which the capture node never sends.
    pub fn frame(&self, frame: Image) -> Result<Image, AriaError> {
        if (frame.width, frame.height) != (self.sensor_width, self.sensor_height) {
            return Err(AriaError::Frame(format!(
                "frame seq {} is {}×{}, the calibration's sensor is {}×{} (was the calibration \
                 written for another device or stream?)",
                frame.seq, frame.width, frame.height, self.sensor_width, self.sensor_height
            )));
        }
        let channels = frame.encoding.channels().ok_or_else(|| {
            AriaError::Frame(format!(
                "frame seq {} is {}: send raw rgb8/bgr8/mono8 frames to be turned upright",
                frame.seq,
                frame.encoding.as_str()
            ))
        })?;
        let (w, h) = (frame.width as usize, frame.height as usize);
        if frame.data.len() != w * h * channels {
            return Err(AriaError::Frame(format!(
                "frame seq {} has {} bytes, {w}×{h}×{channels} expected",
                frame.seq,
                frame.data.len()
            )));
        }
        match self.orientation {
            Orientation::Sensor => Ok(frame),
            Orientation::Upright => Ok(Image {
                data: rotate_cw90(&frame.data, w, h, channels),
                width: frame.height,
                height: frame.width,
                // Turning the image turns its camera too; Aria frames carry none (the RGB
                // camera is a fisheye, not the contract's pinhole).
                camera: None,
                ..frame
            }),
        }
    }
}

/// Turns a row-major `w×h` image of `channels` bytes per pixel 90° clockwise: sensor pixel
/// `(x, y)` goes to `(h − 1 − y, x)` of the `h×w` result.
fn rotate_cw90(src: &[u8], w: usize, h: usize, channels: usize) -> Vec<u8> {
    let mut out = vec![0u8; src.len()];
    let out_w = h;
    for y in 0..h {
        let row = &src[y * w * channels..(y + 1) * w * channels];
        let out_x = h - 1 - y;
        for (x, pixel) in row.chunks_exact(channels).enumerate() {
            let at = (x * out_w + out_x) * channels;
            out[at..at + channels].copy_from_slice(pixel);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaze2act_messages::ImageEncoding;

    fn marked(w: u32, h: u32, at: (u32, u32)) -> Image {
        let mut data = vec![0u8; (w * h * 3) as usize];
        let i = ((at.1 * w + at.0) * 3) as usize;
        data[i..i + 3].copy_from_slice(&[200, 100, 50]);
        Image::from_rgb8(w, h, data, "aria/camera-rgb", 5, 9)
    }

    fn pixel_at(img: &Image, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * img.width + x) * 3) as usize;
        [img.data[i], img.data[i + 1], img.data[i + 2]]
    }

    #[test]
    fn frame_and_gaze_turn_together() {
        // A non-square sensor (Gen2's is 2016×1512) so that width/height swaps show.
        let (w, h) = (5, 3);
        for (x, y) in [(0, 0), (4, 0), (0, 2), (3, 1)] {
            let view = View {
                orientation: Orientation::Upright,
                sensor_width: w,
                sensor_height: h,
            };
            let turned = view.frame(marked(w, h, (x, y))).expect("turns");
            assert_eq!((turned.width, turned.height), view.size());
            let p = view.pixel(SensorPixel {
                u: f64::from(x),
                v: f64::from(y),
            });
            assert_eq!(
                pixel_at(&turned, p.u as u32, p.v as u32),
                [200, 100, 50],
                "sensor ({x}, {y}) → view {p:?}"
            );
            assert_eq!((turned.seq, turned.stamp_ns), (9, 5));
        }
    }

    #[test]
    fn sensor_view_changes_nothing() {
        let view = View {
            orientation: Orientation::Sensor,
            sensor_width: 4,
            sensor_height: 2,
        };
        let frame = marked(4, 2, (1, 1));
        assert_eq!(view.frame(frame.clone()).expect("same"), frame);
        assert_eq!(
            view.pixel(SensorPixel { u: 1.5, v: 0.25 }),
            PixelPoint::new(1.5, 0.25)
        );
    }

    #[test]
    fn frames_of_another_size_or_encoding_are_refused() {
        let view = View {
            orientation: Orientation::Upright,
            sensor_width: 4,
            sensor_height: 2,
        };
        let err = view.frame(marked(2, 4, (0, 0))).expect_err("size");
        assert!(err.to_string().contains("2×4"), "{err}");
        let mut jpeg = marked(4, 2, (0, 0));
        jpeg.encoding = ImageEncoding::Jpeg;
        assert!(view.frame(jpeg).is_err());
        let mut short = marked(4, 2, (0, 0));
        short.data.pop();
        assert!(view.frame(short).is_err());
    }

    #[test]
    fn orientation_names() {
        assert_eq!(Orientation::parse("Upright"), Ok(Orientation::Upright));
        assert_eq!(Orientation::parse("raw"), Ok(Orientation::Sensor));
        assert!(Orientation::parse("sideways").is_err());
    }
}
