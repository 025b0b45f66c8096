//! `gaze2act eval cases` on small slices of every suite: the files exist, the JSONL is what
//! `ground --batch` consumes, the ground truth is consistent; `eval score` on those cases.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, ensure};
use gaze2act_dataflow_tests::{binary, repo_root};
use serde_json::Value;

fn gaze2act(args: &[&str]) -> Result<std::process::Output> {
    let output = Command::new(binary("gaze2act")?)
        .args(args)
        .current_dir(repo_root())
        .output()
        .context("running gaze2act")?;
    ensure!(
        output.status.success(),
        "gaze2act {args:?} failed ({}):\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    Ok(output)
}

fn read_jsonl(path: &Path) -> Result<Vec<Value>> {
    std::fs::read_to_string(path)?
        .lines()
        .map(|l| serde_json::from_str(l).context("a JSONL line"))
        .collect()
}

fn field<'a>(case: &'a Value, key: &str) -> &'a str {
    case[key]
        .as_str()
        .unwrap_or_else(|| panic!("{key} is a string in {case}"))
}

fn grey(path: &Path) -> image::GrayImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .into_luma8()
}

fn area(mask: &image::GrayImage) -> usize {
    mask.pixels().filter(|p| p.0[0] == 255).count()
}

/// Runs `eval cases --suite SUITE --limit 3` and checks each case's files and fields.
fn check_suite(suite: &str, with_parts: bool) -> Result<(tempfile::TempDir, Vec<Value>)> {
    let dir = tempfile::tempdir()?;
    let suite_path = repo_root().join("configs/eval").join(suite);
    let out = dir.path().display().to_string();
    gaze2act(&[
        "eval",
        "cases",
        "--suite",
        &suite_path.display().to_string(),
        "--out",
        &out,
        "--limit",
        "3",
    ])?;
    let cases = read_jsonl(&dir.path().join("cases.jsonl"))?;
    assert_eq!(cases.len(), 3);
    assert!(dir.path().join("pred").is_dir(), "pred/ is made for ground");
    let mut categories = std::collections::BTreeSet::new();
    for case in &cases {
        categories.insert(field(case, "category").to_owned());
        // The `ground --batch` contract: ego, gaze [u, v], robot, out_json, out_mask.
        let gaze = case["gaze"].as_array().expect("gaze is an array");
        assert_eq!(gaze.len(), 2);
        let (u, v) = (gaze[0].as_f64().expect("u"), gaze[1].as_f64().expect("v"));
        let ego = image::open(dir.path().join(field(case, "ego")))?;
        let robot = image::open(dir.path().join(field(case, "robot")))?;
        assert_eq!((robot.width(), robot.height()), (640, 480));
        assert!((0.0..f64::from(ego.width())).contains(&u));
        assert!((0.0..f64::from(ego.height())).contains(&v));
        assert!(field(case, "out_json").starts_with("pred/"));
        assert!(field(case, "out_mask").ends_with(".png"));

        let gt = grey(&dir.path().join(field(case, "gt_mask")));
        assert_eq!(gt.dimensions(), (640, 480));
        assert!(gt.pixels().all(|p| p.0[0] == 0 || p.0[0] == 255));
        assert!(area(&gt) >= 150, "target visible in the robot view");
        assert_eq!(case["gt_pixels"].as_u64(), Some(area(&gt) as u64));
        // The gaze sample lies on the target (its part) in the ego view's ground truth.
        let ego_gt = grey(&dir.path().join(field(case, "gt_ego_mask")));
        assert_eq!(ego_gt.get_pixel(u as u32, v as u32).0[0], 255, "{case}");
        assert!(case["target"].is_string());
        if with_parts {
            let part = grey(&dir.path().join(field(case, "gt_part_mask")));
            assert!(area(&part) >= 30);
            assert!(
                part.pixels()
                    .zip(gt.pixels())
                    .all(|(p, o)| p.0[0] == 0 || o.0[0] == 255),
                "the part lies inside the object"
            );
            assert!(case["target_part"].is_string());
        } else {
            assert!(case.get("gt_part_mask").is_none());
        }
        assert!(
            dir.path()
                .join(field(case, "case"))
                .join("scene.yml")
                .is_file()
        );
    }
    assert_eq!(
        categories.len(),
        3,
        "--limit takes one case per group first"
    );
    Ok((dir, cases))
}

#[test]
fn object_level_slice_is_well_formed_and_scores() -> Result<()> {
    let (dir, cases) = check_suite("object-level.yml", false)?;
    let distractors = cases[0]["distractors"].as_array().expect("distractors");
    assert!(!distractors.is_empty());

    // Nothing answered yet: every case is a named failure, never a crash.
    let cases_file = dir.path().join("cases.jsonl").display().to_string();
    let out = gaze2act(&["eval", "score", "--cases", &cases_file, "--json"])?;
    let report: Value = serde_json::from_slice(&out.stdout)?;
    assert_eq!(report["overall"]["cases"], 3);
    assert_eq!(report["overall"]["failures"], 3);
    assert_eq!(report["overall"]["intent"]["hits"], 0);

    // A perfect answer for the first case, an ambiguous one for the second.
    let first = &cases[0];
    std::fs::copy(
        dir.path().join(field(first, "gt_mask")),
        dir.path().join(field(first, "out_mask")),
    )?;
    std::fs::write(
        dir.path().join(field(first, "out_json")),
        r#"{"point":[1,1],"point_in_mask":false,"bbox":[0,0,1,1],"score":0.9,"margin":0.3,"ambiguous":false}"#,
    )?;
    std::fs::write(
        dir.path().join(field(&cases[1], "out_json")),
        r#"{"point":null,"point_in_mask":false,"bbox":null,"score":0.4,"margin":0.01,"ambiguous":true}"#,
    )?;
    let out = gaze2act(&["eval", "score", "--cases", &cases_file, "--json"])?;
    let report: Value = serde_json::from_slice(&out.stdout)?;
    let overall = &report["overall"];
    assert_eq!(overall["intent"]["hits"], 1);
    assert_eq!(overall["intent"]["of"], 3);
    assert_eq!(overall["abstained"], 1);
    assert_eq!(overall["failures"], 1);
    assert_eq!(report["failures"][0]["case"], cases[2]["case"]);
    let table = gaze2act(&["eval", "score", "--cases", &cases_file])?;
    let table = String::from_utf8(table.stdout)?;
    assert!(table.contains("overall"), "{table}");

    // The segmenter's own score (the default graph backend): every case has a best candidate
    // and an ego click, and an impossible floor fails the command.
    let out = gaze2act(&["eval", "segment", "--cases", &cases_file, "--json"])?;
    let report: Value = serde_json::from_slice(&out.stdout)?;
    assert_eq!(report["segmenter"], "graph");
    assert_eq!(report["overall"]["cases"], 3);
    assert_eq!(report["overall"]["errors"], 0);
    for score in report["scores"].as_array().expect("scores") {
        let iou = score["candidate_iou"].as_f64().expect("a candidate IoU");
        assert!((0.0..=1.0).contains(&iou), "{score}");
        assert!(score["ego_first_iou"].as_f64().is_some(), "{score}");
    }
    let failed = Command::new(binary("gaze2act")?)
        .args([
            "eval",
            "segment",
            "--cases",
            &cases_file,
            "--min-candidate",
            "1.01",
        ])
        .output()?;
    assert!(!failed.status.success(), "a floor above 1 cannot be met");

    // A click on the target's robot-view mask: `segment --point` draws the masks that answer
    // it, each holding the click; a click off the image is refused by name.
    let gt = grey(&dir.path().join(field(first, "gt_mask")));
    let (x, y) = gt
        .enumerate_pixels()
        .find(|(_, _, p)| p.0[0] == 255)
        .map(|(x, y, _)| (x, y))
        .expect("a target pixel");
    let robot = dir.path().join(field(first, "robot")).display().to_string();
    let overlay = dir.path().join("click.png").display().to_string();
    let rows = dir.path().join("click.json");
    let point = format!("{x},{y}");
    let masks_dir = dir.path().join("click-masks");
    gaze2act(&[
        "segment",
        "--image",
        &robot,
        "--point",
        &point,
        "--out",
        &overlay,
        "--out-json",
        &rows.display().to_string(),
        "--out-masks",
        &masks_dir.display().to_string(),
    ])?;
    let rows: Vec<Value> = serde_json::from_slice(&std::fs::read(&rows)?)?;
    assert!(!rows.is_empty(), "a click inside an object answers a mask");
    for row in &rows {
        let mask = grey(&masks_dir.join(format!("mask-{}.png", row["index"])));
        assert_eq!(mask.get_pixel(x, y).0[0], 255, "{row} holds the click");
    }
    let off = Command::new(binary("gaze2act")?)
        .current_dir(repo_root())
        .args(["segment", "--image", &robot, "--point", "5000,1"])
        .args(["--out", &overlay])
        .output()?;
    let stderr = String::from_utf8_lossy(&off.stderr);
    assert!(
        !off.status.success() && stderr.contains("5000"),
        "a click off the image: {stderr}"
    );
    Ok(())
}

#[test]
fn part_level_slice_is_well_formed() -> Result<()> {
    check_suite("part-level.yml", true).map(drop)
}

#[test]
fn unacceptable_samples_are_resampled_then_reported() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let suite = dir.path().join("impossible.yml");
    // No target can show a billion robot-view pixels: every sample is rejected.
    std::fs::write(
        &suite,
        "name: impossible\nseed: 1\nsim: { g1_model: ../shared/models/unitree_g1/g1_29dof.xml }\n\
         acceptance: { min_target_px: 1000000000, max_attempts: 2 }\n\
         groups:\n  - { category: cups, cases: 1, lookalikes: [{ kind: cup }, { kind: cup }] }\n",
    )?;
    let output = Command::new(binary("gaze2act")?)
        .args(["eval", "cases", "--suite"])
        .arg(&suite)
        .arg("--out")
        .arg(dir.path().join("out"))
        .current_dir(repo_root())
        .output()?;
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{stderr}");
    assert!(
        stderr.contains("cups-000") && stderr.contains("robot_target_too_small_or_occluded"),
        "{stderr}"
    );
    assert!(!dir.path().join("out/cases.jsonl").exists());
    Ok(())
}

fn middlebury() -> PathBuf {
    let deps = std::env::var_os("GAZE2ACT_DEPS").map_or_else(
        || {
            let home = std::env::var_os("HOME").unwrap_or_default();
            PathBuf::from(home).join(".cache/gaze2act/deps")
        },
        PathBuf::from,
    );
    deps.join("fixtures/middlebury")
}

/// Mean absolute grey difference of 9×9 patches centred at two pixel positions.
fn patch_difference(
    a: &image::GrayImage,
    pa: (i64, i64),
    b: &image::GrayImage,
    pb: (i64, i64),
) -> f64 {
    let mut sum = 0.0f64;
    let mut n = 0.0f64;
    for dy in -4..=4 {
        for dx in -4..=4 {
            let (xa, ya, xb, yb) = (pa.0 + dx, pa.1 + dy, pb.0 + dx, pb.1 + dy);
            let inside = |img: &image::GrayImage, x: i64, y: i64| {
                x >= 0 && y >= 0 && x < i64::from(img.width()) && y < i64::from(img.height())
            };
            if inside(a, xa, ya) && inside(b, xb, yb) {
                let va = f64::from(a.get_pixel(xa as u32, ya as u32).0[0]);
                let vb = f64::from(b.get_pixel(xb as u32, yb as u32).0[0]);
                sum += (va - vb).abs();
                n += 1.0;
            }
        }
    }
    sum / n.max(1.0)
}

#[test]
fn stereo_cases_follow_the_disparity() -> Result<()> {
    let fixtures = middlebury();
    ensure!(
        fixtures.join("motorcycle_disp.npz").is_file(),
        "Middlebury fixture missing in {}: run ./scripts/setup.sh",
        fixtures.display()
    );
    let dir = tempfile::tempdir()?;
    gaze2act(&[
        "eval",
        "cases",
        "--stereo",
        &fixtures.display().to_string(),
        "--out",
        &dir.path().display().to_string(),
        "--points",
        "60",
        "--seed",
        "3",
        "--grid",
        "100",
    ])?;
    let cases = read_jsonl(&dir.path().join("cases.jsonl"))?;
    let random = cases
        .iter()
        .filter(|c| c["category"] == "stereo_random")
        .count();
    assert_eq!(random, 60);
    assert!(cases.iter().any(|c| c["category"] == "stereo_grid"));
    let left = grey(&dir.path().join("stereo/ego.png"));
    let right = grey(&dir.path().join("stereo/robot.png"));
    let (mut at_truth, mut unshifted, mut other_way) = (0.0, 0.0, 0.0);
    for case in &cases {
        let g = case["gaze"].as_array().expect("gaze");
        let t = case["gt_point"].as_array().expect("gt_point");
        let (gx, gy) = (g[0].as_f64().expect("u"), g[1].as_f64().expect("v"));
        let (tx, ty) = (t[0].as_f64().expect("x"), t[1].as_f64().expect("y"));
        assert_eq!(gx.fract(), 0.5, "gaze at pixel centres");
        assert_eq!(gy, ty, "rectified: same row");
        assert!(
            tx < gx && tx >= 0.0,
            "the match lies left of the gaze in the right image"
        );
        assert!(case.get("gt_mask").is_none());
        let p = (gx.floor() as i64, gy.floor() as i64);
        let d = gx - tx;
        at_truth += patch_difference(&left, p, &right, (tx.floor() as i64, p.1));
        unshifted += patch_difference(&left, p, &right, p);
        other_way += patch_difference(&left, p, &right, ((gx + d).floor() as i64, p.1));
    }
    let n = cases.len() as f64;
    let (at_truth, unshifted, other_way) = (at_truth / n, unshifted / n, other_way / n);
    // The disparity convention x_right = x_left - d, at the PNGs' resolution.
    assert!(
        at_truth < 0.5 * unshifted && at_truth < 0.5 * other_way,
        "patch difference at the ground truth {at_truth:.1}, unshifted {unshifted:.1}, x + d {other_way:.1}"
    );
    eprintln!(
        "mean 9x9 patch difference: at gt_point {at_truth:.1}, unshifted {unshifted:.1}, at x + d {other_way:.1} grey levels"
    );
    Ok(())
}

#[test]
fn labelled_real_photos_make_cases_the_learned_segmenter_scores() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let out = dir.path().display().to_string();
    let labels = repo_root().join("tests/fixtures/real-masks/aria-objects.json");
    gaze2act(&[
        "eval",
        "cases",
        "--labelled",
        &labels.display().to_string(),
        "--out",
        &out,
    ])?;
    let cases = read_jsonl(&dir.path().join("cases.jsonl"))?;
    assert_eq!(cases.len(), 6);
    for case in &cases {
        assert!(field(case, "category").starts_with("real_"), "{case}");
        let gt = grey(&dir.path().join(field(case, "gt_mask")));
        let gaze = &case["gaze"];
        let (x, y) = (gaze[0].as_f64().unwrap(), gaze[1].as_f64().unwrap());
        assert_eq!(
            gt.get_pixel(x as u32, y as u32).0[0],
            255,
            "gaze inside {case}"
        );
        assert_eq!(case["gt_pixels"].as_u64(), Some(area(&gt) as u64));
    }
    // The committed SimSam loads through the CLI and scores the real objects.
    let cases_file = dir.path().join("cases.jsonl").display().to_string();
    let report = gaze2act(&[
        "eval",
        "segment",
        "--cases",
        &cases_file,
        "--config",
        "configs/perception-sim-sam.yml",
        "--json",
    ])?;
    let report: Value = serde_json::from_slice(&report.stdout)?;
    assert_eq!(report["segmenter"], "sim_sam");
    assert_eq!(report["overall"]["errors"], 0);
    // The shipped model measured a median click IoU of 0.52 and a candidate of IoU ≥ 0.5 for
    // 2 of the 6 objects on these photos (README, "Learned segmentation"); the floors leave
    // room for another CPU's rounding at the 0.5 edge.
    let ego = report["overall"]["ego_best_iou_median"]
        .as_f64()
        .expect("ego IoU");
    assert!(ego > 0.42, "real-photo click IoU median {ego}");
    let found = report["overall"]["candidate_at_05"]
        .as_f64()
        .expect("candidate fraction");
    assert!(found > 0.15, "real-photo candidates ≥ 0.5: {found}");
    // A labels file naming a missing photo says which.
    let bad = dir.path().join("bad.json");
    std::fs::write(
        &bad,
        r#"{"objects":[{"image":"nope.png","name":"x","polygon":[[0,0],[9,0],[9,9]]}]}"#,
    )?;
    let failed = Command::new(binary("gaze2act")?)
        .args(["eval", "cases", "--labelled"])
        .arg(&bad)
        .arg("--out")
        .arg(dir.path().join("bad"))
        .current_dir(repo_root())
        .output()?;
    let stderr = String::from_utf8_lossy(&failed.stderr);
    assert!(
        !failed.status.success() && stderr.contains("nope.png"),
        "{stderr}"
    );
    Ok(())
}

#[test]
fn a_short_reach_episode_is_tracked_and_scored() -> Result<()> {
    let args = [
        "eval",
        "track",
        "--seconds",
        "1",
        "--rate",
        "8",
        "--size",
        "320x240",
        "--json",
    ];
    let out = gaze2act(&args)?;
    let report: Value = serde_json::from_slice(&out.stdout)?;
    assert_eq!(report["frames"], 7);
    assert_eq!(report["segmenter"], "snap");
    let frames = report["per_frame"].as_array().expect("per_frame");
    assert_eq!(frames.len(), 7);
    for f in frames {
        let iou = f["iou"].as_f64().expect("the cup stays visible");
        assert!((0.0..=1.0).contains(&iou), "{f}");
    }
    let median = report["median_iou"].as_f64().expect("median");
    assert!(
        median > 0.5,
        "tracking the cup for a second: median IoU {median}"
    );
    let failed = Command::new(binary("gaze2act")?)
        .args(args)
        .args(["--min-median", "1.01"])
        .current_dir(repo_root())
        .output()?;
    assert!(!failed.status.success(), "a floor above 1 cannot be met");
    Ok(())
}
