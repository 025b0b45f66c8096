//! Errors of the voice crate; each message says what is wrong and what to do about it.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum VoiceError {
    #[error(
        "{what} not found at `{}`: install Debian's pocketsphinx-en-us (./scripts/setup.sh) or set the path",
        path.display()
    )]
    ModelMissing { what: &'static str, path: PathBuf },

    #[error("keyword {keyword:?}: the word {word:?} is not in the dictionary `{}`; pick another word or add a pronunciation to a copy of the dictionary", dict.display())]
    UnknownWord {
        keyword: String,
        word: String,
        dict: PathBuf,
    },

    #[error("invalid spotter setting: {0}")]
    Config(String),

    #[error("invalid keyword {keyword:?}: {reason}")]
    BadKeyword { keyword: String, reason: String },

    #[error("PocketSphinx: {0}")]
    Decoder(String),

    #[error("cannot read audio `{}`: {reason}", path.display())]
    Audio { path: PathBuf, reason: String },

    #[error(
        "`{}` is {rate} Hz; the spotter needs 16000 Hz (convert it: `sox IN -r 16000 -c 1 -b 16 OUT.wav`)",
        path.display()
    )]
    WrongSampleRate { path: PathBuf, rate: u32 },

    #[error(
        "`{}` has {bytes} bytes, an odd number: a headerless .raw must be 16 kHz mono signed 16-bit little-endian (2 bytes a sample); the file is truncated or not that format",
        path.display()
    )]
    OddLength { path: PathBuf, bytes: u64 },

    #[error("no microphone: {0}")]
    NoMicrophone(String),

    #[error("microphone `{device}`: {reason}")]
    Microphone { device: String, reason: String },
}
