//! The keyboard source: lines typed (or written by a program) become triggers.
//!
//! dora starts nodes without a terminal on stdin, so lines are read from a path: `/dev/tty` (the
//! terminal `dora run` was started from, when there is one), `-` (stdin, for a node run by
//! hand), or a FIFO (`mkfifo /tmp/voice; echo place > /tmp/voice`), which is reopened each time
//! its writer closes it.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::os::unix::fs::FileTypeExt as _;
use std::path::Path;

use crate::config::{KeywordEntry, MAX_SLOT};

/// Maps a typed line to (keyword, slot): a configured phrase (any case and spacing) or a slot
/// number. The error says what would have been accepted.
pub fn resolve(line: &str, keywords: &[KeywordEntry]) -> Result<(String, u8), String> {
    let typed = gaze2act_voice::normalize_phrase(line);
    if let Ok(slot) = typed.parse::<u32>() {
        let slot = u8::try_from(slot)
            .ok()
            .filter(|s| *s <= MAX_SLOT)
            .ok_or_else(|| format!("slot {slot} is out of range 0–{MAX_SLOT}"))?;
        // The slot's first configured phrase names the trigger, as if it had been said.
        let keyword = keywords
            .iter()
            .find(|k| k.slot == slot)
            .map(|k| gaze2act_voice::normalize_phrase(&k.phrase))
            .unwrap_or_else(|| format!("slot {slot}"));
        return Ok((keyword, slot));
    }
    keywords
        .iter()
        .find(|k| gaze2act_voice::normalize_phrase(&k.phrase) == typed)
        .map(|k| (typed.clone(), k.slot))
        .ok_or_else(|| {
            let known: Vec<String> = keywords
                .iter()
                .map(|k| format!("{:?} (slot {})", k.phrase, k.slot))
                .collect();
            format!(
                "unknown keyword {line:?}: type one of {} or a slot number 0–{MAX_SLOT}",
                if known.is_empty() {
                    "(none configured)".to_owned()
                } else {
                    known.join(", ")
                }
            )
        })
}

/// An opened line source.
pub struct Lines {
    pub reader: Box<dyn BufRead + Send>,
    /// A FIFO is reopened at end of input; anything else ends there.
    pub reopen_at_end: bool,
}

/// Opens `path` (`-` = stdin). Opening a FIFO blocks until a writer opens it.
pub fn open(path: &Path) -> Result<Lines, String> {
    if path == Path::new("-") {
        return Ok(Lines {
            reader: Box::new(BufReader::new(std::io::stdin())),
            reopen_at_end: false,
        });
    }
    let file = File::open(path).map_err(|e| {
        let hint = if path == Path::new("/dev/tty") {
            " — this process has no terminal (nodes started by dora's daemon have none, nor \
             do those of `dora run` in a script or CI): set the keyboard source's path to a FIFO \
             (`mkfifo /tmp/gaze2act-keys`) and write keywords into it"
        } else {
            ""
        };
        format!(
            "cannot open `{}` for keyboard input: {e}{hint}",
            path.display()
        )
    })?;
    let reopen_at_end = file
        .metadata()
        .map(|m| m.file_type().is_fifo())
        .unwrap_or(false);
    Ok(Lines {
        reader: Box::new(BufReader::new(file)),
        reopen_at_end,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keywords() -> Vec<KeywordEntry> {
        vec![
            KeywordEntry {
                phrase: "handover".into(),
                slot: 0,
                threshold: None,
            },
            KeywordEntry {
                phrase: "Place It".into(),
                slot: 1,
                threshold: None,
            },
        ]
    }

    #[test]
    fn phrases_and_slot_numbers_resolve() {
        let k = keywords();
        assert_eq!(resolve("handover", &k), Ok(("handover".into(), 0)));
        assert_eq!(resolve("  place   IT \r", &k), Ok(("place it".into(), 1)));
        assert_eq!(resolve("1", &k), Ok(("place it".into(), 1)));
        assert_eq!(resolve("7", &k), Ok(("slot 7".into(), 7)));
    }

    #[test]
    fn unknown_lines_say_what_is_accepted() {
        let k = keywords();
        let e = resolve("grab", &k).expect_err("unknown");
        assert!(
            e.contains("\"grab\"") && e.contains("handover") && e.contains("0–15"),
            "{e}"
        );
        let e = resolve("16", &k).expect_err("out of range");
        assert!(e.contains("16"), "{e}");
        let e = resolve("99999999999", &k).expect_err("not a slot");
        assert!(e.contains("unknown keyword"), "{e}");
    }

    #[test]
    fn plain_files_end_and_fifos_reopen() -> Result<(), String> {
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let path = dir.path().join("keys.txt");
        std::fs::write(&path, "handover\n1\n").map_err(|e| e.to_string())?;
        let lines = open(&path)?;
        assert!(!lines.reopen_at_end);
        let read: Vec<String> = lines.reader.lines().map_while(Result::ok).collect();
        assert_eq!(read, ["handover", "1"]);
        let e = open(&dir.path().join("missing")).err().unwrap_or_default();
        assert!(e.contains("missing"), "{e}");
        Ok(())
    }
}
