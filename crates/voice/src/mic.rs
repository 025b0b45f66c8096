//! Microphone capture with cpal (ALSA on Linux), delivered as 16 kHz mono 16-bit chunks.
//!
//! The device is asked for 16 kHz directly when it offers it (ALSA's `default` and `plughw`
//! devices convert in the driver); otherwise it runs at its own default rate and channel count
//! and [`Resampler`](crate::resample::Resampler) converts here. Samples travel from cpal's
//! callback thread through a bounded channel: when the reader falls more than a few seconds
//! behind, the newest chunks are dropped and counted rather than growing memory.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::time::Duration;

use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use cpal::{FromSample, Sample as _, SampleFormat, SizedSample, SupportedStreamConfig};

use crate::VoiceError;
use crate::audio::{SAMPLE_RATE, to_i16};
use crate::resample::{Resampler, mix_to_mono};

/// Chunks buffered between cpal's callback and the reader (cpal delivers ~10–20 ms a chunk).
const QUEUE_CHUNKS: usize = 256;

/// What the capture callback hands over.
enum Captured {
    Samples(Vec<i16>),
    Failed(String),
}

/// An open, running microphone stream.
pub struct Microphone {
    /// Kept alive: dropping it stops the capture.
    _stream: cpal::Stream,
    chunks: Receiver<Captured>,
    dropped: Arc<AtomicU64>,
    /// The device's name as cpal reports it.
    pub device: String,
    /// The rate and channel count the device runs at (before conversion to 16 kHz mono).
    pub native_rate: u32,
    pub native_channels: u16,
}

fn device_label(device: &cpal::Device) -> String {
    // Not `to_string()`: cpal's Display fails (and `to_string` would panic) for a device whose
    // description cannot be read.
    let id = device.id().map(|id| id.to_string()).unwrap_or_default();
    match device.description() {
        Ok(d) if !id.is_empty() => format!("{} ({id})", d.name()),
        Ok(d) => d.name().to_owned(),
        Err(_) if !id.is_empty() => id,
        Err(_) => "(unnamed device)".to_owned(),
    }
}

/// The capture devices cpal can see, as `name (host:id)`.
pub fn input_devices() -> Result<Vec<String>, VoiceError> {
    let _quiet = AlsaDiagnostics::capture();
    let host = cpal::default_host();
    let devices = host
        .input_devices()
        .map_err(|e| VoiceError::NoMicrophone(format!("cannot list audio devices: {e}")))?;
    Ok(devices.map(|d| device_label(&d)).collect())
}

/// Whether `device` answers to `wanted`: its id (`hw:1,0`, `alsa:hw:1,0`) or its name.
fn matches(device: &cpal::Device, wanted: &str) -> bool {
    let by_id = device
        .id()
        .is_ok_and(|id| id.id() == wanted || id.to_string() == wanted);
    by_id || device.description().is_ok_and(|d| d.name() == wanted)
}

/// alsa-lib prints its own diagnostics ("cannot find card '0'", "Unknown PCM default") to
/// stderr. While this is alive they go to a buffer instead (for the calling thread, which is
/// where cpal opens devices), and the last of them is quoted in our error.
struct AlsaDiagnostics {
    #[cfg(target_os = "linux")]
    buffer: Option<std::rc::Rc<std::cell::RefCell<alsa::Output>>>,
}

impl AlsaDiagnostics {
    fn capture() -> Self {
        Self {
            #[cfg(target_os = "linux")]
            buffer: alsa::Output::local_error_handler().ok(),
        }
    }

    /// `" (ALSA: …)"` with alsa-lib's last diagnostic, or nothing.
    fn last(&self) -> String {
        #[cfg(target_os = "linux")]
        if let Some(buffer) = &self.buffer {
            let text = buffer.borrow().to_string();
            if let Some(line) = text.lines().rev().find(|l| !l.trim().is_empty()) {
                return format!(" (ALSA: {})", line.trim());
            }
        }
        String::new()
    }
}

/// Advice appended to every "no microphone" error.
const NO_DEVICE_HINT: &str = "is a microphone plugged in? `arecord -l` lists ALSA capture \
     devices; name one with `device:` in the voice-trigger config, or use the `file` or \
     `keyboard` source";

impl Microphone {
    /// Opens `device` (by id or name; `None`: the system's default input) and starts capturing.
    pub fn open(device: Option<&str>) -> Result<Self, VoiceError> {
        let alsa = AlsaDiagnostics::capture();
        let host = cpal::default_host();
        let device = match device {
            None => host.default_input_device().ok_or_else(|| {
                VoiceError::NoMicrophone(format!(
                    "the system has no default input; {NO_DEVICE_HINT}"
                ))
            })?,
            Some(wanted) => {
                let found = host
                    .input_devices()
                    .map_err(|e| {
                        VoiceError::NoMicrophone(format!("cannot list audio devices: {e}"))
                    })?
                    .find(|d| matches(d, wanted));
                found.ok_or_else(|| {
                    let known = input_devices().unwrap_or_default();
                    VoiceError::NoMicrophone(format!(
                        "no capture device `{wanted}`; available: {}; {NO_DEVICE_HINT}",
                        if known.is_empty() {
                            "none".to_owned()
                        } else {
                            known.join(", ")
                        }
                    ))
                })?
            }
        };
        let label = device_label(&device);
        let config = choose_config(&device).map_err(|reason| {
            VoiceError::NoMicrophone(format!(
                "`{label}` cannot capture: {reason}{}; {NO_DEVICE_HINT}",
                alsa.last()
            ))
        })?;
        let (tx, rx) = sync_channel(QUEUE_CHUNKS);
        let dropped = Arc::new(AtomicU64::new(0));
        let stream = match config.sample_format() {
            SampleFormat::I16 => build::<i16>(&device, &config, tx, dropped.clone()),
            SampleFormat::I32 => build::<i32>(&device, &config, tx, dropped.clone()),
            SampleFormat::F32 => build::<f32>(&device, &config, tx, dropped.clone()),
            SampleFormat::U16 => build::<u16>(&device, &config, tx, dropped.clone()),
            SampleFormat::I8 => build::<i8>(&device, &config, tx, dropped.clone()),
            SampleFormat::U8 => build::<u8>(&device, &config, tx, dropped.clone()),
            other => Err(format!("sample format {other} is not supported")),
        }
        .map_err(|reason| VoiceError::Microphone {
            device: label.clone(),
            reason: format!("{reason}{}", alsa.last()),
        })?;
        stream.play().map_err(|e| VoiceError::Microphone {
            device: label.clone(),
            reason: format!("cannot start capturing: {e}"),
        })?;
        Ok(Self {
            _stream: stream,
            chunks: rx,
            dropped,
            device: label,
            native_rate: config.sample_rate(),
            native_channels: config.channels(),
        })
    }

    /// The next chunk of 16 kHz mono samples; `Ok(None)` when none came within `timeout`.
    /// A stream error (device unplugged, …) is returned once; the stream may stop after it.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<Vec<i16>>, VoiceError> {
        match self.chunks.recv_timeout(timeout) {
            Ok(Captured::Samples(s)) => Ok(Some(s)),
            Ok(Captured::Failed(reason)) => Err(VoiceError::Microphone {
                device: self.device.clone(),
                reason,
            }),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(VoiceError::Microphone {
                device: self.device.clone(),
                reason: "the capture stream ended".into(),
            }),
        }
    }

    /// Chunks dropped so far because the reader fell behind.
    pub fn dropped_chunks(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// 16 kHz with the fewest channels if the device offers it, else the device's default.
fn choose_config(device: &cpal::Device) -> Result<SupportedStreamConfig, String> {
    let supported: &[SampleFormat] = &[
        SampleFormat::I16,
        SampleFormat::F32,
        SampleFormat::I32,
        SampleFormat::U16,
        SampleFormat::I8,
        SampleFormat::U8,
    ];
    let ranges = device
        .supported_input_configs()
        .map_err(|e| e.to_string())?;
    let direct = ranges
        .filter(|r| supported.contains(&r.sample_format()))
        .filter(|r| (r.min_sample_rate()..=r.max_sample_rate()).contains(&SAMPLE_RATE))
        .min_by_key(|r| {
            let rank = supported.iter().position(|f| *f == r.sample_format());
            (r.channels(), rank)
        });
    match direct {
        Some(range) => Ok(range.with_sample_rate(SAMPLE_RATE)),
        None => device.default_input_config().map_err(|e| e.to_string()),
    }
}

fn build<T>(
    device: &cpal::Device,
    config: &SupportedStreamConfig,
    tx: SyncSender<Captured>,
    dropped: Arc<AtomicU64>,
) -> Result<cpal::Stream, String>
where
    T: SizedSample,
    f32: FromSample<T>,
{
    let channels = usize::from(config.channels().max(1));
    let mut resampler = Resampler::new(config.sample_rate(), SAMPLE_RATE);
    let errors = tx.clone();
    let mut mono = Vec::new();
    let mut converted = Vec::new();
    let on_data = move |data: &[T], _: &cpal::InputCallbackInfo| {
        let floats: Vec<f32> = data.iter().map(|s| f32::from_sample(*s)).collect();
        mono.clear();
        mono.extend(mix_to_mono(&floats, channels));
        converted.clear();
        resampler.process(&mono, &mut converted);
        let chunk: Vec<i16> = converted.iter().map(|s| to_i16(*s)).collect();
        if chunk.is_empty() {
            return;
        }
        if let Err(TrySendError::Full(_)) = tx.try_send(Captured::Samples(chunk)) {
            dropped.fetch_add(1, Ordering::Relaxed);
        }
    };
    let on_error = move |e: cpal::Error| {
        let _ = errors.try_send(Captured::Failed(e.to_string()));
    };
    device
        .build_input_stream::<T, _, _>(
            config.config(),
            on_data,
            on_error,
            Some(Duration::from_secs(5)),
        )
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// This machine (and CI's) has no sound card: the default device must fail with the
    /// "no microphone" advice, not panic or hang. Where a card exists only the message of a
    /// missing named device is checked.
    #[test]
    fn without_a_device_opening_fails_with_advice() {
        let err = Microphone::open(Some("gaze2act-no-such-microphone"))
            .err()
            .expect("a made-up device name must not open");
        let text = err.to_string();
        println!("{text}");
        assert!(matches!(err, VoiceError::NoMicrophone(_)), "{text}");
        assert!(
            text.contains("gaze2act-no-such-microphone") && text.contains("arecord -l"),
            "{text}"
        );

        let cards = std::fs::read_to_string("/proc/asound/cards").unwrap_or_default();
        let has_card = cards
            .lines()
            .any(|l| l.trim_start().starts_with(char::is_numeric));
        if has_card {
            println!("a sound card is present; skipping the default-device check");
            return;
        }
        let err = Microphone::open(None)
            .err()
            .expect("no sound card: the default input cannot open");
        let text = err.to_string();
        println!("{text}");
        assert!(matches!(err, VoiceError::NoMicrophone(_)), "{text}");
        assert!(
            text.starts_with("no microphone") && text.contains("arecord -l"),
            "{text}"
        );
    }
}
