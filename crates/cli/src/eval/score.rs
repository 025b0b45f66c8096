//! Scores what `gaze2act ground --batch` wrote for a cases file (configs/eval/README.md defines
//! the metrics). Every problem with one case's files is recorded for that case, never fatal.

use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;
use serde_json::Value;

use super::cases::CaseRecord;
use super::masks::BinaryMask;

/// IoU at or above which a predicted mask counts as the intended object.
pub const INTENT_IOU: f64 = 0.5;

/// Point error at or below which a predicted point counts as correct (`within_5px`), pixels.
pub const POINT_HIT_PX: f64 = 5.0;

/// How one case came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// `ground` answered.
    Answered,
    /// `ground` answered `ambiguous: true` (a miss, counted separately).
    Abstained,
    /// Its output (or the case's ground truth) is missing or unreadable (a miss).
    Failed,
}

/// The score of one case.
#[derive(Debug, Clone, Serialize)]
pub struct CaseScore {
    pub case: String,
    pub category: String,
    pub outcome: Outcome,
    /// Why the case failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
    /// IoU of the predicted mask with `gt_mask` (0 for abstained or failed cases).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iou: Option<f64>,
    /// IoU ≥ 0.5 (cases with `gt_mask`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub intent_hit: Option<bool>,
    /// Predicted point inside `gt_part_mask` (cases with one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub part_hit: Option<bool>,
    /// Predicted point (`p_t`) inside `gt_mask`, on the gazed object (cases with one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point_on_object: Option<bool>,
    /// Distance from the predicted point to `gt_point`, pixels (answered cases with both).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point_error_px: Option<f64>,
    /// The same, also for a point given with `ambiguous: true`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point_error_any_px: Option<f64>,
    /// The predicted point.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub margin: Option<f64>,
}

/// `hits` out of `of`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ratio {
    pub hits: usize,
    pub of: usize,
    pub accuracy: f64,
}

/// Point-error statistics over the cases with a predicted point and a `gt_point`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PointStats {
    /// Cases with a `gt_point` and a predicted point.
    pub n: usize,
    /// Cases with a `gt_point` but no predicted point (failed, abstained or `point: null`).
    pub missing: usize,
    pub median: Option<f64>,
    pub p90: Option<f64>,
    pub mean: Option<f64>,
    /// Errors ≤ [`POINT_HIT_PX`] out of all cases with a `gt_point` (no predicted point: a miss).
    pub within_5px: Option<Ratio>,
}

/// Aggregates of a set of cases.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub cases: usize,
    /// Intent accuracy over the cases with `gt_mask`.
    pub intent: Option<Ratio>,
    /// Mean IoU over the cases with `gt_mask` (misses count 0).
    pub mean_iou: Option<f64>,
    pub abstained: usize,
    /// `p_t` on the gazed object, over the cases with `gt_mask` (abstained or failed: a miss).
    pub point_on_object: Option<Ratio>,
    /// Answered (not abstained) cases with `gt_mask` whose mask is not the gazed object's: a
    /// confident wrong choice, which the robot would act on.
    pub wrong: Option<Ratio>,
    /// Part accuracy over the cases with `gt_part_mask`.
    pub part: Option<Ratio>,
    /// Point error over the cases with `gt_point` (answered cases' points).
    pub point_error_px: Option<PointStats>,
    /// Point error counting also the points of abstained (`ambiguous: true`) answers: the fine
    /// matching's accuracy regardless of the abstention decision.
    pub point_error_px_any: Option<PointStats>,
    pub failures: usize,
}

/// A category's summary.
#[derive(Debug, Clone, Serialize)]
pub struct CategorySummary {
    pub category: String,
    #[serde(flatten)]
    pub summary: Summary,
}

/// A named failure.
#[derive(Debug, Clone, Serialize)]
pub struct Failure {
    pub case: String,
    pub reason: String,
}

/// The whole report (`--json` prints it).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub cases_file: String,
    pub overall: Summary,
    pub categories: Vec<CategorySummary>,
    pub failures: Vec<Failure>,
    pub cases: Vec<CaseScore>,
}

/// Scores every case of `cases_file`.
pub fn score_file(cases_file: &Path) -> Result<Report> {
    let cases = super::cases::read_cases(cases_file)?;
    let dir = cases_file.parent().unwrap_or(Path::new("."));
    let scores: Vec<CaseScore> = cases.iter().map(|c| score_case(dir, c)).collect();
    Ok(report(cases_file.display().to_string(), &cases, scores))
}

fn report(cases_file: String, cases: &[CaseRecord], scores: Vec<CaseScore>) -> Report {
    let mut categories: Vec<String> = Vec::new();
    for c in cases {
        if !categories.contains(&c.category) {
            categories.push(c.category.clone());
        }
    }
    let pairs: Vec<(&CaseRecord, &CaseScore)> = cases.iter().zip(&scores).collect();
    let categories = categories
        .into_iter()
        .map(|category| {
            let subset: Vec<_> = pairs
                .iter()
                .copied()
                .filter(|(c, _)| c.category == category)
                .collect();
            CategorySummary {
                category,
                summary: summarise(&subset),
            }
        })
        .collect();
    let failures = scores
        .iter()
        .filter_map(|s| {
            s.failure.as_ref().map(|reason| Failure {
                case: s.case.clone(),
                reason: reason.clone(),
            })
        })
        .collect();
    Report {
        cases_file,
        overall: summarise(&pairs),
        categories,
        failures,
        cases: scores,
    }
}

fn ratio(hits: usize, of: usize) -> Option<Ratio> {
    (of > 0).then(|| Ratio {
        hits,
        of,
        accuracy: hits as f64 / of as f64,
    })
}

fn summarise(pairs: &[(&CaseRecord, &CaseScore)]) -> Summary {
    let with_mask: Vec<&CaseScore> = pairs
        .iter()
        .filter(|(c, _)| c.gt_mask.is_some())
        .map(|(_, s)| *s)
        .collect();
    let intent_hits = with_mask
        .iter()
        .filter(|s| s.intent_hit == Some(true))
        .count();
    let mean_iou = (!with_mask.is_empty()).then(|| {
        with_mask.iter().map(|s| s.iou.unwrap_or(0.0)).sum::<f64>() / with_mask.len() as f64
    });
    let with_part: Vec<&CaseScore> = pairs
        .iter()
        .filter(|(c, _)| c.gt_part_mask.is_some())
        .map(|(_, s)| *s)
        .collect();
    let part_hits = with_part
        .iter()
        .filter(|s| s.part_hit == Some(true))
        .count();
    let with_point: Vec<&CaseScore> = pairs
        .iter()
        .filter(|(c, _)| c.gt_point.is_some())
        .map(|(_, s)| *s)
        .collect();
    let stats =
        |errors: Vec<f64>| (!with_point.is_empty()).then(|| point_stats(&errors, with_point.len()));
    let point_error_px = stats(with_point.iter().filter_map(|s| s.point_error_px).collect());
    let point_error_px_any = stats(
        with_point
            .iter()
            .filter_map(|s| s.point_error_any_px)
            .collect(),
    );
    let on_object = with_mask
        .iter()
        .filter(|s| s.point_on_object == Some(true))
        .count();
    let wrong = with_mask
        .iter()
        .filter(|s| s.outcome == Outcome::Answered && s.intent_hit == Some(false))
        .count();
    Summary {
        cases: pairs.len(),
        intent: ratio(intent_hits, with_mask.len()),
        point_on_object: ratio(on_object, with_mask.len()),
        wrong: ratio(wrong, with_mask.len()),
        mean_iou,
        abstained: pairs
            .iter()
            .filter(|(_, s)| s.outcome == Outcome::Abstained)
            .count(),
        part: ratio(part_hits, with_part.len()),
        point_error_px,
        point_error_px_any,
        failures: pairs
            .iter()
            .filter(|(_, s)| s.outcome == Outcome::Failed)
            .count(),
    }
}

/// Median (mean of the middle two for even counts), p90 (nearest rank: the ⌈0.9 n⌉-th smallest),
/// mean of `errors` and the fraction of the `total` cases with a ground-truth point whose error is
/// at most [`POINT_HIT_PX`].
pub fn point_stats(errors: &[f64], total: usize) -> PointStats {
    let mut sorted: Vec<f64> = errors.iter().copied().filter(|e| e.is_finite()).collect();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let median = (n > 0).then(|| {
        if n % 2 == 1 {
            sorted[n / 2]
        } else {
            0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
        }
    });
    let p90 = (n > 0).then(|| sorted[((0.9 * n as f64).ceil() as usize).clamp(1, n) - 1]);
    let mean = (n > 0).then(|| sorted.iter().sum::<f64>() / n as f64);
    let within = sorted.iter().filter(|&&e| e <= POINT_HIT_PX).count();
    PointStats {
        n,
        missing: total.saturating_sub(n),
        median,
        p90,
        mean,
        within_5px: ratio(within, total.max(n)),
    }
}

/// An `[x, y]` pair of finite numbers; `Ok(None)` for null or absent; `Err` for anything else.
fn parse_point(value: Option<&Value>) -> Result<Option<[f64; 2]>, String> {
    match value {
        None | Some(Value::Null) => Ok(None),
        Some(Value::Array(items)) if items.len() == 2 => {
            let x = items[0].as_f64();
            let y = items[1].as_f64();
            match (x, y) {
                (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Ok(Some([x, y])),
                _ => Err(format!("`point` is not two finite numbers: {value:?}")),
            }
        }
        Some(other) => Err(format!("`point` is not [x, y]: {other}")),
    }
}

/// Scores one case; never fails (problems become [`Outcome::Failed`]).
pub fn score_case(dir: &Path, case: &CaseRecord) -> CaseScore {
    let mut score = CaseScore {
        case: case.case.clone(),
        category: case.category.clone(),
        outcome: Outcome::Failed,
        failure: None,
        iou: case.gt_mask.as_ref().map(|_| 0.0),
        intent_hit: case.gt_mask.as_ref().map(|_| false),
        part_hit: case.gt_part_mask.as_ref().map(|_| false),
        point_on_object: case.gt_mask.as_ref().map(|_| false),
        point_error_px: None,
        point_error_any_px: None,
        point: None,
        score: None,
        margin: None,
    };
    if let Err(reason) = score_answer(dir, case, &mut score) {
        score.outcome = Outcome::Failed;
        score.failure = Some(reason);
    }
    score
}

fn score_answer(dir: &Path, case: &CaseRecord, score: &mut CaseScore) -> Result<(), String> {
    let out_json = dir.join(&case.out_json);
    let text = match std::fs::read_to_string(&out_json) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(format!("missing out_json {}", case.out_json));
        }
        Err(e) => return Err(format!("cannot read out_json {}: {e}", case.out_json)),
    };
    let answer: Value = serde_json::from_str(&text)
        .map_err(|e| format!("out_json {} is not JSON: {e}", case.out_json))?;
    let object = answer
        .as_object()
        .ok_or_else(|| format!("out_json {} is not a JSON object", case.out_json))?;
    if let Some(error) = object.get("error").filter(|e| !e.is_null()) {
        let error = error
            .as_str()
            .map_or_else(|| error.to_string(), str::to_owned);
        return Err(format!("ground refused: {error}"));
    }
    score.score = object.get("score").and_then(Value::as_f64);
    score.margin = object.get("margin").and_then(Value::as_f64);
    if object.get("ambiguous").and_then(Value::as_bool) == Some(true) {
        score.outcome = Outcome::Abstained;
        // An abstention is a miss; a point it still gave is kept for `point_error_px_any`.
        score.point = parse_point(object.get("point")).ok().flatten();
        if let (Some(gt), Some(p)) = (case.gt_point, score.point) {
            score.point_error_any_px = Some((p[0] - gt[0]).hypot(p[1] - gt[1]));
        }
        return Ok(());
    }
    let point =
        parse_point(object.get("point")).map_err(|e| format!("out_json {}: {e}", case.out_json))?;
    score.point = point;

    if let Some(gt_mask) = &case.gt_mask {
        let gt = BinaryMask::load_png(&dir.join(gt_mask))
            .map_err(|e| format!("ground truth unreadable: {e:#}"))?;
        let out_mask = dir.join(&case.out_mask);
        if !out_mask.exists() {
            return Err(format!("missing out_mask {}", case.out_mask));
        }
        let predicted = BinaryMask::load_png(&out_mask)
            .map_err(|e| format!("out_mask {} unreadable: {e:#}", case.out_mask))?;
        let iou = predicted
            .iou(&gt)
            .map_err(|e| format!("out_mask {}: {e:#}", case.out_mask))?;
        score.iou = Some(iou);
        score.intent_hit = Some(iou >= INTENT_IOU);
        score.point_on_object = Some(point.is_some_and(|p| gt.contains_point(p)));
    }
    if let Some(gt_part) = &case.gt_part_mask {
        let gt = BinaryMask::load_png(&dir.join(gt_part))
            .map_err(|e| format!("ground truth unreadable: {e:#}"))?;
        score.part_hit = Some(point.is_some_and(|p| gt.contains_point(p)));
    }
    if let (Some(gt), Some(p)) = (case.gt_point, point) {
        let error = (p[0] - gt[0]).hypot(p[1] - gt[1]);
        score.point_error_px = Some(error);
        score.point_error_any_px = Some(error);
    }
    score.outcome = Outcome::Answered;
    Ok(())
}

/// An overall metric an accuracy bound applies to (`eval score --min/--max`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    Intent,
    PointOnObject,
    Wrong,
    Part,
    Within5px,
    MedianPx,
}

const METRICS: [(&str, Metric); 6] = [
    ("intent", Metric::Intent),
    ("point_on_object", Metric::PointOnObject),
    ("wrong", Metric::Wrong),
    ("part", Metric::Part),
    ("within_5px", Metric::Within5px),
    ("median_px", Metric::MedianPx),
];

/// `METRIC=VALUE`.
pub fn parse_bound(s: &str) -> Result<(Metric, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}`: expected METRIC=VALUE"))?;
    let metric = METRICS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, m)| *m)
        .ok_or_else(|| {
            let names: Vec<&str> = METRICS.iter().map(|(n, _)| *n).collect();
            format!("unknown metric `{name}`: use one of {}", names.join(", "))
        })?;
    let value: f64 = value
        .parse()
        .map_err(|e| format!("`{value}` is not a number: {e}"))?;
    Ok((metric, value))
}

fn metric_value(s: &Summary, metric: Metric) -> Option<f64> {
    let acc = |r: Option<Ratio>| r.map(|r| r.accuracy);
    match metric {
        Metric::Intent => acc(s.intent),
        Metric::PointOnObject => acc(s.point_on_object),
        Metric::Wrong => acc(s.wrong),
        Metric::Part => acc(s.part),
        Metric::Within5px => acc(s.point_error_px.and_then(|p| p.within_5px)),
        Metric::MedianPx => s.point_error_px.and_then(|p| p.median),
    }
}

/// The bounds `summary` breaks, each named with its value; a bound on a metric the cases have
/// no ground truth for is broken too (the gate would otherwise pass on the wrong suite).
pub fn check_bounds(
    summary: &Summary,
    min: &[(Metric, f64)],
    max: &[(Metric, f64)],
) -> Vec<String> {
    let name = |m: Metric| {
        METRICS
            .iter()
            .find(|(_, x)| *x == m)
            .map_or("?", |(n, _)| *n)
    };
    let mut out = Vec::new();
    for (bounds, is_min) in [(min, true), (max, false)] {
        for &(metric, bound) in bounds {
            match metric_value(summary, metric) {
                None => out.push(format!(
                    "{}: no ground truth for it in these cases",
                    name(metric)
                )),
                Some(v) if (is_min && v < bound) || (!is_min && v > bound) => out.push(format!(
                    "{} = {v:.4}, {} {bound}",
                    name(metric),
                    if is_min {
                        "below the minimum"
                    } else {
                        "above the maximum"
                    }
                )),
                Some(_) => {}
            }
        }
    }
    out
}

/// The human-readable table.
pub fn render_table(report: &Report) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(out, "cases: {}", report.cases_file);
    let width = report
        .categories
        .iter()
        .map(|c| c.category.len())
        .max()
        .unwrap_or(0)
        .max("category".len());
    let _ = writeln!(
        out,
        "{:<width$} {:>5}  {:>14}  {:>14}  {:>14}  {:>8}  {:>8}  {:>14}  {:>32}  {:>14}  {:>8}",
        "category",
        "cases",
        "intent acc",
        "p_t on object",
        "wrong",
        "abstain",
        "mean IoU",
        "part acc",
        "point err px med/p90/mean",
        "err <= 5 px",
        "failures"
    );
    let ratio = |r: Option<Ratio>| {
        r.map_or_else(
            || "-".to_owned(),
            |r| format!("{}/{} {:5.1}%", r.hits, r.of, 100.0 * r.accuracy),
        )
    };
    let opt = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.1}"));
    let row = |out: &mut String, name: &str, s: &Summary| {
        let points = s.point_error_px.map_or_else(
            || "-".to_owned(),
            |p| {
                format!(
                    "{}/{}/{} (n={}{})",
                    opt(p.median),
                    opt(p.p90),
                    opt(p.mean),
                    p.n,
                    if p.missing > 0 {
                        format!(", {} none", p.missing)
                    } else {
                        String::new()
                    }
                )
            },
        );
        let _ = writeln!(
            out,
            "{:<width$} {:>5}  {:>14}  {:>14}  {:>14}  {:>8}  {:>8}  {:>14}  {:>32}  {:>14}  {:>8}",
            name,
            s.cases,
            ratio(s.intent),
            ratio(s.point_on_object),
            ratio(s.wrong),
            s.abstained,
            s.mean_iou
                .map_or_else(|| "-".to_owned(), |v| format!("{v:.3}")),
            ratio(s.part),
            points,
            ratio(s.point_error_px.and_then(|p| p.within_5px)),
            s.failures
        );
    };
    for c in &report.categories {
        row(&mut out, &c.category, &c.summary);
    }
    row(&mut out, "overall", &report.overall);
    if !report.failures.is_empty() {
        let _ = writeln!(out, "failures:");
        for f in &report.failures {
            let _ = writeln!(out, "  {}: {}", f.case, f.reason);
        }
    }
    out
}

/// Prints the report.
pub fn print_report(report: &Report, json: bool) -> Result<()> {
    if json {
        println!(
            "{}",
            serde_json::to_string(report).context("serialising the report")?
        );
    } else {
        print!("{}", render_table(report));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::cases::write_cases;

    /// A 4×4 world: the target is the left half, the distractor the right half.
    fn mask(cols: std::ops::Range<u32>) -> BinaryMask {
        let data = (0..16).map(|i| cols.contains(&(i % 4))).collect();
        BinaryMask::new(4, 4, data).expect("mask")
    }

    fn case(name: &str) -> CaseRecord {
        CaseRecord {
            case: name.to_owned(),
            category: "cat".to_owned(),
            suite: "t".to_owned(),
            ego: "ego.png".to_owned(),
            gaze: [1.0, 1.0],
            robot: "robot.png".to_owned(),
            out_json: format!("pred/{name}.json"),
            out_mask: format!("pred/{name}_mask.png"),
            gt_mask: Some("gt.png".to_owned()),
            gt_part_mask: Some("gt_part.png".to_owned()),
            gt_point: None,
            gt_ego_mask: None,
            target: None,
            target_part: None,
            distractors: Vec::new(),
            ego_camera: None,
            robot_camera: None,
            ego_size: None,
            gt_pixels: None,
            gt_ego_pixels: None,
            gt_part_pixels: None,
            gt_ego_part_pixels: None,
            homography: None,
        }
    }

    struct Fixture {
        dir: tempfile::TempDir,
    }

    impl Fixture {
        fn new() -> Self {
            let dir = tempfile::tempdir().expect("tempdir");
            std::fs::create_dir(dir.path().join("pred")).expect("pred dir");
            mask(0..2).save_png(&dir.path().join("gt.png")).expect("gt");
            // the part: the top-left pixel column of the target
            let part = BinaryMask::new(4, 4, (0..16).map(|i| i % 4 == 0).collect()).expect("part");
            part.save_png(&dir.path().join("gt_part.png"))
                .expect("gt part");
            Self { dir }
        }

        fn answer(&self, name: &str, json: &str, predicted: Option<&BinaryMask>) {
            let pred = self.dir.path().join("pred");
            std::fs::write(pred.join(format!("{name}.json")), json).expect("json");
            if let Some(m) = predicted {
                m.save_png(&pred.join(format!("{name}_mask.png")))
                    .expect("mask");
            }
        }

        fn score(&self, name: &str) -> CaseScore {
            score_case(self.dir.path(), &case(name))
        }
    }

    const ANSWER: &str = r#"{"point":[0.5,2.5],"point_in_mask":true,"bbox":[0,0,2,4],"score":0.9,"margin":0.2,"ambiguous":false}"#;

    #[test]
    fn perfect_answer_hits_intent_and_part() {
        let f = Fixture::new();
        f.answer("a", ANSWER, Some(&mask(0..2)));
        let s = f.score("a");
        assert_eq!(s.outcome, Outcome::Answered);
        assert_eq!(s.iou, Some(1.0));
        assert_eq!(s.intent_hit, Some(true));
        assert_eq!(s.part_hit, Some(true));
        assert_eq!(s.score, Some(0.9));
    }

    #[test]
    fn iou_threshold_and_point_outside_part() {
        let f = Fixture::new();
        // predicted columns 1..3: IoU 1/3 with columns 0..2
        let json = ANSWER.replace("[0.5,2.5]", "[1.5,2.5]");
        f.answer("b", &json, Some(&mask(1..3)));
        let s = f.score("b");
        assert!((s.iou.expect("iou") - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.intent_hit, Some(false));
        assert_eq!(s.part_hit, Some(false));
        // predicted columns 0..3: IoU 2/3
        f.answer("c", ANSWER, Some(&mask(0..3)));
        assert_eq!(f.score("c").intent_hit, Some(true));
    }

    #[test]
    fn missing_and_broken_outputs_fail_with_a_reason() {
        let f = Fixture::new();
        let s = f.score("none");
        assert_eq!(s.outcome, Outcome::Failed);
        assert!(
            s.failure
                .as_deref()
                .is_some_and(|r| r.contains("missing out_json"))
        );
        assert_eq!(s.intent_hit, Some(false));

        f.answer("nomask", ANSWER, None);
        let s = f.score("nomask");
        assert!(
            s.failure
                .as_deref()
                .is_some_and(|r| r.contains("missing out_mask"))
        );

        f.answer("refused", r#"{"error":"gaze outside the ego image"}"#, None);
        let s = f.score("refused");
        assert_eq!(
            s.failure.as_deref(),
            Some("ground refused: gaze outside the ego image")
        );

        f.answer("garbage", "{not json", Some(&mask(0..2)));
        assert!(f.score("garbage").failure.is_some());

        f.answer(
            "badpoint",
            &ANSWER.replace("[0.5,2.5]", "\"x\""),
            Some(&mask(0..2)),
        );
        assert!(f.score("badpoint").failure.is_some());

        let small = BinaryMask::new(2, 2, vec![true; 4]).expect("mask");
        f.answer("size", ANSWER, Some(&small));
        assert!(
            f.score("size")
                .failure
                .as_deref()
                .is_some_and(|r| r.contains("differ"))
        );

        std::fs::write(f.dir.path().join("pred/png_mask.png"), b"not a png").expect("write");
        f.answer("png", ANSWER, None);
        assert!(
            f.score("png")
                .failure
                .as_deref()
                .is_some_and(|r| r.contains("unreadable"))
        );
    }

    #[test]
    fn ambiguous_abstains_and_counts_as_a_miss() {
        let f = Fixture::new();
        f.answer(
            "amb",
            r#"{"point":null,"point_in_mask":false,"bbox":null,"score":0.5,"margin":0.01,"ambiguous":true}"#,
            None,
        );
        let s = f.score("amb");
        assert_eq!(s.outcome, Outcome::Abstained);
        assert_eq!(s.failure, None);
        assert_eq!(s.intent_hit, Some(false));
        assert_eq!(s.iou, Some(0.0));
    }

    #[test]
    fn summary_counts_hits_abstentions_failures_and_points() {
        let f = Fixture::new();
        f.answer("hit", ANSWER, Some(&mask(0..2)));
        f.answer(
            "amb",
            r#"{"point":null,"bbox":null,"score":0.5,"margin":0.0,"ambiguous":true}"#,
            None,
        );
        let mut cases = vec![case("hit"), case("amb"), case("gone")];
        let mut stereo = case("st");
        stereo.category = "stereo".to_owned();
        stereo.gt_mask = None;
        stereo.gt_part_mask = None;
        stereo.gt_point = Some([3.5, 2.5]);
        f.answer("st", r#"{"point":[0.5,2.5],"ambiguous":false}"#, None);
        cases.push(stereo.clone());
        stereo.case = "st2".to_owned();
        stereo.out_json = "pred/st2.json".to_owned();
        f.answer("st2", r#"{"point":[3.5,3.5],"ambiguous":true}"#, None);
        cases.push(stereo);
        let file = write_cases(f.dir.path(), &cases).expect("cases");
        let report = score_file(&file).expect("report");
        let o = &report.overall;
        assert_eq!(o.cases, 5);
        assert_eq!(o.intent, ratio(1, 3));
        assert_eq!(o.abstained, 2);
        assert_eq!(o.failures, 1);
        assert!((o.mean_iou.expect("iou") - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(o.part, ratio(1, 3));
        let p = o.point_error_px.expect("points");
        assert_eq!((p.n, p.missing, p.median), (1, 1, Some(3.0)));
        assert_eq!(p.within_5px, ratio(1, 2));
        let any = o.point_error_px_any.expect("points");
        assert_eq!((any.n, any.missing, any.mean), (2, 0, Some(2.0)));
        assert_eq!(any.within_5px, ratio(2, 2));
        // "hit" answers inside the mask; "amb" abstained, "gone" failed: neither is wrong.
        assert_eq!(o.point_on_object, ratio(1, 3));
        assert_eq!(o.wrong, ratio(0, 3));
        assert_eq!(report.categories.len(), 2);
        assert_eq!(report.categories[1].summary.intent, None);
        // The gate: bounds met, broken, and on a metric without ground truth here.
        let bound = |s: &str| parse_bound(s).expect("bound");
        assert!(check_bounds(o, &[bound("intent=0.33")], &[bound("wrong=0")]).is_empty());
        let broken = check_bounds(o, &[bound("intent=0.5")], &[bound("median_px=2.5")]);
        assert_eq!(broken.len(), 2, "{broken:?}");
        assert!(
            broken[0].starts_with("intent = 0.3333, below"),
            "{broken:?}"
        );
        let stereo_only = &report.categories[1].summary;
        assert_eq!(
            check_bounds(stereo_only, &[bound("part=0.1")], &[]).len(),
            1
        );
        assert!(parse_bound("intent").is_err() && parse_bound("recall=1").is_err());
        assert_eq!(report.failures.len(), 1);
        assert_eq!(report.failures[0].case, "gone");
        let table = render_table(&report);
        assert!(table.contains("overall") && table.contains("gone: missing out_json"));
        let json = serde_json::to_value(&report).expect("json");
        assert_eq!(json["categories"][0]["category"], "cat");
        assert_eq!(json["overall"]["intent"]["hits"], 1);
    }

    #[test]
    fn point_statistics() {
        let p = point_stats(&[4.0, 1.0, 3.0, 2.0], 5);
        assert_eq!(p.within_5px, ratio(4, 5));
        let q = point_stats(&[5.0, 5.5, 0.2], 3);
        assert_eq!(q.within_5px, ratio(2, 3));
        assert_eq!(p.median, Some(2.5));
        assert_eq!(p.p90, Some(4.0));
        assert_eq!(p.mean, Some(2.5));
        assert_eq!(p.missing, 1);
        let ten: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(point_stats(&ten, 10).p90, Some(9.0));
        assert_eq!(point_stats(&[], 2).median, None);
    }
}
