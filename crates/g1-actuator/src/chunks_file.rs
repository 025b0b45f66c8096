//! Trajectory files for `gaze2act g1 play`: a JSON list of action chunks,
//! `[{"dt": 0.05, "groups": {"left_arm": [[7 radians], …H rows], "right_hand": […]}}, …]`,
//! played back to back, and the [`Timeline`] that streams them to the controller the way a
//! policy would: a fresh chunk every few tens of milliseconds, each starting now.

use std::collections::BTreeMap;
use std::path::Path;

use gaze2act_messages::{ActionChunk, JointGroup, JointLayout};
use serde::Deserialize;

#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a list of {{\"dt\": s, \"groups\": {{name: [[…], …]}}}} chunks: {reason}")]
    Json { path: String, reason: String },
    #[error("{path}: chunk {chunk}: {reason}")]
    Chunk {
        path: String,
        chunk: usize,
        reason: String,
    },
    #[error("{path}: no chunks")]
    Empty { path: String },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ChunkJson {
    dt: f64,
    groups: BTreeMap<String, Vec<Vec<f32>>>,
}

/// Reads a chunks file. Shapes are checked here (every group has the same number of rows,
/// every row of a group the same length, the same groups in every chunk); what the values
/// mean (group names, limits) the controller checks, as for a policy's chunks.
pub fn load(path: &Path) -> Result<Vec<ActionChunk>, FileError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| FileError::Read {
        path: name.clone(),
        source,
    })?;
    parse(&text, &name)
}

pub fn parse(text: &str, origin: &str) -> Result<Vec<ActionChunk>, FileError> {
    let raw: Vec<ChunkJson> = serde_json::from_str(text).map_err(|e| FileError::Json {
        path: origin.to_owned(),
        reason: e.to_string(),
    })?;
    if raw.is_empty() {
        return Err(FileError::Empty {
            path: origin.to_owned(),
        });
    }
    let mut chunks = Vec::with_capacity(raw.len());
    let mut first_groups: Option<Vec<String>> = None;
    for (i, c) in raw.into_iter().enumerate() {
        let bad = |reason: String| FileError::Chunk {
            path: origin.to_owned(),
            chunk: i,
            reason,
        };
        if !(c.dt.is_finite() && c.dt > 0.0) {
            return Err(bad(format!(
                "dt {} must be a positive number of seconds",
                c.dt
            )));
        }
        let names: Vec<String> = c.groups.keys().cloned().collect();
        if names.is_empty() {
            return Err(bad("no groups".into()));
        }
        match &first_groups {
            None => first_groups = Some(names.clone()),
            Some(first) if *first != names => {
                return Err(bad(format!(
                    "groups {names:?} differ from the first chunk's {first:?}"
                )));
            }
            Some(_) => {}
        }
        let horizon = c.groups.values().next().map_or(0, Vec::len);
        let mut groups = Vec::new();
        let mut columns: Vec<Vec<Vec<f32>>> = Vec::new();
        for (name, rows) in c.groups {
            if rows.len() != horizon || horizon == 0 {
                return Err(bad(format!(
                    "group {name} has {} steps, expected {horizon} (the same in every group, at least 1)",
                    rows.len()
                )));
            }
            let dim = rows[0].len();
            if let Some(t) = rows.iter().position(|r| r.len() != dim) {
                return Err(bad(format!(
                    "group {name} step {t} has {} values, step 0 has {dim}",
                    rows[t].len()
                )));
            }
            groups.push(JointGroup { name, dim });
            columns.push(rows);
        }
        let mut values = Vec::new();
        for t in 0..horizon {
            for rows in &columns {
                values.extend_from_slice(&rows[t]);
            }
        }
        chunks.push(with_ranges(JointLayout { groups }, horizon, values, c.dt));
    }
    Ok(chunks)
}

/// A chunk whose `lower`/`upper` are its own per-joint extremes.
fn with_ranges(layout: JointLayout, horizon: usize, values: Vec<f32>, dt: f64) -> ActionChunk {
    let d = layout.dim();
    let mut lower = vec![f32::INFINITY; d];
    let mut upper = vec![f32::NEG_INFINITY; d];
    for row in values.chunks(d.max(1)) {
        for (j, &v) in row.iter().enumerate() {
            lower[j] = lower[j].min(v);
            upper[j] = upper[j].max(v);
        }
    }
    ActionChunk {
        layout,
        horizon,
        values,
        lower,
        upper,
        dt,
        stamp_ns: 0,
    }
}

/// Chunks laid end to end in time: chunk i's step k is at (start of chunk i) + k·dtᵢ, and
/// chunk i+1 starts Hᵢ·dtᵢ after chunk i. Positions between steps are linear.
#[derive(Debug, Clone)]
pub struct Timeline {
    layout: JointLayout,
    times: Vec<f64>,
    rows: Vec<Vec<f32>>,
    end: f64,
}

impl Timeline {
    /// `chunks` as [`parse`] gives them (one layout for all).
    pub fn new(chunks: &[ActionChunk]) -> Option<Self> {
        let layout = chunks.first()?.layout.clone();
        let mut times = Vec::new();
        let mut rows = Vec::new();
        let mut start = 0.0;
        for c in chunks {
            if c.layout != layout {
                return None;
            }
            for t in 0..c.horizon {
                times.push(start + t as f64 * c.dt);
                rows.push(c.step(t)?.to_vec());
            }
            start += c.horizon as f64 * c.dt;
        }
        Some(Self {
            layout,
            times,
            rows,
            end: start,
        })
    }

    /// Seconds from the first step to the end of the last chunk.
    pub fn duration(&self) -> f64 {
        self.end
    }

    fn at(&self, t: f64) -> Vec<f32> {
        let k = self.times.partition_point(|&s| s <= t);
        if k == 0 {
            return self.rows[0].clone();
        }
        if k == self.times.len() {
            return self.rows[k - 1].clone();
        }
        let (t0, t1) = (self.times[k - 1], self.times[k]);
        let a = ((t - t0) / (t1 - t0)) as f32;
        self.rows[k - 1]
            .iter()
            .zip(&self.rows[k])
            .map(|(p, q)| p + a * (q - p))
            .collect()
    }

    /// `horizon` samples `dt` apart from `from` seconds on, as a chunk; `None` once `from` is
    /// past the end. Samples past the end hold the last step.
    pub fn window(&self, from: f64, dt: f64, horizon: usize) -> Option<ActionChunk> {
        if from > self.end || horizon == 0 {
            return None;
        }
        let values: Vec<f32> = (0..horizon)
            .flat_map(|k| self.at((from + k as f64 * dt).min(self.end)))
            .collect();
        Some(with_ranges(self.layout.clone(), horizon, values, dt))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = r#"[
        {"dt": 0.1, "groups": {"left_arm": [[0,0,0,0,0,0,0],[1,1,1,1,1,1,1]]}},
        {"dt": 0.5, "groups": {"left_arm": [[2,2,2,2,2,2,2]]}}
    ]"#;

    #[test]
    fn chunks_play_back_to_back_with_linear_steps() {
        let chunks = parse(TWO, "t").expect("valid");
        assert_eq!(chunks.len(), 2);
        assert_eq!(chunks[0].horizon, 2);
        assert_eq!(chunks[0].layout.dim(), 7);
        let line = Timeline::new(&chunks).expect("one layout");
        assert!((line.duration() - 0.7).abs() < 1e-9);
        let w = line.window(0.05, 0.05, 4).expect("inside");
        // 0.05 → 0.5, 0.10 → 1, 0.15 → 1.5 (towards chunk 1 at 0.2), 0.20 → 2.
        let firsts: Vec<f32> = (0..4).map(|k| w.values[k * 7]).collect();
        for (got, want) in firsts.iter().zip([0.5, 1.0, 1.5, 2.0]) {
            assert!((got - want).abs() < 1e-5, "{firsts:?}");
        }
        let tail = line.window(0.69, 0.05, 3).expect("still inside");
        assert!(tail.values.iter().all(|&v| (v - 2.0).abs() < 1e-6));
        assert!(line.window(0.71, 0.05, 3).is_none());
    }

    #[test]
    fn malformed_files_name_the_chunk_and_group() {
        let e = parse(r#"[{"dt": 0.1, "groups": {"left_arm": [[0,0],[0]]}}]"#, "f")
            .expect_err("ragged");
        assert!(
            e.to_string().contains("chunk 0") && e.to_string().contains("step 1"),
            "{e}"
        );
        let e = parse(
            r#"[{"dt": 0.1, "groups": {"left_arm": [[0]], "right_arm": [[0],[0]]}}]"#,
            "f",
        )
        .expect_err("horizons differ");
        assert!(e.to_string().contains("right_arm"), "{e}");
        let e = parse(r#"[{"dt": 0, "groups": {"left_arm": [[0]]}}]"#, "f").expect_err("dt");
        assert!(e.to_string().contains("dt"), "{e}");
        let e = parse(
            r#"[{"dt": 0.1, "groups": {"left_arm": [[0]]}}, {"dt": 0.1, "groups": {"right_arm": [[0]]}}]"#,
            "f",
        )
        .expect_err("groups change");
        assert!(e.to_string().contains("chunk 1"), "{e}");
        assert!(parse("[]", "f").is_err());
        assert!(parse("{", "f").is_err());
    }
}
