//! Debian's real speech for tests: the clips of package pocketsphinx-testdata.
//!
//! Tests that need them fail (they do not skip) with a message saying how to install them.

use std::path::PathBuf;

/// Where pocketsphinx-testdata installs its clips.
pub const DIR: &str = "/usr/share/pocketsphinx/test/data";

/// The path of a clip under [`DIR`], e.g. `goforward.raw` or `cards/001.wav`; the error says to
/// run ./scripts/setup.sh when the package (or the en-us model) is missing.
pub fn clip(name: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(DIR).join(name);
    if !path.is_file() {
        return Err(format!(
            "test speech `{}` is missing: run ./scripts/setup.sh (it installs Debian's \
             pocketsphinx-testdata and pocketsphinx-en-us)",
            path.display()
        ));
    }
    if !PathBuf::from(crate::DEFAULT_DICT).is_file() {
        return Err(format!(
            "PocketSphinx's en-us model is missing ({}): run ./scripts/setup.sh (Debian's \
             pocketsphinx-en-us)",
            crate::DEFAULT_DICT
        ));
    }
    Ok(path)
}
