//! The trigger sources, each on its own thread, reporting [`SourceEvent`]s to the dora loop.
//!
//! A source thread owns its [`KeywordSpotter`] (PocketSphinx decoders stay on the thread that
//! made them). Problems that a user can fix while the node runs (no microphone yet, an unknown
//! typed keyword, an unreadable audio file) are reported and the thread carries on or retries;
//! only a spotter that cannot be built (bad keyword, missing model) is fatal.

use std::collections::HashMap;
use std::io::BufRead as _;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::time::{Duration, Instant};

use gaze2act_voice::audio::SAMPLE_RATE;
use gaze2act_voice::mic::Microphone;
use gaze2act_voice::{Detection, KeywordSpotter, normalize_phrase};

use crate::config::{KeywordEntry, Source, TriggerConfig};
use crate::keyboard;

/// How long to wait between attempts to open a missing microphone or keyboard path.
pub const RETRY: Duration = Duration::from_secs(3);
/// File playback feeds the spotter in slices of this many samples (50 ms).
const FILE_SLICE: usize = (SAMPLE_RATE / 20) as usize;

#[derive(Debug, Clone, PartialEq)]
pub enum SourceEvent {
    /// A keyword was heard (or typed): send a trigger.
    Heard {
        keyword: String,
        slot: u8,
        /// Wall clock (UNIX ns) at detection.
        stamp_ns: u64,
        /// Where in the audio the phrase ended, for spoken sources.
        audio_t_s: Option<f64>,
    },
    /// Something the user should fix; the source goes on (or retries).
    Problem(String),
    /// A message worth an INFO line (device opened, file done).
    Note(String),
    /// Detail for DEBUG (a retry that failed as the last one did).
    Detail(String),
    /// The source has nothing more to give; the node may exit.
    Finished,
    /// The source cannot work at all (the node exits with this error).
    Fatal(String),
}

pub use gaze2act_messages::clock::now_ns as now_unix_ns;

/// Starts the configured source on its own thread.
pub fn spawn(
    config: &TriggerConfig,
    events: Sender<SourceEvent>,
    stop: Arc<AtomicBool>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    let config = config.clone();
    std::thread::Builder::new()
        .name("voice-source".into())
        .spawn(move || {
            let out = Out {
                events,
                stop,
                slots: slot_table(&config.keywords),
            };
            match &config.source {
                Source::Microphone { device } => microphone(&config, device.as_deref(), &out),
                Source::File {
                    path,
                    realtime,
                    exit_at_end,
                } => file(&config, path, *realtime, *exit_at_end, &out),
                Source::Keyboard { path } => keyboard_lines(&config.keywords, path, &out),
            }
        })
}

fn slot_table(keywords: &[KeywordEntry]) -> HashMap<String, u8> {
    keywords
        .iter()
        .map(|k| (normalize_phrase(&k.phrase), k.slot))
        .collect()
}

/// The sending side shared by the sources.
struct Out {
    events: Sender<SourceEvent>,
    stop: Arc<AtomicBool>,
    slots: HashMap<String, u8>,
}

impl Out {
    /// Sends one event; `false` once the dora loop is gone (the thread should end).
    fn send(&self, event: SourceEvent) -> bool {
        self.events.send(event).is_ok()
    }

    fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    fn heard(&self, detections: Vec<Detection>) -> bool {
        for d in detections {
            let Some(&slot) = self.slots.get(&d.keyword) else {
                continue;
            };
            let sent = self.send(SourceEvent::Heard {
                keyword: d.keyword,
                slot,
                stamp_ns: now_unix_ns(),
                audio_t_s: Some(d.t_s),
            });
            if !sent {
                return false;
            }
        }
        true
    }

    /// Sleeps `duration` in short steps; `false` if asked to stop meanwhile.
    fn sleep(&self, duration: Duration) -> bool {
        let until = Instant::now() + duration;
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            if self.stopping() {
                return false;
            }
            std::thread::sleep(left.min(Duration::from_millis(50)));
        }
        !self.stopping()
    }
}

fn spotter(config: &TriggerConfig, out: &Out) -> Option<KeywordSpotter> {
    match KeywordSpotter::new(&config.spotter()) {
        Ok(s) => Some(s),
        Err(e) => {
            out.send(SourceEvent::Fatal(e.to_string()));
            None
        }
    }
}

fn microphone(config: &TriggerConfig, device: Option<&str>, out: &Out) {
    let Some(mut spotter) = spotter(config, out) else {
        return;
    };
    let mut reported_missing = false;
    while !out.stopping() {
        let Some(mic) = open_with_retry(out, &mut reported_missing, || Microphone::open(device))
        else {
            return;
        };
        reported_missing = false;
        out.send(SourceEvent::Note(format!(
            "listening on `{}` ({} Hz, {} channel(s), converted to 16 kHz mono) for {:?}",
            mic.device,
            mic.native_rate,
            mic.native_channels,
            spotter.phrases()
        )));
        let mut dropped = 0;
        while !out.stopping() {
            match mic.recv_timeout(Duration::from_millis(100)) {
                Ok(Some(samples)) => match spotter.process(&samples) {
                    Ok(d) => {
                        if !out.heard(d) {
                            return;
                        }
                    }
                    Err(e) => {
                        out.send(SourceEvent::Fatal(e.to_string()));
                        return;
                    }
                },
                Ok(None) => {}
                Err(e) => {
                    out.send(SourceEvent::Problem(format!("{e}; reopening")));
                    break;
                }
            }
            if mic.dropped_chunks() > dropped {
                dropped = mic.dropped_chunks();
                out.send(SourceEvent::Problem(format!(
                    "the spotter fell behind the microphone: {dropped} audio chunks dropped so far"
                )));
            }
        }
    }
}

fn file(config: &TriggerConfig, path: &Path, realtime: bool, exit_at_end: bool, out: &Out) {
    let finish = |out: &Out| {
        if exit_at_end {
            out.send(SourceEvent::Finished);
        }
    };
    let samples = match gaze2act_voice::audio::read_audio(path) {
        Ok(s) => s,
        Err(e) => {
            out.send(SourceEvent::Problem(format!(
                "no triggers from the file source: {e}"
            )));
            finish(out);
            return;
        }
    };
    let Some(mut spotter) = spotter(config, out) else {
        return;
    };
    out.send(SourceEvent::Note(format!(
        "playing `{}` ({:.2} s, {}) for {:?}",
        path.display(),
        samples.len() as f64 / f64::from(SAMPLE_RATE),
        if realtime {
            "real time"
        } else {
            "as fast as possible"
        },
        spotter.phrases()
    )));
    let started = Instant::now();
    let mut fed = 0usize;
    for slice in samples.chunks(FILE_SLICE) {
        if out.stopping() {
            return;
        }
        if realtime {
            // Feed each slice once its audio has "happened", as a microphone would.
            let due = Duration::from_secs_f64((fed + slice.len()) as f64 / f64::from(SAMPLE_RATE));
            if let Some(wait) = due.checked_sub(started.elapsed())
                && !out.sleep(wait)
            {
                return;
            }
        }
        fed += slice.len();
        match spotter.process(slice) {
            Ok(d) => {
                if !out.heard(d) {
                    return;
                }
            }
            Err(e) => {
                out.send(SourceEvent::Fatal(e.to_string()));
                return;
            }
        }
    }
    match spotter.finish() {
        Ok(d) => {
            if !out.heard(d) {
                return;
            }
        }
        Err(e) => {
            out.send(SourceEvent::Fatal(e.to_string()));
            return;
        }
    }
    out.send(SourceEvent::Note(format!("`{}` done", path.display())));
    finish(out);
}

fn keyboard_lines(keywords: &[KeywordEntry], path: &Path, out: &Out) {
    out.send(SourceEvent::Note(format!(
        "reading keywords or slot numbers from `{}`, one a line (a FIFO: once a writer opens it)",
        path.display()
    )));
    let mut reported_missing = false;
    while !out.stopping() {
        let Some(lines) = open_with_retry(out, &mut reported_missing, || keyboard::open(path))
        else {
            return;
        };
        if reported_missing {
            out.send(SourceEvent::Note(format!("opened `{}`", path.display())));
        }
        reported_missing = false;
        let reopen = lines.reopen_at_end;
        for line in lines.reader.lines() {
            let line = match line {
                Ok(line) => line,
                Err(e) => {
                    out.send(SourceEvent::Problem(format!(
                        "cannot read `{}`: {e}",
                        path.display()
                    )));
                    break;
                }
            };
            if line.trim().is_empty() {
                continue;
            }
            let event = match keyboard::resolve(&line, keywords) {
                Ok((keyword, slot)) => SourceEvent::Heard {
                    keyword,
                    slot,
                    stamp_ns: now_unix_ns(),
                    audio_t_s: None,
                },
                Err(e) => SourceEvent::Problem(e),
            };
            if !out.send(event) || out.stopping() {
                return;
            }
        }
        if !reopen {
            out.send(SourceEvent::Note(format!("end of `{}`", path.display())));
            out.send(SourceEvent::Finished);
            return;
        }
    }
}

/// Opens a device or path, retrying every `RETRY` until it works or the node stops (`None`).
/// The first failure is said once at ERROR (`reported` remembers it, across reopenings); the
/// retries stay quiet until it works.
fn open_with_retry<T, E: std::fmt::Display>(
    out: &Out,
    reported: &mut bool,
    mut open: impl FnMut() -> Result<T, E>,
) -> Option<T> {
    while !out.stopping() {
        match open() {
            Ok(opened) => return Some(opened),
            Err(e) => {
                let text = format!("{e} (retrying every {} s)", RETRY.as_secs());
                let event = if *reported {
                    SourceEvent::Detail(text)
                } else {
                    SourceEvent::Problem(text)
                };
                *reported = true;
                if !out.send(event) || !out.sleep(RETRY) {
                    return None;
                }
            }
        }
    }
    None
}
