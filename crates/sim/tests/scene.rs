//! End-to-end checks of the simulated scene: determinism, gaze on the target's ground-truth mask,
//! occlusion, non-empty masks, and the G1 with and without its model file.
//!
//! Render sizes are small and episodes short so the file runs in seconds on a laptop CPU. The
//! tests share one lock: each scene owns EGL contexts, and serial rendering keeps timings sane.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use gaze2act_sim::{G1Mode, SceneConfig, SimError, SimFrame, SimScene};

static RENDER_LOCK: Mutex<()> = Mutex::new(());

const G1_MODEL: &str = "../shared/models/unitree_g1/g1_29dof.xml";

/// A small scene: two look-alike cups, a fruit hidden behind an opaque bottle, a bowl, a hammer.
fn test_config(g1: G1Mode) -> SceneConfig {
    let yaml = format!(
        r#"
seed: 11
frame_rate_hz: 10
duration_s: 2.0
g1_model: {G1_MODEL}
g1: {g1}
ego_camera: {{ width: 256, height: 256, fovy_deg: 110 }}
robot_camera: {{ width: 160, height: 120, fovy_deg: 58 }}
objects:
  - {{ name: cup_a, kind: cup, pos: [0.58, -0.14], pattern: checker }}
  - {{ name: cup_b, kind: cup, pos: [0.60, 0.04], pattern: dots }}
  - {{ name: bowl, kind: bowl, pos: [0.82, 0.32] }}
  - {{ name: hammer, kind: hammer, pos: [0.45, -0.42] }}
  - {{ name: fruit, kind: fruit, pos: [0.47, 0.22] }}
  - {{ name: bottle, kind: bottle, pos: [0.545, 0.21], rgba: [0.2, 0.5, 0.3, 1] }}
gaze_targets:
  - {{ target: cup_a, start_s: 0.2, duration_s: 0.9 }}
  - {{ target: fruit, start_s: 1.2, duration_s: 0.8 }}
triggers:
  - {{ time_s: 0.5, keyword: handover, slot: 0 }}
"#,
        g1 = match g1 {
            G1Mode::Auto => "auto",
            G1Mode::Required => "required",
            G1Mode::Off => "off",
        }
    );
    SceneConfig::from_yaml_str(&yaml).expect("test config parses")
}

fn run(config: &SceneConfig) -> Vec<SimFrame> {
    let mut scene = SimScene::load(config).expect("scene loads");
    let mut frames = Vec::new();
    while !scene.is_finished() {
        frames.push(scene.step().expect("step"));
    }
    frames
}

/// The crate folder `cargo test` names at run time (a shared build cache may hold a binary
/// compiled in another clone of the repository).
fn manifest_dir() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
}

fn g1_available() -> bool {
    manifest_dir().join("../..").join(G1_MODEL).is_file()
}

#[test]
fn same_seed_gives_identical_frames_and_gaze() {
    let _lock = RENDER_LOCK.lock();
    let mut config = test_config(G1Mode::Off);
    config.duration_s = Some(0.6);
    let a = run(&config);
    let b = run(&config);
    assert_eq!(a.len(), 6);
    for (i, (fa, fb)) in a.iter().zip(&b).enumerate() {
        // Everything but the wall-clock render timings must match exactly.
        let strip = |f: &SimFrame| SimFrame {
            timings: Default::default(),
            ..f.clone()
        };
        assert!(
            strip(fa) == strip(fb),
            "frame {i} differs between two runs with the same seed"
        );
    }
    config.seed += 1;
    let c = run(&config);
    let gaze = |frames: &[SimFrame]| frames.iter().map(|f| f.gaze).collect::<Vec<_>>();
    assert_ne!(
        gaze(&a),
        gaze(&c),
        "another seed must change the gaze noise"
    );
}

#[test]
fn gaze_lands_on_target_mask_and_is_lost_under_occlusion() {
    let _lock = RENDER_LOCK.lock();
    let config = test_config(G1Mode::Off);
    let mut scene = SimScene::load(&config).expect("scene loads");
    let labels = scene.labels().clone();
    let (mut fixations, mut on_target, mut occluded, mut occluded_with_gaze) = (0, 0, 0, 0);
    let mut triggers = Vec::new();
    while !scene.is_finished() {
        let frame = scene.step().expect("step");
        triggers.extend(frame.triggers.clone());
        let Some(target) = frame.gaze_target.as_deref() else {
            continue;
        };
        let ego_labels = frame.ego_labels.as_ref().expect("ego labels rendered");
        match target {
            "cup_a" => {
                if frame.gaze.is_some_and(|g| g.in_saccade) {
                    continue;
                }
                fixations += 1;
                let ids = labels.ids_for("cup_a");
                if frame
                    .gaze
                    .and_then(|g| ego_labels.at(g.point))
                    .is_some_and(|id| ids.contains(&id))
                {
                    on_target += 1;
                }
            }
            "fruit" => {
                occluded += 1;
                if frame.gaze.is_some() {
                    occluded_with_gaze += 1;
                }
            }
            other => panic!("unexpected target {other}"),
        }
    }
    eprintln!(
        "gaze on cup_a: {on_target}/{fixations}; gaze while occluded: {occluded_with_gaze}/{occluded}"
    );
    assert!(fixations >= 7, "fixation samples: {fixations}");
    assert!(
        on_target * 10 >= fixations * 9,
        "gaze on cup_a's mask in {on_target}/{fixations} fixation samples"
    );
    assert!(occluded >= 6);
    // The first sample after the switch may still be in flight toward the hidden fruit.
    assert!(
        occluded_with_gaze <= 1,
        "gaze reported on an occluded target in {occluded_with_gaze}/{occluded}"
    );
    assert_eq!(triggers.len(), 1);
    assert_eq!(triggers[0].target.as_deref(), Some("cup_a"));
    assert_eq!(triggers[0].slot, 0);
}

#[test]
fn ground_truth_masks_cover_visible_objects_in_both_views() {
    let _lock = RENDER_LOCK.lock();
    let mut config = test_config(G1Mode::Off);
    config.duration_s = Some(0.1);
    let frames = run(&config);
    let frame = &frames[0];
    let scene_labels = SimScene::load(&config)
        .expect("scene loads")
        .labels()
        .clone();
    let ego = frame.ego_labels.as_ref().expect("ego labels");
    let robot = frame.robot_labels.as_ref().expect("robot labels");
    assert_eq!(
        (ego.width, ego.height, ego.data.len()),
        (256, 256, 256 * 256)
    );
    assert_eq!((robot.width, robot.height), (160, 120));
    for object in ["cup_a", "cup_b", "bowl", "hammer", "bottle", "table"] {
        let ids = scene_labels.ids_for(object);
        assert!(!ids.is_empty(), "no label for {object}");
        assert!(ego.count(&ids) > 0, "{object} missing from the ego masks");
        assert!(
            robot.count(&ids) > 0,
            "{object} missing from the robot masks"
        );
    }
    for part in [
        "hammer/handle",
        "hammer/neck",
        "hammer/head",
        "cup_a/handle",
    ] {
        assert!(
            ego.count(&scene_labels.ids_for(part)) > 0,
            "{part} missing from the ego masks"
        );
    }
    assert_eq!(scene_labels.name(0), Some("background"));
}

#[test]
fn g1_stands_at_the_table_when_its_model_exists() {
    let _lock = RENDER_LOCK.lock();
    if !g1_available() {
        eprintln!("skipping: {G1_MODEL} not present");
        return;
    }
    let mut config = test_config(G1Mode::Required);
    config.duration_s = Some(0.1);
    let mut scene = SimScene::load(&config).expect("scene with the G1 loads");
    assert!(scene.g1_model().is_some());
    let arms: Vec<u8> = ["g1/left_arm", "g1/right_arm"]
        .iter()
        .flat_map(|n| scene.labels().ids_for(n))
        .collect();
    assert_eq!(arms.len(), 2, "labels: {:?}", scene.labels().names());
    let frame = scene.step().expect("step");
    let robot = frame.robot_labels.expect("robot labels");
    for id in &arms {
        assert!(
            robot.count(&[*id]) > 50,
            "{:?} not visible in the robot view",
            scene.labels().name(*id)
        );
    }
}

#[test]
fn scene_loads_without_the_g1_and_reports_missing_files() {
    let _lock = RENDER_LOCK.lock();
    let mut config = test_config(G1Mode::Auto);
    config.g1_model = "does/not/exist/g1.xml".into();
    config.duration_s = Some(0.1);
    let mut scene = SimScene::load(&config).expect("auto mode falls back to the fixed mount");
    assert!(scene.g1_model().is_none());
    assert!(scene.labels().names().iter().all(|n| !n.starts_with("g1/")));
    let frame = scene.step().expect("step");
    assert_eq!((frame.robot_rgb.width, frame.robot_rgb.height), (160, 120));

    config.g1 = G1Mode::Required;
    match SimScene::load(&config) {
        Err(SimError::MissingModel { path, tried }) => {
            assert_eq!(path, Path::new("does/not/exist/g1.xml"));
            assert!(!tried.is_empty());
        }
        other => panic!("expected MissingModel, got {other:?}"),
    }
}

#[test]
fn bad_scripts_fail_with_the_offending_key() {
    let unknown =
        SceneConfig::from_yaml_str("objects: []\nframe_rate: 10\n").expect_err("unknown key");
    assert!(unknown.to_string().contains("frame_rate"), "{unknown}");
    let bad_target = SceneConfig::from_yaml_str(
        "objects: [{name: cup, kind: cup, pos: [0.5, 0]}]\ngaze_targets: [{target: cup/lid, start_s: 0, duration_s: 1}]\n",
    )
    .expect_err("unknown part");
    assert!(
        bad_target.to_string().contains("gaze_targets[0].target"),
        "{bad_target}"
    );
    let bad_kind =
        SceneConfig::from_yaml_str("objects: [{name: x, kind: teapot, pos: [0.5, 0]}]\n")
            .expect_err("kind");
    assert!(bad_kind.to_string().contains("teapot"), "{bad_kind}");
    let default =
        SceneConfig::from_yaml_file(manifest_dir().join("../../configs/sim/scene-default.yml"))
            .expect("the shipped default scene parses");
    assert!((8.0..=10.0).contains(&default.episode_duration_s()));
}

#[test]
fn placed_objects_and_set_joints_show_in_the_next_frame() {
    let _guard = RENDER_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let mut config = test_config(G1Mode::Auto);
    config.duration_s = Some(1.0);
    let mut scene = SimScene::load(&config).expect("scene loads");
    let cup = scene.labels().ids_for("cup_a");
    let centre_x = |frame: &SimFrame| {
        let labels = frame.robot_labels.as_ref().expect("robot labels");
        let inside = labels.mask(&cup);
        let xs: Vec<f64> = inside
            .iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(|(i, _)| (i % labels.width as usize) as f64)
            .collect();
        assert!(xs.len() > 20, "cup_a shows {} px", xs.len());
        xs.iter().sum::<f64>() / xs.len() as f64
    };
    let before = centre_x(&scene.step().expect("step"));
    // The robot looks along +x: moving the cup to world +y moves it left in the image.
    scene
        .place_object("cup_a", [0.58, 0.25], 40.0)
        .expect("cup_a is placed");
    let after = centre_x(&scene.step().expect("step"));
    assert!(after < before - 20.0, "cup_a centre x {before} -> {after}");
    let err = scene.place_object("nothing", [0.5, 0.0], 0.0).unwrap_err();
    assert!(err.to_string().contains("nothing"), "{err}");
    assert!(scene.place_object("cup_a", [f64::NAN, 0.0], 0.0).is_err());

    let joints = [("left_elbow_joint".to_owned(), 1.2)].into_iter().collect();
    match scene.g1_model() {
        Some(_) => {
            scene
                .set_robot_joints(&joints)
                .expect("the G1 has a left elbow");
            let bad = [("left_tail_joint".to_owned(), 0.0)].into_iter().collect();
            let err = scene.set_robot_joints(&bad).unwrap_err();
            assert!(err.to_string().contains("left_tail_joint"), "{err}");
        }
        None => assert!(scene.set_robot_joints(&joints).is_err()),
    }
}
