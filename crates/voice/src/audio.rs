//! Audio files for the spotter: 16 kHz mono signed 16-bit samples.
//!
//! - `.wav` (hound): must be 16 kHz. Several channels are averaged to mono, and 8/24/32-bit
//!   integer or 32-bit float samples are converted to 16-bit. Other sample rates are refused
//!   rather than resampled: keyword thresholds are tuned on what the decoder hears, and a file
//!   resampled here would score differently from the same file converted with sox.
//! - `.raw` / `.pcm`: headerless 16 kHz mono s16le, as PocketSphinx's own test clips.

use std::path::Path;

use crate::VoiceError;

/// The sample rate the en-us acoustic model was trained on.
pub const SAMPLE_RATE: u32 = 16_000;

/// Reads `path` by its extension (`.wav`, `.raw` or `.pcm`).
pub fn read_audio(path: &Path) -> Result<Vec<i16>, VoiceError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("wav") => read_wav(path),
        Some("raw") | Some("pcm") => read_raw(path),
        _ => Err(audio_error(
            path,
            "unknown audio type: expected a .wav file or a headerless .raw/.pcm (16 kHz mono s16le)",
        )),
    }
}

/// Reads a headerless 16 kHz mono s16le file.
pub fn read_raw(path: &Path) -> Result<Vec<i16>, VoiceError> {
    let bytes = std::fs::read(path).map_err(|e| audio_error(path, e))?;
    decode_s16le(&bytes).ok_or(VoiceError::OddLength {
        path: path.to_owned(),
        bytes: bytes.len() as u64,
    })
}

/// Little-endian 16-bit samples; `None` for an odd number of bytes.
pub fn decode_s16le(bytes: &[u8]) -> Option<Vec<i16>> {
    if !bytes.len().is_multiple_of(2) {
        return None;
    }
    Some(
        bytes
            .chunks_exact(2)
            .map(|b| i16::from_le_bytes([b[0], b[1]]))
            .collect(),
    )
}

/// Reads a 16 kHz WAV file as mono 16-bit samples (see the module docs for what is converted).
pub fn read_wav(path: &Path) -> Result<Vec<i16>, VoiceError> {
    let reader = hound::WavReader::open(path).map_err(|e| audio_error(path, e))?;
    let spec = reader.spec();
    if spec.sample_rate != SAMPLE_RATE {
        return Err(VoiceError::WrongSampleRate {
            path: path.to_owned(),
            rate: spec.sample_rate,
        });
    }
    let channels = usize::from(spec.channels);
    if channels == 0 {
        return Err(audio_error(path, "the header declares 0 channels"));
    }
    // Every sample as a float in [-1, 1], interleaved.
    let interleaved: Vec<f32> = match (spec.sample_format, spec.bits_per_sample) {
        (hound::SampleFormat::Float, 32) => reader
            .into_samples::<f32>()
            .collect::<Result<_, _>>()
            .map_err(|e| audio_error(path, e))?,
        (hound::SampleFormat::Int, bits @ 1..=32) => {
            let scale = 1.0 / (1u64 << (bits - 1)) as f32;
            reader
                .into_samples::<i32>()
                .map(|s| s.map(|s| s as f32 * scale))
                .collect::<Result<_, _>>()
                .map_err(|e| audio_error(path, e))?
        }
        (format, bits) => {
            return Err(audio_error(
                path,
                format!("unsupported sample format: {bits}-bit {format:?}"),
            ));
        }
    };
    Ok(interleaved
        .chunks_exact(channels)
        .map(|frame| to_i16(frame.iter().sum::<f32>() / channels as f32))
        .collect())
}

/// A float sample in [-1, 1] as 16-bit (clipped).
pub fn to_i16(sample: f32) -> i16 {
    (sample * 32768.0).round().clamp(-32768.0, 32767.0) as i16
}

fn audio_error(path: &Path, reason: impl ToString) -> VoiceError {
    VoiceError::Audio {
        path: path.to_owned(),
        reason: reason.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_wav(path: &Path, rate: u32, channels: u16, frames: &[Vec<i16>]) {
        let spec = hound::WavSpec {
            channels,
            sample_rate: rate,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        };
        let mut w = hound::WavWriter::create(path, spec).expect("create wav");
        for frame in frames {
            for &s in frame {
                w.write_sample(s).expect("write sample");
            }
        }
        w.finalize().expect("finalize wav");
    }

    #[test]
    fn raw_is_little_endian_and_odd_lengths_are_refused() {
        assert_eq!(
            decode_s16le(&[0x01, 0x00, 0xff, 0xff, 0x00, 0x80]),
            Some(vec![1, -1, i16::MIN])
        );
        assert_eq!(decode_s16le(&[1, 2, 3]), None);
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cut.raw");
        std::fs::write(&path, [0u8; 7]).expect("write");
        let err = read_raw(&path).expect_err("odd length").to_string();
        assert!(err.contains("7 bytes") && err.contains("cut.raw"), "{err}");
    }

    #[test]
    fn wav_stereo_is_averaged_and_16_bit_is_exact() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("stereo.wav");
        write_wav(
            &path,
            16_000,
            2,
            &[vec![1000, 3000], vec![-200, -400], vec![i16::MAX, i16::MAX]],
        );
        assert_eq!(read_wav(&path).expect("read"), vec![2000, -300, i16::MAX]);
        let mono = dir.path().join("mono.wav");
        let samples = vec![vec![0], vec![1], vec![-1], vec![i16::MIN], vec![12345]];
        write_wav(&mono, 16_000, 1, &samples);
        assert_eq!(
            read_audio(&mono).expect("read"),
            vec![0, 1, -1, i16::MIN, 12345]
        );
    }

    #[test]
    fn wav_float_and_24_bit_are_converted() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("float.wav");
        let spec = hound::WavSpec {
            channels: 1,
            sample_rate: 16_000,
            bits_per_sample: 32,
            sample_format: hound::SampleFormat::Float,
        };
        let mut w = hound::WavWriter::create(&path, spec).expect("create");
        for s in [0.5f32, -1.0, 2.0] {
            w.write_sample(s).expect("sample");
        }
        w.finalize().expect("finalize");
        assert_eq!(
            read_wav(&path).expect("read"),
            vec![16384, i16::MIN, i16::MAX]
        );

        let path = dir.path().join("24.wav");
        let spec = hound::WavSpec {
            bits_per_sample: 24,
            sample_format: hound::SampleFormat::Int,
            ..spec
        };
        let mut w = hound::WavWriter::create(&path, spec).expect("create");
        for s in [256i32, -8_388_608, 0x40_0000] {
            w.write_sample(s).expect("sample");
        }
        w.finalize().expect("finalize");
        assert_eq!(read_wav(&path).expect("read"), vec![1, i16::MIN, 16384]);
    }

    #[test]
    fn wrong_rate_not_a_wav_and_unknown_extension_are_named_errors() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cd.wav");
        write_wav(&path, 44_100, 1, &[vec![0], vec![0]]);
        let err = read_audio(&path).expect_err("44.1 kHz").to_string();
        assert!(err.contains("44100 Hz") && err.contains("sox"), "{err}");

        let fake = dir.path().join("text.wav");
        std::fs::write(&fake, "not a wav file").expect("write");
        let err = read_audio(&fake).expect_err("not riff").to_string();
        assert!(err.contains("text.wav"), "{err}");

        let err = read_audio(&dir.path().join("a.mp3"))
            .expect_err("mp3")
            .to_string();
        assert!(err.contains(".wav") && err.contains(".raw"), "{err}");

        let err = read_audio(&dir.path().join("missing.raw"))
            .expect_err("missing")
            .to_string();
        assert!(err.contains("missing.raw"), "{err}");
    }
}
