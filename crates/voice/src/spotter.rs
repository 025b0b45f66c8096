//! [`KeywordSpotter`]: PocketSphinx's keyword search over a stream of 16 kHz samples.
//!
//! Each keyphrase has its own detection threshold (PocketSphinx's kws file, `phrase /1e-20/`):
//! a *larger* threshold (1e-5) asks for more evidence and gives fewer false alarms, a smaller one
//! (1e-40) catches quieter or sloppier speech. Detections carry the phrase and when it was heard
//! (the end of its last frame, 100 frames/s) from the start of the audio. After a detection the utterance is restarted, so the
//! same stretch of audio never reports twice, and a repeat of the same phrase within
//! `debounce_s` is dropped.

use std::collections::{HashMap, VecDeque};
use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::VoiceError;
use crate::audio::SAMPLE_RATE;
use crate::ffi::{Decoder, Segment};

/// Debian's US English acoustic model (package pocketsphinx-en-us).
pub const DEFAULT_MODEL: &str = "/usr/share/pocketsphinx/model/en-us/en-us";
/// Debian's US English pronunciation dictionary (package pocketsphinx-en-us).
pub const DEFAULT_DICT: &str = "/usr/share/pocketsphinx/model/en-us/cmudict-en-us.dict";
/// PocketSphinx's own default (`-kws_threshold 1`). On Debian's test clips "go forward" is
/// found from 1e-5 up to 1e40 and false-alarms from 1e-10 down; one short word needs a lower
/// threshold (≈1e-20) and false-alarms more. Tune each keyword with `gaze2act voice detect`.
pub const DEFAULT_THRESHOLD: f64 = 1.0;
/// Feature frames per second (PocketSphinx's `-frate`, set explicitly).
pub const FRAME_RATE: u32 = 100;

/// Audio is fed in slices this long so that a detection is noticed (and the utterance
/// restarted) soon after PocketSphinx reports it: 50 ms.
const FEED_SAMPLES: usize = (SAMPLE_RATE / 20) as usize;
/// Without a detection, the utterance is restarted after this much audio, so PocketSphinx's
/// per-utterance state stays bounded on a live stream.
const MAX_UTTERANCE_S: f64 = 30.0;
/// Such a restart resumes this far back, so that a phrase said across the cut is heard whole
/// in the new utterance (phrases are shorter than this).
const RESTART_OVERLAP_S: f64 = 2.0;
/// Audio kept to resume from: the restart overlap, and more than PocketSphinx's detection delay
/// (`-kws_delay`, 10 frames) plus one feed slice after a detection.
const HISTORY_SAMPLES: usize = 3 * SAMPLE_RATE as usize;
/// The keyword searches this crate adds to a decoder, used in turn (see `start_utterance`).
const SEARCHES: [&str; 2] = ["gaze2act_kws_a", "gaze2act_kws_b"];

/// A phrase to listen for.
#[derive(Debug, Clone, PartialEq)]
pub struct Keyword {
    /// One or more dictionary words, e.g. `go forward`. Matched case-insensitively.
    pub phrase: String,
    /// PocketSphinx's detection threshold for this phrase (> 0; see the module docs).
    pub threshold: f64,
}

impl Keyword {
    pub fn new(phrase: impl Into<String>, threshold: f64) -> Self {
        Self {
            phrase: phrase.into(),
            threshold,
        }
    }
}

/// What the spotter listens for, with which model.
#[derive(Debug, Clone, PartialEq)]
pub struct SpotterConfig {
    pub keywords: Vec<Keyword>,
    /// Acoustic model folder (PocketSphinx's `-hmm`).
    pub model: PathBuf,
    /// Pronunciation dictionary (`-dict`).
    pub dict: PathBuf,
    /// A detection of the same phrase less than this many seconds after the last one is dropped.
    pub debounce_s: f64,
}

impl SpotterConfig {
    /// Debian's en-us model and dictionary, 1 s debounce.
    pub fn new(keywords: Vec<Keyword>) -> Self {
        Self {
            keywords,
            model: PathBuf::from(DEFAULT_MODEL),
            dict: PathBuf::from(DEFAULT_DICT),
            debounce_s: 1.0,
        }
    }
}

/// A phrase heard in the audio.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// The phrase as configured (normalised: lower case, single spaces).
    pub keyword: String,
    /// When the phrase was heard: the end of its last frame, in seconds from the start of the
    /// audio fed to the spotter. (PocketSphinx confirms a detection a few frames later.)
    pub t_s: f64,
    /// When the phrase began.
    pub start_s: f64,
    /// When the spotter was sure: the audio decoded when the detection came out, a few frames
    /// after `t_s` (`-kws_delay`). A live trigger fires then.
    pub confirmed_s: f64,
}

/// PocketSphinx keyword spotting over a stream of 16 kHz mono samples.
///
/// Owns its decoder (freed on drop) and, like it, stays on the thread that created it.
pub struct KeywordSpotter {
    decoder: Decoder,
    /// The keyword list (`phrase /threshold/` lines) each utterance's search is built from.
    kws_list: String,
    /// Which of [`SEARCHES`] the current utterance uses.
    search: usize,
    /// Normalised phrases, in configuration order.
    phrases: Vec<String>,
    debounce_s: f64,
    /// Samples fed since the start.
    fed: u64,
    /// The last samples fed (up to [`HISTORY_SAMPLES`], ending at `fed`), to resume from after a
    /// detection.
    history: VecDeque<i16>,
    /// Sample index at which the current utterance started.
    utterance_start: u64,
    /// Sample index up to which the decoder has heard the stream.
    decoded: u64,
    /// Detections already seen in the current utterance (phrase, start frame), and the sample
    /// index where the last of them ended.
    reported: Vec<(String, i32)>,
    reported_end: Option<u64>,
    /// Time of the last reported detection per phrase, for the debounce.
    last_heard: HashMap<String, f64>,
}

/// Lower case, words separated by single spaces.
pub fn normalize_phrase(phrase: &str) -> String {
    phrase
        .split_whitespace()
        .map(str::to_lowercase)
        .collect::<Vec<_>>()
        .join(" ")
}

impl KeywordSpotter {
    /// Loads the model and dictionary and sets up the keyword search.
    ///
    /// Fails with a named error when the model or dictionary is missing, a keyword is empty, has
    /// a bad threshold or a word the dictionary does not know.
    pub fn new(config: &SpotterConfig) -> Result<Self, VoiceError> {
        let phrases = validate_keywords(&config.keywords)?;
        if !(config.debounce_s.is_finite() && config.debounce_s >= 0.0) {
            return Err(VoiceError::Config(format!(
                "debounce_s {} must be a number of seconds ≥ 0",
                config.debounce_s
            )));
        }
        check_model(&config.model, &config.dict)?;
        let model = path_arg(&config.model)?;
        let dict = path_arg(&config.dict)?;
        let frate = FRAME_RATE.to_string();
        let samprate = SAMPLE_RATE.to_string();
        let mut decoder = Decoder::new(&[
            ("-hmm", model),
            ("-dict", dict),
            ("-frate", &frate),
            ("-samprate", &samprate),
            // Decode every frame: with PocketSphinx's default voice-activity filter, frames of
            // silence are dropped before the search, and segment frames no longer count time.
            ("-remove_silence", "no"),
        ])
        .map_err(VoiceError::Decoder)?;

        for (keyword, phrase) in config.keywords.iter().zip(&phrases) {
            for word in phrase.split(' ') {
                if !decoder.has_word(word) {
                    return Err(VoiceError::UnknownWord {
                        keyword: keyword.phrase.clone(),
                        word: word.to_owned(),
                        dict: config.dict.clone(),
                    });
                }
            }
        }

        let kws_list: String = config
            .keywords
            .iter()
            .zip(&phrases)
            .map(|(keyword, phrase)| format!("{phrase} /{:e}/\n", keyword.threshold))
            .collect();
        let mut spotter = Self {
            decoder,
            kws_list,
            search: 0,
            phrases,
            debounce_s: config.debounce_s,
            fed: 0,
            history: VecDeque::with_capacity(HISTORY_SAMPLES),
            utterance_start: 0,
            decoded: 0,
            reported: Vec::new(),
            reported_end: None,
            last_heard: HashMap::new(),
        };
        spotter.start_utterance(0)?;
        Ok(spotter)
    }

    /// The phrases listened for (normalised), in configuration order.
    pub fn phrases(&self) -> &[String] {
        &self.phrases
    }

    /// Seconds of audio fed so far.
    pub fn elapsed_s(&self) -> f64 {
        self.fed as f64 / f64::from(SAMPLE_RATE)
    }

    /// Feeds the next samples (16 kHz mono); returns what was heard in them, in time order.
    pub fn process(&mut self, samples: &[i16]) -> Result<Vec<Detection>, VoiceError> {
        let mut heard = Vec::new();
        for slice in samples.chunks(FEED_SAMPLES) {
            self.fed += slice.len() as u64;
            self.history.extend(slice);
            let excess = self.history.len().saturating_sub(HISTORY_SAMPLES);
            self.history.drain(..excess);
            self.decode_to_end(&mut heard)?;
        }
        heard.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        Ok(heard)
    }

    /// Ends the audio: reports what the decoder still held back, and starts afresh (the clock
    /// keeps running, so a later `process` continues the same timeline).
    pub fn finish(&mut self) -> Result<Vec<Detection>, VoiceError> {
        let mut heard = Vec::new();
        self.end_utterance(&mut heard)?;
        self.start_utterance(self.fed)?;
        heard.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        Ok(heard)
    }

    /// Feeds a whole recording and ends it ([`Self::process`] then [`Self::finish`]); times
    /// continue this spotter's timeline.
    pub fn detect_all(&mut self, samples: &[i16]) -> Result<Vec<Detection>, VoiceError> {
        let mut heard = self.process(samples)?;
        heard.extend(self.finish()?);
        Ok(heard)
    }

    /// Feeds the decoder from where it is up to the newest sample.
    ///
    /// After a detection the utterance is ended (so that stretch is never searched again) and a
    /// new one starts where the phrase ended: PocketSphinx confirms a detection `-kws_delay`
    /// frames late, and the samples it heard after the phrase are fed again from the history,
    /// so that a word said right after a keyword is not lost.
    fn decode_to_end(&mut self, heard: &mut Vec<Detection>) -> Result<(), VoiceError> {
        while self.decoded < self.fed {
            let history_start = self.fed - self.history.len() as u64;
            // Never behind the history: resume points are clamped into it, and the decoder lags
            // the newest sample by a slice and the detection delay, far less than it holds.
            self.decoded = self.decoded.max(history_start);
            let from = (self.decoded - history_start) as usize;
            let to = (from + FEED_SAMPLES).min(self.history.len());
            let slice: Vec<i16> = self.history.range(from..to).copied().collect();
            self.decoder
                .process_raw(&slice)
                .map_err(VoiceError::Decoder)?;
            self.decoded += slice.len() as u64;
            let segments = self.decoder.segments();
            if !segments.iter().all(|s| self.was_reported(s)) {
                self.take(segments, heard);
                self.end_utterance(heard)?;
                // Resume after the phrase, within what the history still holds.
                let resume = self
                    .reported_end
                    .unwrap_or(self.decoded)
                    .clamp(history_start, self.decoded);
                self.start_utterance(resume)?;
            } else if self.utterance_s() > MAX_UTTERANCE_S {
                self.end_utterance(heard)?;
                let overlap = (RESTART_OVERLAP_S * f64::from(SAMPLE_RATE)) as u64;
                // After a detection flushed by the end, resume behind it, never before.
                let resume = self
                    .reported_end
                    .unwrap_or(0)
                    .max(self.decoded.saturating_sub(overlap))
                    .clamp(history_start, self.decoded);
                self.start_utterance(resume)?;
            }
        }
        Ok(())
    }

    fn utterance_s(&self) -> f64 {
        (self.decoded - self.utterance_start) as f64 / f64::from(SAMPLE_RATE)
    }

    fn was_reported(&self, s: &Segment) -> bool {
        self.reported
            .iter()
            .any(|(w, f)| *w == s.word && *f == s.start_frame)
    }

    /// Ends the utterance and takes what ending it flushed (detections held back).
    fn end_utterance(&mut self, heard: &mut Vec<Detection>) -> Result<(), VoiceError> {
        self.decoder.end_utt().map_err(VoiceError::Decoder)?;
        let flushed = self.decoder.segments();
        self.take(flushed, heard);
        Ok(())
    }

    /// Starts a new utterance at stream sample `at` (≤ `fed`; the rest is decoded next).
    ///
    /// Each utterance gets a freshly built keyword search: 5prealpha's search start resets only
    /// its phone loop, so keyphrase HMMs would carry scores and start frames over from the last
    /// utterance (seen here as a phrase "starting" after it ended). The new search is added
    /// under the name the current one does not use, and only then selected, because replacing
    /// the selected search frees it while the decoder still points at it.
    fn start_utterance(&mut self, at: u64) -> Result<(), VoiceError> {
        self.search = (self.search + 1) % SEARCHES.len();
        // PocketSphinx takes per-phrase thresholds only from a file, which it reads during the
        // call; a fresh temporary file each time leaves none behind however the process ends.
        let kws = tempfile::Builder::new()
            .prefix("gaze2act-kws-")
            .suffix(".txt")
            .tempfile()
            .and_then(|mut f| {
                f.write_all(self.kws_list.as_bytes())
                    .and(f.flush())
                    .map(|()| f)
            })
            .map_err(|e| VoiceError::Decoder(format!("cannot write the keyword list: {e}")))?;
        self.decoder
            .set_kws_search(SEARCHES[self.search], kws.path())
            .map_err(VoiceError::Decoder)?;
        drop(kws);
        self.decoder.start_utt().map_err(VoiceError::Decoder)?;
        self.utterance_start = at;
        self.decoded = at;
        self.reported.clear();
        self.reported_end = None;
        Ok(())
    }

    /// Turns new segments into detections (debounced) and marks them reported.
    fn take(&mut self, segments: Vec<Segment>, heard: &mut Vec<Detection>) {
        let offset = self.utterance_start as f64 / f64::from(SAMPLE_RATE);
        let confirmed_s = self.decoded as f64 / f64::from(SAMPLE_RATE);
        let frame_s = 1.0 / f64::from(FRAME_RATE);
        for s in segments {
            if self.was_reported(&s) {
                continue;
            }
            self.reported.push((s.word.clone(), s.start_frame));
            let end_sample = self.utterance_start
                + (s.end_frame.max(0) as u64 + 1) * u64::from(SAMPLE_RATE / FRAME_RATE);
            self.reported_end = Some(self.reported_end.map_or(end_sample, |e| e.max(end_sample)));
            // Only configured phrases: a keyword search reports nothing else, but be strict.
            let Some(keyword) = self.phrases.iter().find(|p| **p == s.word).cloned() else {
                continue;
            };
            let start_s = offset + f64::from(s.start_frame) * frame_s;
            // Segment frames are inclusive: the phrase ends after its last frame.
            let t_s = offset + f64::from(s.end_frame + 1) * frame_s;
            if let Some(&last) = self.last_heard.get(&keyword)
                && t_s - last < self.debounce_s
            {
                continue;
            }
            self.last_heard.insert(keyword.clone(), t_s);
            heard.push(Detection {
                keyword,
                t_s,
                start_s,
                confirmed_s: confirmed_s.max(t_s),
            });
        }
    }
}

fn validate_keywords(keywords: &[Keyword]) -> Result<Vec<String>, VoiceError> {
    if keywords.is_empty() {
        return Err(VoiceError::Config("no keywords given".into()));
    }
    let mut phrases: Vec<String> = Vec::with_capacity(keywords.len());
    for k in keywords {
        let phrase = normalize_phrase(&k.phrase);
        let bad = |reason: String| VoiceError::BadKeyword {
            keyword: k.phrase.clone(),
            reason,
        };
        if phrase.is_empty() {
            return Err(bad("empty phrase".into()));
        }
        if phrase.contains(['/', '\0']) {
            return Err(bad(
                "a phrase is words only ('/' and NUL are not allowed)".into()
            ));
        }
        if !(k.threshold.is_finite() && k.threshold > 0.0) {
            return Err(bad(format!(
                "threshold {} must be a positive number such as 1e-20",
                k.threshold
            )));
        }
        if phrases.contains(&phrase) {
            return Err(bad("listed twice".into()));
        }
        phrases.push(phrase);
    }
    Ok(phrases)
}

fn check_model(model: &Path, dict: &Path) -> Result<(), VoiceError> {
    if !model.join("mdef").is_file() {
        return Err(VoiceError::ModelMissing {
            what: "acoustic model (a folder with mdef, means, variances, …)",
            path: model.to_owned(),
        });
    }
    if !dict.is_file() {
        return Err(VoiceError::ModelMissing {
            what: "pronunciation dictionary",
            path: dict.to_owned(),
        });
    }
    Ok(())
}

fn path_arg(path: &Path) -> Result<&str, VoiceError> {
    path.to_str()
        .ok_or_else(|| VoiceError::Decoder(format!("path `{}` is not valid UTF-8", path.display())))
}
