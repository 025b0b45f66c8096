//! Spoken keyword spotting for the gaze2act voice trigger (no dora here: the node, the CLI and
//! the tests share this code).
//!
//! - [`KeywordSpotter`]: PocketSphinx's keyword search (Debian's 0.8+5prealpha through a small
//!   FFI of our own, the crate's only `unsafe`), several phrases with a threshold each, debounce.
//! - [`audio`]: 16 kHz mono WAV and headerless raw files.
//! - [`mic`]: microphone capture with cpal (ALSA), converted to 16 kHz mono.
//!
//! ```no_run
//! use gaze2act_voice::{Keyword, KeywordSpotter, SpotterConfig, audio};
//!
//! let mut spotter = KeywordSpotter::new(&SpotterConfig::new(vec![Keyword::new("go forward", 1e-20)]))?;
//! let samples = audio::read_audio("/usr/share/pocketsphinx/test/data/goforward.raw".as_ref())?;
//! for d in spotter.detect_all(&samples)? {
//!     println!("{} at {:.2} s", d.keyword, d.t_s);
//! }
//! # Ok::<(), gaze2act_voice::VoiceError>(())
//! ```

pub mod audio;
mod error;
mod ffi;
pub mod mic;
pub mod resample;
mod spotter;
pub mod testdata;

pub use error::VoiceError;
pub use spotter::{
    DEFAULT_DICT, DEFAULT_MODEL, DEFAULT_THRESHOLD, Detection, FRAME_RATE, Keyword, KeywordSpotter,
    SpotterConfig, normalize_phrase,
};
