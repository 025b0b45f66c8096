//! Writing and reading back a finished recording.

mod common;

use common::{TestResult, same, samples, write};
use gaze2act_messages::{Image, Message, Parameter};
use gaze2act_recording::{
    Compression, FoxgloveOutcome, MessageRecord, RecordingReader, WriterOptions, summarize,
};

#[test]
fn every_message_comes_back_exactly_with_each_compression() -> TestResult {
    let dir = tempfile::tempdir()?;
    let samples = samples(20);
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let path = dir.path().join(format!("{compression:?}.mcap"));
        let times = write(
            &path,
            WriterOptions::new()
                .compression(compression)
                .chunk_size(2048),
            &samples,
        )?;
        let reader = RecordingReader::open(&path)?;
        let (messages, damage) = reader.read_all()?;
        assert_eq!(damage, None);
        assert_eq!(messages.len(), samples.len());
        for (i, (sample, msg)) in samples.iter().zip(&messages).enumerate() {
            assert!(same(sample, msg), "message {i} differs: {msg:?}");
            assert_eq!(msg.log_time_ns, times[i]);
            assert_eq!(msg.publish_time_ns, times[i] - 1_000);
            assert_eq!(msg.sequence as usize, i / 4, "per-channel sequence");
        }
    }
    Ok(())
}

#[test]
fn summary_counts_topics_rates_and_foxglove_mirrors() -> TestResult {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("r.mcap");
    write(&path, WriterOptions::new(), &samples(11))?;
    let info = summarize(&path)?;
    assert!(info.complete && info.damage.is_none());
    let gaze = info.topic("gaze").ok_or("no gaze topic")?;
    assert_eq!(gaze.count, 11);
    assert_eq!(gaze.data_types, vec!["Float32".to_owned()]);
    assert_eq!(gaze.sources, vec!["aria-capture/gaze".to_owned()]);
    // 4 topics written in turn 10 ms apart: each topic every 40 ms = 25 Hz.
    let rate = gaze.rate_hz().ok_or("no rate")?;
    assert!((rate - 25.0).abs() < 1e-6, "{rate}");
    let mirror = info
        .topic("robot_image/foxglove")
        .ok_or("no foxglove mirror")?;
    assert_eq!(mirror.count, 11);
    assert_eq!(mirror.data_types, vec!["foxglove.RawImage".to_owned()]);
    assert!((info.duration_s() - 0.43).abs() < 1e-9);
    let text = info.to_string();
    assert!(
        text.contains("complete") && text.contains("robot_image/foxglove"),
        "{text}"
    );
    Ok(())
}

#[test]
fn jpeg_frames_get_a_compressed_image_mirror_and_bad_frames_are_still_recorded() -> TestResult {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("r.mcap");
    let mut writer = WriterOptions::new().create(&path)?;
    let rgb: Vec<u8> = (0..16 * 8 * 3).map(|v| v as u8).collect();
    let jpeg = Image::jpeg_from_rgb8(16, 8, &rgb, 90, "aria/rgb", 5, 0)?.encode()?;
    let outcome = writer.write(&MessageRecord {
        topic: "ego_image",
        source: "aria-capture/image",
        log_time_ns: 10,
        publish_time_ns: 9,
        parameters: &jpeg.parameters,
        array: jpeg.array.as_ref(),
    })?;
    assert!(matches!(outcome, FoxgloveOutcome::Written), "{outcome:?}");
    let mut bad = jpeg.parameters.clone();
    bad.insert("width".to_owned(), Parameter::String("sixteen".to_owned()));
    let outcome = writer.write(&MessageRecord {
        topic: "ego_image",
        source: "aria-capture/image",
        log_time_ns: 20,
        publish_time_ns: 19,
        parameters: &bad,
        array: jpeg.array.as_ref(),
    })?;
    let FoxgloveOutcome::Skipped(reason) = outcome else {
        return Err(format!("expected a skipped mirror, got {outcome:?}").into());
    };
    let reason = reason.to_string();
    assert!(
        reason.contains("ego_image") && reason.contains("width"),
        "{reason}"
    );
    writer.finish()?;

    let info = summarize(&path)?;
    assert_eq!(info.topic("ego_image").map(|t| t.count), Some(2));
    let mirror = info.topic("ego_image/foxglove").ok_or("no mirror")?;
    assert_eq!(
        (mirror.count, mirror.data_types[0].as_str()),
        (1, "foxglove.CompressedImage")
    );
    let (messages, _) = RecordingReader::open(&path)?.read_all()?;
    assert_eq!(messages[1].parameters, bad);
    Ok(())
}
