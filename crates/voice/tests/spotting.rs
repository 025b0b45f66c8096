//! Keyword spotting on real speech: the clips of Debian's pocketsphinx-testdata (goforward.raw
//! says "go forward ten meters"; the others are digits, playing cards and a LibriVox reading).
//! These tests fail, with the command to run, when the packages are missing.

use std::path::{Path, PathBuf};

use gaze2act_voice::{
    Detection, Keyword, KeywordSpotter, SpotterConfig, VoiceError, audio, testdata,
};

/// Found in goforward.raw from 1e-5 up; false alarms start near 1e-10 (cards/002.wav).
const GO_FORWARD_THRESHOLD: f64 = 1e-5;

fn clip(name: &str) -> PathBuf {
    testdata::clip(name).unwrap_or_else(|e| panic!("{e}"))
}

fn samples(name: &str) -> Vec<i16> {
    audio::read_audio(&clip(name)).unwrap_or_else(|e| panic!("{e}"))
}

fn spotter(phrases: &[(&str, f64)], debounce_s: f64) -> KeywordSpotter {
    let keywords = phrases.iter().map(|(p, t)| Keyword::new(*p, *t)).collect();
    let config = SpotterConfig {
        debounce_s,
        ..SpotterConfig::new(keywords)
    };
    KeywordSpotter::new(&config).unwrap_or_else(|e| panic!("{e}"))
}

fn detect(phrases: &[(&str, f64)], audio: &[i16]) -> Vec<Detection> {
    spotter(phrases, 1.0)
        .detect_all(audio)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn keywords(d: &[Detection]) -> Vec<&str> {
    d.iter().map(|d| d.keyword.as_str()).collect()
}

#[test]
fn go_forward_is_heard_in_goforward_raw() {
    let heard = detect(
        &[("go forward", GO_FORWARD_THRESHOLD)],
        &samples("goforward.raw"),
    );
    println!("goforward.raw: {heard:?}");
    assert_eq!(keywords(&heard), ["go forward"], "{heard:?}");
    let d = &heard[0];
    assert!((1.0..2.0).contains(&d.t_s), "heard at {} s", d.t_s);
    assert!(d.start_s < d.t_s && d.start_s > 0.2, "{d:?}");
    // The spotter is sure a few frames after the phrase ends: about 1.4 s into the file.
    assert!(
        d.confirmed_s >= d.t_s && (1.2..1.7).contains(&d.confirmed_s),
        "{d:?}"
    );
    // PocketSphinx's default threshold finds it too.
    let heard = detect(
        &[("Go  Forward", gaze2act_voice::DEFAULT_THRESHOLD)],
        &samples("goforward.raw"),
    );
    assert_eq!(keywords(&heard), ["go forward"], "{heard:?}");
}

#[test]
fn clips_without_the_phrase_give_nothing_at_the_same_threshold() {
    let negatives = [
        "numbers.raw",
        "something.raw",
        "cards/001.wav",
        "cards/002.wav",
        "cards/003.wav",
        "cards/004.wav",
        "cards/005.wav",
        "librivox/sense_and_sensibility_01_austen_64kb-0870.wav",
        "librivox/sense_and_sensibility_01_austen_64kb-0880.wav",
        "librivox/sense_and_sensibility_01_austen_64kb-0890.wav",
        "librivox/sense_and_sensibility_01_austen_64kb-0920.wav",
        "librivox/sense_and_sensibility_01_austen_64kb-0930.wav",
    ];
    let mut spotter = spotter(&[("go forward", GO_FORWARD_THRESHOLD)], 1.0);
    let mut seconds = 0.0;
    for name in negatives {
        let audio = samples(name);
        seconds += audio.len() as f64 / 16_000.0;
        // One spotter over all clips, as a live stream would run.
        let heard = spotter.detect_all(&audio).unwrap_or_else(|e| panic!("{e}"));
        assert!(heard.is_empty(), "false alarm in {name}: {heard:?}");
    }
    println!(
        "no false alarm in {} clips, {seconds:.1} s of speech",
        negatives.len()
    );
    assert!(seconds > 40.0, "{seconds}");
}

#[test]
fn a_word_said_right_after_a_keyword_is_not_lost_to_the_reset() {
    // "go forward ten meters": the utterance restarts after "go forward", which PocketSphinx
    // confirms 10 frames late, while "ten" is being said.
    let heard = detect(
        &[("go forward", GO_FORWARD_THRESHOLD), ("ten meters", 1e-5)],
        &samples("goforward.raw"),
    );
    println!("{heard:?}");
    assert_eq!(keywords(&heard), ["go forward", "ten meters"], "{heard:?}");
    assert!(heard[1].start_s >= heard[0].t_s - 0.05, "{heard:?}");
    assert!(heard[1].t_s < 2.79, "{heard:?}");
}

#[test]
fn times_stay_on_one_timeline_and_chunking_does_not_matter() {
    let one = samples("goforward.raw");
    let twice: Vec<i16> = one.iter().chain(one.iter()).copied().collect();
    let phrases = [("go forward", GO_FORWARD_THRESHOLD)];
    let whole = detect(&phrases, &twice);
    assert_eq!(keywords(&whole), ["go forward", "go forward"], "{whole:?}");
    let clip_s = one.len() as f64 / 16_000.0;
    let shift = whole[1].t_s - whole[0].t_s;
    assert!((shift - clip_s).abs() < 0.03, "{whole:?} (clip {clip_s} s)");

    // Odd-sized pieces, as a microphone delivers them.
    let mut s = spotter(&phrases, 1.0);
    let mut pieces = Vec::new();
    let mut rest = twice.as_slice();
    let mut size = 97;
    while !rest.is_empty() {
        let (now, later) = rest.split_at(size.min(rest.len()));
        pieces.extend(s.process(now).unwrap_or_else(|e| panic!("{e}")));
        rest = later;
        size = size * 7 % 2000 + 31;
    }
    pieces.extend(s.finish().unwrap_or_else(|e| panic!("{e}")));
    let phrase = |d: &Detection| (d.keyword.clone(), d.start_s, d.t_s);
    assert_eq!(
        pieces.iter().map(phrase).collect::<Vec<_>>(),
        whole.iter().map(phrase).collect::<Vec<_>>()
    );
    // When the spotter is sure depends on how the audio came, by less than one piece.
    for (p, w) in pieces.iter().zip(&whole) {
        assert!(
            (p.confirmed_s - w.confirmed_s).abs() <= 2000.0 / 16_000.0,
            "{p:?} {w:?}"
        );
    }

    // A later clip on the same spotter continues the clock.
    let mut s = spotter(&phrases, 1.0);
    let first = s.detect_all(&one).unwrap_or_else(|e| panic!("{e}"));
    let second = s.detect_all(&one).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        (second[0].t_s - first[0].t_s - clip_s).abs() < 0.03,
        "{first:?} {second:?}"
    );
}

#[test]
fn debounce_drops_a_repeat_within_the_window() {
    let one = samples("goforward.raw");
    let twice: Vec<i16> = one.iter().chain(one.iter()).copied().collect();
    let phrases = [("go forward", GO_FORWARD_THRESHOLD)];
    let heard = |debounce_s: f64| {
        spotter(&phrases, debounce_s)
            .detect_all(&twice)
            .unwrap_or_else(|e| panic!("{e}"))
    };
    // The repeats are 2.79 s apart.
    assert_eq!(heard(0.0).len(), 2);
    assert_eq!(heard(2.5).len(), 2);
    let kept = heard(3.0);
    assert_eq!(kept.len(), 1, "{kept:?}");
    assert!(kept[0].t_s < 2.0, "the first one is kept: {kept:?}");
}

#[test]
fn a_keyword_outside_the_dictionary_is_named() {
    clip("goforward.raw");
    let config = SpotterConfig::new(vec![
        Keyword::new("go forward", 1.0),
        Keyword::new("go gazetoactzz", 1.0),
    ]);
    let err = KeywordSpotter::new(&config).err().expect("unknown word");
    assert!(
        matches!(&err, VoiceError::UnknownWord { word, .. } if word == "gazetoactzz"),
        "{err}"
    );
    let text = err.to_string();
    assert!(
        text.contains("\"gazetoactzz\"") && text.contains("go gazetoactzz"),
        "{text}"
    );
}

#[test]
fn bad_keywords_and_missing_models_are_named() {
    let new = |keywords: Vec<Keyword>, model: &str| {
        let config = SpotterConfig {
            model: model.into(),
            ..SpotterConfig::new(keywords)
        };
        KeywordSpotter::new(&config)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    let model = gaze2act_voice::DEFAULT_MODEL;
    assert!(new(vec![], model).contains("no keywords"));
    assert!(new(vec![Keyword::new("  ", 1.0)], model).contains("empty"));
    assert!(new(vec![Keyword::new("go", 0.0)], model).contains("threshold"));
    assert!(new(vec![Keyword::new("go", f64::NAN)], model).contains("threshold"));
    assert!(new(vec![Keyword::new("a/b", 1.0)], model).contains("'/'"));
    assert!(
        new(
            vec![Keyword::new("go", 1.0), Keyword::new("GO", 2.0)],
            model
        )
        .contains("twice")
    );
    let e = new(vec![Keyword::new("go", 1.0)], "/nonexistent/en-us");
    assert!(
        e.contains("/nonexistent/en-us") && e.contains("setup.sh"),
        "{e}"
    );
}

/// Writes `samples` as a 16-bit WAV with `channels` copies of each sample.
fn write_wav(path: &Path, rate: u32, channels: u16, samples: &[i16]) {
    let spec = hound::WavSpec {
        channels,
        sample_rate: rate,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(path, spec).expect("create wav");
    for &s in samples {
        for _ in 0..channels {
            w.write_sample(s).expect("sample");
        }
    }
    w.finalize().expect("finalize");
}

#[test]
fn wav_files_give_the_same_detection_and_bad_files_named_errors() {
    let raw = samples("goforward.raw");
    let dir = tempfile::tempdir().expect("tempdir");
    let stereo = dir.path().join("goforward-stereo.wav");
    write_wav(&stereo, 16_000, 2, &raw);
    let from_wav = audio::read_audio(&stereo).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(from_wav, raw);
    let heard = detect(&[("go forward", GO_FORWARD_THRESHOLD)], &from_wav);
    assert_eq!(keywords(&heard), ["go forward"]);

    let cd = dir.path().join("goforward-44k.wav");
    write_wav(&cd, 44_100, 1, &raw);
    let err = audio::read_audio(&cd).expect_err("44.1 kHz");
    assert!(
        matches!(err, VoiceError::WrongSampleRate { rate: 44_100, .. }),
        "{err}"
    );

    let bytes = std::fs::read(clip("goforward.raw")).expect("read clip");
    let cut = dir.path().join("cut.raw");
    std::fs::write(&cut, &bytes[..bytes.len() - 1]).expect("write");
    let err = audio::read_audio(&cut).expect_err("odd length");
    assert!(
        matches!(err, VoiceError::OddLength { bytes: 89_159, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("cut.raw"), "{err}");
}
