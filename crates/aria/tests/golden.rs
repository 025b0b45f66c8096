//! Gaze → RGB pixel against projectaria_tools itself: `gen1_gaze_to_rgb_pixel_golden.json`
//! (a Gen1 device's factory calibration, MPS gaze rows at three depths, the pixels that
//! projectaria_tools computed). Target: within 0.05 px.

use std::path::PathBuf;

use gaze2act_aria::{AriaCalibration, EyeGaze, GazeProjector, Orientation};
use nalgebra::Vector3;
use serde::Deserialize;

const TOLERANCE_PX: f64 = 0.05;

#[derive(Deserialize)]
struct Golden {
    rows: Vec<Row>,
}

#[derive(Deserialize)]
struct Row {
    t_us: u64,
    yaw: f64,
    pitch: f64,
    depth_m: f64,
    cpf_point: [f64; 3],
    rgb_pixel: [f64; 2],
}

/// The Aria fixtures: `GAZE2ACT_ARIA_FIXTURES`, `../shared/fixtures/aria` beside the checkout, or
/// the copy scripts/setup.sh keeps in the deps folder.
fn fixtures() -> PathBuf {
    // At run time, not `env!`: clones share one build cache, and a test binary built in another
    // clone would look beside that clone.
    let manifest = std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from);
    let root = manifest.join("../..");
    let deps = std::env::var_os("GAZE2ACT_DEPS")
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/gaze2act/deps"))
        });
    let candidates = std::env::var_os("GAZE2ACT_ARIA_FIXTURES")
        .map(PathBuf::from)
        .into_iter()
        .chain([root.join("../shared/fixtures/aria")])
        .chain(deps.map(|d| d.join("shared/fixtures/aria")));
    let candidates: Vec<PathBuf> = candidates.collect();
    candidates
        .iter()
        .find(|d| d.join("gen1_gaze_to_rgb_pixel_golden.json").is_file())
        .cloned()
        .unwrap_or_else(|| {
            panic!("the Aria fixtures are in none of {candidates:?}: run scripts/setup.sh")
        })
}

fn golden() -> (AriaCalibration, Vec<Row>) {
    let path = fixtures().join("gen1_gaze_to_rgb_pixel_golden.json");
    let text = std::fs::read_to_string(&path).expect("golden file reads");
    let calibration = AriaCalibration::from_json(&text).expect("the golden file is a calibration");
    let golden: Golden = serde_json::from_str(&text).expect("golden rows");
    assert!(!golden.rows.is_empty());
    (calibration, golden.rows)
}

fn gaze(row: &Row) -> EyeGaze {
    EyeGaze {
        yaw_rad: row.yaw,
        pitch_rad: row.pitch,
        depth_m: Some(row.depth_m),
        origin_cpf: Vector3::zeros(),
        stamp_ns: row.t_us * 1000,
        confidence: None,
        source: Some("mps".into()),
    }
}

#[test]
fn gen1_gaze_projects_within_five_hundredths_of_a_pixel() {
    let (calibration, rows) = golden();
    let projector = GazeProjector::new(calibration, Orientation::Sensor, 1.0).expect("projector");
    let mut worst = 0.0_f64;
    for row in &rows {
        let g = gaze(row);
        let cpf = g.point_in_cpf(1.0);
        for (got, want) in cpf.coords.iter().zip(row.cpf_point) {
            // projectaria_tools goes through f32 on the way: agreement to ~1e-8 m.
            assert!(
                (got - want).abs() < 1e-7,
                "cpf point {cpf:?} vs {:?}",
                row.cpf_point
            );
        }
        let px = projector
            .pixel(&g)
            .expect("the golden pixels are in the image");
        let err = (f64::from(px.u) - row.rgb_pixel[0]).hypot(f64::from(px.v) - row.rgb_pixel[1]);
        worst = worst.max(err);
        assert!(
            err <= TOLERANCE_PX,
            "t {} µs depth {} m: got {px:?}, projectaria_tools {:?} ({err:.4} px)",
            row.t_us,
            row.depth_m,
            row.rgb_pixel
        );
    }
    eprintln!("{} golden rows, worst error {worst:.2e} px", rows.len());
}

#[test]
fn upright_view_turns_the_golden_pixels() {
    let (calibration, rows) = golden();
    let height = f64::from(calibration.rgb.height);
    let projector = GazeProjector::new(calibration, Orientation::Upright, 1.0).expect("projector");
    for row in &rows {
        let px = projector.pixel(&gaze(row)).expect("in the image");
        // projectaria_tools: rotate_camera_calib_cw90deg maps (u, v) to (H − 1 − v, u).
        let want = [height - 1.0 - row.rgb_pixel[1], row.rgb_pixel[0]];
        let err = (f64::from(px.u) - want[0]).hypot(f64::from(px.v) - want[1]);
        assert!(err <= TOLERANCE_PX, "{px:?} vs {want:?}");
    }
}

#[test]
fn unknown_depth_uses_the_default_depth() {
    let (calibration, rows) = golden();
    let at_2m = rows.iter().find(|r| r.depth_m == 2.0).expect("a 2 m row");
    let projector = GazeProjector::new(calibration, Orientation::Sensor, 2.0).expect("projector");
    let mut g = gaze(at_2m);
    g.depth_m = None;
    let px = projector.pixel(&g).expect("in the image");
    let err = (f64::from(px.u) - at_2m.rgb_pixel[0]).hypot(f64::from(px.v) - at_2m.rgb_pixel[1]);
    assert!(err <= TOLERANCE_PX, "{px:?} vs {:?}", at_2m.rgb_pixel);
}

#[test]
fn gaze_outside_the_valid_circle_has_no_pixel() {
    let (calibration, rows) = golden();
    let projector = GazeProjector::new(calibration, Orientation::Sensor, 1.0).expect("projector");
    let mut g = gaze(&rows[0]);
    // 75° to the side: past the edge of the RGB camera's field of view.
    g.yaw_rad = 1.3;
    assert_eq!(projector.pixel(&g), None);
}

#[test]
fn calibration_round_trips_through_json() {
    let (calibration, _) = golden();
    let back = AriaCalibration::from_json(&calibration.to_json()).expect("reads back");
    assert_eq!(back.rgb.model, calibration.rgb.model);
    assert_eq!((back.rgb.width, back.rgb.height), (1408, 1408));
    assert!(
        (back.t_device_cpf.to_homogeneous() - calibration.t_device_cpf.to_homogeneous()).amax()
            < 1e-12
    );
    assert!(
        (back.rgb.t_device_rgb.to_homogeneous() - calibration.rgb.t_device_rgb.to_homogeneous())
            .amax()
            < 1e-12
    );
}

#[test]
fn broken_calibrations_are_named() {
    let (calibration, _) = golden();
    let good: serde_json::Value = serde_json::from_str(&calibration.to_json()).expect("json");
    let broken = |key: &str, value: serde_json::Value| {
        let mut doc = good.clone();
        doc[key] = value;
        AriaCalibration::from_json(&doc.to_string())
            .expect_err(key)
            .to_string()
    };
    assert!(broken("rgb_model", "CameraModelType.KANNALA_BRANDT_K3".into()).contains("rgb_model"));
    assert!(
        broken(
            "rgb_params_f_cx_cy_k0-5_p0p1_s0-3",
            serde_json::json!([1.0, 2.0])
        )
        .contains("15")
    );
    let mut skewed = good["T_device_cpf"].clone();
    skewed[0][0] = serde_json::json!(2.0);
    assert!(broken("T_device_cpf", skewed).contains("T_device_cpf"));
    assert!(broken("image_size", serde_json::json!([0, 1408])).contains("image_size"));
    assert!(AriaCalibration::from_json("{\"rows\": []}").is_err());
}
