//! The Unitree G1: finding Unitree's MJCF, preparing a copy MuJoCo can attach, and the robot
//! camera's pose at the G1's head.
//!
//! Unitree's `g1_29dof.xml` has a relative `meshdir` and a floating base. The prepared copy (written
//! to a temporary folder, never into the repository) has an absolute `meshdir` and no free joint,
//! so the pelvis is welded where the scene's `g1_mount` body puts it. The scene attaches it with
//! MJCF's `<model>` asset + `<attach prefix="g1/">`, so every G1 name gets a `g1/` prefix.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use nalgebra::{Rotation3, Vector3};

use crate::config::{RobotCameraConfig, RobotConfig};
use crate::error::SimError;
use crate::mjcf::rewrite_elements;

/// Prefix of every G1 element name in the combined scene.
pub const G1_PREFIX: &str = "g1/";

/// Height of the pelvis above the G1's root frame in Unitree's file (`<body name="pelvis"
/// pos="0 0 0.793">`); the mount body is placed this much lower than `robot.pelvis_pos`.
pub const G1_FILE_PELVIS_Z: f64 = 0.793;

/// The prepared G1 copy.
#[derive(Debug, Clone)]
pub(crate) struct G1Files {
    /// The rewritten MJCF (absolute meshdir, no free joint).
    pub model_xml: PathBuf,
    /// The absolute mesh folder.
    pub meshdir: PathBuf,
}

/// Finds a model file: an absolute path as is; a relative one against, in order, `GAZE2ACT_ROOT`,
/// the config's folder and its ancestors, the working directory and its ancestors, and the
/// repository this crate was built in; last, without its leading `..`s, in the project's deps
/// folder (`$GAZE2ACT_DEPS`, where `scripts/setup.sh` keeps a copy of `../shared/models` for
/// clones that are not beside it). Returns the first existing file and every path tried.
pub(crate) fn resolve_model_path(
    path: &Path,
    base_dir: Option<&Path>,
) -> (Option<PathBuf>, Vec<PathBuf>) {
    let mut tried = Vec::new();
    if path.is_absolute() {
        tried.push(path.to_owned());
    } else {
        let mut bases: Vec<PathBuf> = Vec::new();
        if let Some(root) = std::env::var_os("GAZE2ACT_ROOT") {
            bases.push(PathBuf::from(root));
        }
        let absolute = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_owned());
        if let Some(dir) = base_dir {
            bases.extend(absolute(dir).ancestors().map(Path::to_owned));
        }
        if let Ok(cwd) = std::env::current_dir() {
            bases.extend(cwd.ancestors().map(Path::to_owned));
        }
        bases.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
        for base in bases {
            let candidate = base.join(path);
            if !tried.contains(&candidate) {
                tried.push(candidate);
            }
        }
        let inside: PathBuf = path
            .components()
            .skip_while(|c| matches!(c, std::path::Component::ParentDir))
            .collect();
        tried.push(deps_dir().join(inside));
    }
    let found = tried.iter().find(|p| p.is_file()).cloned();
    (found, tried)
}

/// `$GAZE2ACT_DEPS`, or its default `~/.cache/gaze2act/deps` (scripts/env.sh).
fn deps_dir() -> PathBuf {
    if let Some(deps) = std::env::var_os("GAZE2ACT_DEPS") {
        return PathBuf::from(deps);
    }
    let cache = std::env::var_os("XDG_CACHE_HOME").map_or_else(
        || PathBuf::from(std::env::var_os("HOME").unwrap_or_default()).join(".cache"),
        PathBuf::from,
    );
    cache.join("gaze2act/deps")
}

/// Writes the attachable G1 copy into `out_dir`.
pub(crate) fn prepare_g1(model_path: &Path, out_dir: &Path) -> Result<G1Files, SimError> {
    let text = std::fs::read_to_string(model_path).map_err(|source| SimError::Io {
        what: "cannot read the G1 model",
        path: model_path.to_owned(),
        source,
    })?;
    let model_dir = model_path.parent().unwrap_or(Path::new("."));
    let model_dir = std::path::absolute(model_dir).unwrap_or_else(|_| model_dir.to_owned());
    let meshdir = match attribute_of_first_tag(&text, "compiler", "meshdir") {
        Some(dir) if Path::new(&dir).is_absolute() => PathBuf::from(dir),
        Some(dir) => model_dir.join(dir),
        None => model_dir.clone(),
    };
    let with_meshdir = set_compiler_meshdir(&text, &meshdir);
    let rewritten = remove_free_joints(&with_meshdir);
    let model_xml = out_dir.join("g1_fixed_base.xml");
    std::fs::write(&model_xml, rewritten).map_err(|source| SimError::Io {
        what: "cannot write the prepared G1 model",
        path: model_xml.clone(),
        source,
    })?;
    Ok(G1Files { model_xml, meshdir })
}

/// The value of `attr` in the first `<tag ...>` of `xml`.
fn attribute_of_first_tag(xml: &str, tag: &str, attr: &str) -> Option<String> {
    let (start, end) = first_tag_span(xml, tag)?;
    let element = &xml[start..end];
    let key = format!(" {attr}=\"");
    let value_start = element.find(&key)? + key.len();
    let value_len = element[value_start..].find('"')?;
    Some(element[value_start..value_start + value_len].to_owned())
}

/// Byte span of the first `<tag` element's opening tag (up to and including its `>`).
fn first_tag_span(xml: &str, tag: &str) -> Option<(usize, usize)> {
    let open = format!("<{tag}");
    let mut from = 0;
    while let Some(pos) = xml[from..].find(&open) {
        let start = from + pos;
        let after = xml[start + open.len()..].chars().next()?;
        if after.is_whitespace() || after == '>' || after == '/' {
            let end = start + xml[start..].find('>')? + 1;
            return Some((start, end));
        }
        from = start + open.len();
    }
    None
}

/// Sets (or adds) `meshdir` on the first `<compiler>` element, or adds a compiler element.
fn set_compiler_meshdir(xml: &str, meshdir: &Path) -> String {
    let value = xml_escape(&meshdir.display().to_string());
    match first_tag_span(xml, "compiler") {
        Some((start, end)) => {
            let element = &xml[start..end];
            let key = " meshdir=\"";
            let new_element = match element.find(key) {
                Some(k) => {
                    let value_start = k + key.len();
                    let value_end = value_start + element[value_start..].find('"').unwrap_or(0);
                    format!(
                        "{}{}{}",
                        &element[..value_start],
                        value,
                        &element[value_end..]
                    )
                }
                None => format!(
                    "<compiler meshdir=\"{value}\"{}",
                    &element["<compiler".len()..]
                ),
            };
            format!("{}{}{}", &xml[..start], new_element, &xml[end..])
        }
        None => match first_tag_span(xml, "mujoco") {
            Some((_, end)) => format!(
                "{}\n  <compiler meshdir=\"{value}\"/>{}",
                &xml[..end],
                &xml[end..]
            ),
            None => xml.to_owned(),
        },
    }
}

/// Removes `<freejoint .../>` and `<joint ... type="free" .../>` elements (the G1's floating base).
fn remove_free_joints(xml: &str) -> String {
    rewrite_elements(xml, |element| {
        let is_free = element.starts_with("<freejoint")
            || (element.starts_with("<joint")
                && element.contains("type=\"free\"")
                && element.ends_with("/>"));
        Cow::Borrowed(if is_free { "" } else { element })
    })
}

/// Escapes a string for an XML attribute value.
pub(crate) fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Pose of the robot camera in the world: position and camera-to-world rotation whose columns are
/// the camera's x (right), y (up) and z (backward, MuJoCo cameras look along -z) axes.
pub(crate) fn robot_camera_pose(
    robot: &RobotConfig,
    camera: &RobotCameraConfig,
) -> (Vector3<f64>, Rotation3<f64>) {
    let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), robot.yaw_deg.to_radians());
    let pelvis = Vector3::from(robot.pelvis_pos);
    let position = pelvis + yaw * Vector3::from(camera.offset);
    let pitch = camera.pitch_deg.to_radians();
    let x_axis = yaw * Vector3::new(0.0, -1.0, 0.0);
    let y_axis = yaw * Vector3::new(pitch.sin(), 0.0, pitch.cos());
    let z_axis = x_axis.cross(&y_axis);
    let rotation = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
        x_axis, y_axis, z_axis,
    ]));
    (position, rotation)
}

/// The limb a G1 body belongs to, for part labels `g1/<limb>`.
pub(crate) fn g1_limb(body_name: &str) -> &'static str {
    let name = body_name.strip_prefix(G1_PREFIX).unwrap_or(body_name);
    let arm = ["shoulder", "elbow", "wrist", "hand"]
        .iter()
        .any(|k| name.contains(k));
    if arm && name.starts_with("left") {
        "left_arm"
    } else if arm && name.starts_with("right") {
        "right_arm"
    } else if ["hip", "knee", "ankle"].iter().any(|k| name.contains(k)) {
        "legs"
    } else {
        "torso"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rewrites_meshdir_and_drops_the_free_joint() {
        let xml = r#"<mujoco><compiler angle="radian" meshdir="meshes" />
<worldbody><body name="pelvis" pos="0 0 0.793">
<joint name="floating_base_joint" type="free" limited="false" />
<joint name="hinge" axis="0 1 0"/></body></worldbody></mujoco>"#;
        let out = remove_free_joints(&set_compiler_meshdir(xml, Path::new("/abs/meshes")));
        assert!(out.contains(r#"meshdir="/abs/meshes""#), "{out}");
        assert!(!out.contains("floating_base_joint"), "{out}");
        assert!(out.contains(r#"<joint name="hinge""#), "{out}");
        assert_eq!(
            attribute_of_first_tag(xml, "compiler", "meshdir").as_deref(),
            Some("meshes")
        );
    }

    #[test]
    fn limbs_from_body_names() {
        assert_eq!(g1_limb("g1/left_elbow_link"), "left_arm");
        assert_eq!(g1_limb("g1/right_rubber_hand"), "right_arm");
        assert_eq!(g1_limb("g1/right_wrist_yaw_link"), "right_arm");
        assert_eq!(g1_limb("g1/left_knee_link"), "legs");
        assert_eq!(g1_limb("g1/pelvis"), "torso");
    }

    #[test]
    fn robot_camera_looks_forward_and_down() {
        let (pos, rot) = robot_camera_pose(&RobotConfig::default(), &RobotCameraConfig::default());
        assert!((pos.z - 1.2769).abs() < 1e-3);
        let forward = -(rot * Vector3::z());
        assert!(forward.x > 0.6 && forward.z < -0.7, "{forward:?}");
    }
}
