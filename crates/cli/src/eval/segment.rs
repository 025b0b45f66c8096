//! `gaze2act eval segment`: how good the configured segmenter's masks are on a simulated suite's
//! cases, independent of which candidate grounding picks.
//!
//! - robot view: the best IoU of any automatic candidate (and of any whole object) with the
//!   target's ground truth — what grounding can reach "given the right candidate";
//! - ego view: the point-prompted masks at the case's gaze point against the ego ground truth
//!   (the first, finest mask, and the best of them).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use gaze2act_messages::PixelPoint;
use gaze2act_perception::Mask;
use gaze2act_perception::segment::Segmenter;
use serde::Serialize;

use super::cases::{CaseRecord, read_cases};
use crate::ground_cmd::read_rgb;

/// One case's scores.
#[derive(Debug, Serialize)]
pub struct SegmentScore {
    pub case: String,
    pub category: String,
    /// Robot view: best IoU of a candidate / of a whole object with the target.
    pub candidate_iou: Option<f32>,
    pub object_iou: Option<f32>,
    pub candidates: usize,
    /// Ego view: IoU of the first (finest) point-prompted mask, and of the best one.
    pub ego_first_iou: Option<f32>,
    pub ego_best_iou: Option<f32>,
    pub robot_ms: f64,
    pub ego_ms: f64,
    /// Why the case could not be scored.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// A category's (or all cases') summary.
#[derive(Debug, Default, Serialize)]
pub struct SegmentSummary {
    pub cases: usize,
    /// Fraction of cases with a candidate (a whole object) of IoU ≥ 0.5 with the target.
    pub candidate_at_05: f64,
    pub object_at_05: f64,
    pub candidate_iou_median: Option<f32>,
    pub ego_first_iou_median: Option<f32>,
    pub ego_best_iou_median: Option<f32>,
    pub robot_ms_median: Option<f64>,
    pub ego_ms_median: Option<f64>,
    pub errors: usize,
}

#[derive(Debug, Serialize)]
pub struct SegmentReport {
    pub cases_file: String,
    pub segmenter: String,
    pub overall: SegmentSummary,
    pub categories: BTreeMap<String, SegmentSummary>,
    pub scores: Vec<SegmentScore>,
}

fn read_mask(dir: &Path, rel: &str) -> Result<Mask> {
    let path = dir.join(rel);
    let gray = image::open(&path)
        .with_context(|| format!("reading {}", path.display()))?
        .to_luma8();
    Ok(Mask::from_fn(gray.width(), gray.height(), |x, y| {
        gray.get_pixel(x, y).0[0] >= 128
    }))
}

fn best_iou(masks: &[Mask], truth: &Mask) -> Option<f32> {
    masks.iter().map(|m| m.iou(truth)).reduce(f32::max)
}

fn score_case(dir: &Path, case: &CaseRecord, segmenter: &dyn Segmenter) -> Result<SegmentScore> {
    let mut score = SegmentScore {
        case: case.case.clone(),
        category: case.category.clone(),
        candidate_iou: None,
        object_iou: None,
        candidates: 0,
        ego_first_iou: None,
        ego_best_iou: None,
        robot_ms: 0.0,
        ego_ms: 0.0,
        error: None,
    };
    if let Some(gt) = &case.gt_mask {
        let truth = read_mask(dir, gt)?;
        let robot = read_rgb(&dir.join(&case.robot), "robot")?;
        let started = Instant::now();
        let found = segmenter.automatic(&robot)?;
        score.robot_ms = started.elapsed().as_secs_f64() * 1e3;
        score.candidates = found.candidates.len();
        score.candidate_iou = Some(best_iou(&found.candidates, &truth).unwrap_or(0.0));
        score.object_iou = Some(best_iou(&found.objects, &truth).unwrap_or(0.0));
    }
    if let Some(gt) = &case.gt_ego_mask {
        let truth = read_mask(dir, gt)?;
        let ego = read_rgb(&dir.join(&case.ego), "ego")?;
        let started = Instant::now();
        let masks = segmenter.at_point(&ego, PixelPoint::new(case.gaze[0], case.gaze[1]))?;
        score.ego_ms = started.elapsed().as_secs_f64() * 1e3;
        score.ego_first_iou = Some(masks.first().map_or(0.0, |m| m.iou(&truth)));
        score.ego_best_iou = Some(best_iou(&masks, &truth).unwrap_or(0.0));
    }
    Ok(score)
}

fn median<T: Copy + PartialOrd>(mut v: Vec<T>) -> Option<T> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    Some(v[v.len() / 2])
}

fn summarise(scores: &[&SegmentScore]) -> SegmentSummary {
    let scored: Vec<&&SegmentScore> = scores.iter().filter(|s| s.error.is_none()).collect();
    let fraction = |f: fn(&SegmentScore) -> Option<f32>| {
        let v: Vec<f32> = scored.iter().filter_map(|s| f(s)).collect();
        if v.is_empty() {
            0.0
        } else {
            v.iter().filter(|&&i| i >= 0.5).count() as f64 / v.len() as f64
        }
    };
    let col = |f: fn(&SegmentScore) -> Option<f32>| scored.iter().filter_map(|s| f(s)).collect();
    SegmentSummary {
        cases: scores.len(),
        candidate_at_05: fraction(|s| s.candidate_iou),
        object_at_05: fraction(|s| s.object_iou),
        candidate_iou_median: median(col(|s| s.candidate_iou)),
        ego_first_iou_median: median(col(|s| s.ego_first_iou)),
        ego_best_iou_median: median(col(|s| s.ego_best_iou)),
        robot_ms_median: median(
            scored
                .iter()
                .filter(|s| s.candidate_iou.is_some())
                .map(|s| s.robot_ms)
                .collect(),
        ),
        ego_ms_median: median(
            scored
                .iter()
                .filter(|s| s.ego_first_iou.is_some())
                .map(|s| s.ego_ms)
                .collect(),
        ),
        errors: scores.len() - scored.len(),
    }
}

/// Scores every case of `cases_file`; a case that fails is reported with its error (the others
/// go on).
pub fn score_segmenter(cases_file: &Path, segmenter: &dyn Segmenter) -> Result<SegmentReport> {
    let cases = read_cases(cases_file)?;
    let dir = cases_file.parent().unwrap_or(Path::new("."));
    let mut scores = Vec::with_capacity(cases.len());
    for (i, case) in cases.iter().enumerate() {
        let score = score_case(dir, case, segmenter).unwrap_or_else(|e| SegmentScore {
            case: case.case.clone(),
            category: case.category.clone(),
            candidate_iou: None,
            object_iou: None,
            candidates: 0,
            ego_first_iou: None,
            ego_best_iou: None,
            robot_ms: 0.0,
            ego_ms: 0.0,
            error: Some(format!("{e:#}")),
        });
        let f = |v: Option<f32>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.3}"));
        eprintln!(
            "[{}/{}] {}: candidate IoU {}, object IoU {}, ego IoU {}{}",
            i + 1,
            cases.len(),
            score.case,
            f(score.candidate_iou),
            f(score.object_iou),
            f(score.ego_first_iou),
            score
                .error
                .as_deref()
                .map(|e| format!(" ({e})"))
                .unwrap_or_default()
        );
        scores.push(score);
    }
    let all: Vec<&SegmentScore> = scores.iter().collect();
    let mut categories = BTreeMap::new();
    for s in &scores {
        categories
            .entry(s.category.clone())
            .or_insert_with(Vec::new)
            .push(s);
    }
    Ok(SegmentReport {
        cases_file: cases_file.display().to_string(),
        segmenter: segmenter.name().to_owned(),
        overall: summarise(&all),
        categories: categories
            .into_iter()
            .map(|(k, v)| (k, summarise(&v)))
            .collect(),
        scores,
    })
}

pub fn render_table(report: &SegmentReport) -> String {
    let fmt = |v: Option<f32>| v.map_or("-".to_owned(), |v| format!("{v:.2}"));
    let mut out = format!(
        "segmenter {} on {}\n{:<34} {:>5} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
        report.segmenter,
        report.cases_file,
        "category",
        "cases",
        "cand≥0.5",
        "obj≥0.5",
        "cand med",
        "ego first",
        "ego best",
        "robot ms"
    );
    let mut line = |name: &str, s: &SegmentSummary| {
        out += &format!(
            "{:<34} {:>5} {:>9.3} {:>9.3} {:>9} {:>9} {:>9} {:>9}\n",
            name,
            s.cases,
            s.candidate_at_05,
            s.object_at_05,
            fmt(s.candidate_iou_median),
            fmt(s.ego_first_iou_median),
            fmt(s.ego_best_iou_median),
            s.robot_ms_median
                .map_or("-".to_owned(), |v| format!("{v:.0}"))
        );
    };
    for (k, s) in &report.categories {
        line(k, s);
    }
    line("ALL", &report.overall);
    out
}
