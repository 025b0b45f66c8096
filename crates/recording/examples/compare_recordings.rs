//! Compares the dora messages of two recordings topic by topic, in order within each topic
//! (dora keeps the order of each output, not across outputs): parameters and payload (Arrow
//! data and the re-encoded IPC bytes). `cargo run --release -p gaze2act-recording --example
//! compare_recordings -- A.mcap B.mcap`. Exit status 1 on any difference.

use gaze2act_recording::{RecordingReader, encode_payload, parameters_to_json};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (a, b) = match (args.next(), args.next()) {
        (Some(a), Some(b)) => (a, b),
        _ => return Err("usage: compare_recordings A.mcap B.mcap".into()),
    };
    let (ma, da) = RecordingReader::open(&a)?.read_all()?;
    let (mb, db) = RecordingReader::open(&b)?.read_all()?;
    println!(
        "{a}: {} messages, damage {da:?}\n{b}: {} messages, damage {db:?}",
        ma.len(),
        mb.len()
    );
    let by_topic = |m: &[gaze2act_recording::RecordedMessage]| {
        let mut map: std::collections::BTreeMap<String, Vec<gaze2act_recording::RecordedMessage>> =
            Default::default();
        for msg in m {
            map.entry(msg.topic.clone()).or_default().push(msg.clone());
        }
        map
    };
    let (ta, tb) = (by_topic(&ma), by_topic(&mb));
    let mut differences = 0usize;
    for (topic, xs) in &ta {
        let ys = tb.get(topic).map_or(&[][..], Vec::as_slice);
        let mut bad = usize::from(xs.len() != ys.len());
        for (i, (x, y)) in xs.iter().zip(ys).enumerate() {
            let same_params =
                parameters_to_json(&x.parameters)? == parameters_to_json(&y.parameters)?;
            let same_data = x.array.to_data() == y.array.to_data();
            let same_bytes = encode_payload(&x.array, &x.parameters)?
                == encode_payload(&y.array, &y.parameters)?;
            if !(same_params && same_data && same_bytes) {
                bad += 1;
                if bad <= 3 {
                    println!(
                        "{topic} #{i}: parameters {same_params} data {same_data} ipc-bytes {same_bytes}"
                    );
                }
            }
        }
        println!(
            "{topic}: {} vs {} messages, {bad} differences",
            xs.len(),
            ys.len()
        );
        differences += bad;
    }
    differences += tb.keys().filter(|t| !ta.contains_key(*t)).count();
    // Relative timing: d = log time in B − log time in A per message (same topic and index);
    // a constant d is a pure shift, its spread is the timing error.
    let mut d: Vec<i64> = Vec::new();
    let mut worst: Vec<(i64, &str, usize, u64)> = Vec::new();
    for (topic, xs) in &ta {
        for (i, (x, y)) in xs
            .iter()
            .zip(tb.get(topic).map_or(&[][..], Vec::as_slice))
            .enumerate()
        {
            d.push(y.log_time_ns as i64 - x.log_time_ns as i64);
            worst.push((d[d.len() - 1], topic, i, x.log_time_ns));
        }
    }
    d.sort_unstable();
    if std::env::var_os("SHOW_WORST").is_some() {
        let t0 = ma.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
        let shift = d.get(d.len() / 2).copied().unwrap_or(0);
        worst.sort_by_key(|w| -(w.0 - shift).abs());
        for (v, topic, i, t) in worst.iter().take(12) {
            println!(
                "  {topic} #{i} at {:.3} s: {:+.3} ms",
                (t - t0) as f64 / 1e9,
                (v - shift) as f64 / 1e6
            );
        }
    }
    if let Some(&shift) = d.get(d.len() / 2) {
        let mut errs: Vec<i64> = d.iter().map(|v| (v - shift).abs()).collect();
        errs.sort_unstable();
        println!(
            "timing error vs the recorded schedule (after the median shift): median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
            errs[errs.len() / 2] as f64 / 1e6,
            errs[(errs.len() * 99 / 100).min(errs.len() - 1)] as f64 / 1e6,
            errs[errs.len() - 1] as f64 / 1e6
        );
    }
    // Transport delay in B: receive (log) time minus dora send (publish) time.
    let mut delay: Vec<(i64, String, u32)> = mb
        .iter()
        .map(|m| {
            (
                m.log_time_ns as i64 - m.publish_time_ns as i64,
                m.topic.clone(),
                m.sequence,
            )
        })
        .collect();
    delay.sort();
    if let (Some(med), Some(max)) = (delay.get(delay.len() / 2), delay.last()) {
        println!(
            "{b}: receive − send time: median {:.3} ms, max {:.3} ms ({} #{})",
            med.0 as f64 / 1e6,
            max.0 as f64 / 1e6,
            max.1,
            max.2
        );
    }
    if differences == 0 {
        println!(
            "identical: {} messages, topics, parameters and payload bytes",
            ma.len()
        );
        Ok(())
    } else {
        println!("{differences} differences");
        std::process::exit(1)
    }
}
