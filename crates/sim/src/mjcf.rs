//! Assembles the scene MJCF from `assets/scene.xml`, the object templates and the config.
//!
//! Two variants are compiled from one text: the RGB scene, and a segmentation scene without
//! lights and materials whose geoms the caller recolours with label colours (see
//! [`crate::labels`]), lit only by a full-ambient headlight so each geom renders as its flat
//! colour.

use std::borrow::Cow;
use std::fmt::Write as _;

use crate::config::{Pattern, SceneConfig, TABLE_TOP_Z};
use crate::robot::{G1_FILE_PELVIS_Z, G1Files, robot_camera_pose, xml_escape};

const SCENE_TEMPLATE: &str = include_str!("../assets/scene.xml");

/// The headlight of the segmentation variant: flat colours, no shading.
const FLAT_HEADLIGHT: &str = r#"<headlight ambient="1 1 1" diffuse="0 0 0" specular="0 0 0"/>"#;

/// Both MJCF variants of one scene.
#[derive(Debug, Clone)]
pub(crate) struct SceneXml {
    pub rgb: String,
    pub segmentation: String,
}

/// Builds the scene text; `g1` is the prepared G1 copy, or `None` for the fixed camera mount.
pub(crate) fn scene_xml(config: &SceneConfig, g1: Option<&G1Files>) -> SceneXml {
    let mut assets = String::new();
    let mut objects = String::new();
    for object in &config.objects {
        let (default_rgba, default_rgba2) = object.kind.default_colours();
        let rgba = object.rgba.unwrap_or(default_rgba);
        let rgba2 = object.rgba2.unwrap_or(default_rgba2);
        let name = xml_escape(&object.name);
        let material = match object.pattern {
            Pattern::Plain => String::new(),
            pattern => {
                write_pattern_material(&mut assets, &name, pattern, rgba, rgba2);
                format!(r#" material="mat_{name}""#)
            }
        };
        let z = object.z.unwrap_or(TABLE_TOP_Z);
        let body = object
            .kind
            .template()
            // Mocap bodies: static in the physics, but movable between renders.
            .replacen(
                "<body name=\"{name}\"",
                "<body name=\"{name}\" mocap=\"true\"",
                1,
            )
            .replace("{name}", &name)
            .replace(
                "{pos}",
                &format!("{} {} {}", object.pos[0], object.pos[1], z),
            )
            .replace("{euler}", &format!("0 0 {}", object.yaw_deg.to_radians()))
            .replace("{rgba}", &vec4(rgba))
            .replace("{rgba2}", &vec4(rgba2))
            .replace("{mat}", &material);
        objects.push_str(&body);
        objects.push('\n');
    }

    let robot = &config.robot;
    let (cam_pos, cam_rot) = robot_camera_pose(robot, &config.robot_camera);
    let (x_axis, y_axis) = (cam_rot.matrix().column(0), cam_rot.matrix().column(1));
    let robot_camera = format!(
        r#"pos="{:.5} {:.5} {:.5}" xyaxes="{:.6} {:.6} {:.6} {:.6} {:.6} {:.6}" fovy="{}""#,
        cam_pos.x,
        cam_pos.y,
        cam_pos.z,
        x_axis[0],
        x_axis[1],
        x_axis[2],
        y_axis[0],
        y_axis[1],
        y_axis[2],
        config.robot_camera.fovy_deg
    );

    let yaw = robot.yaw_deg.to_radians();
    let [px, py, pz] = robot.pelvis_pos;
    let (robot_xml, meshdir) = match g1 {
        Some(files) => {
            let _ = writeln!(
                assets,
                r#"<model name="g1" file="{}"/>"#,
                xml_escape(&files.model_xml.display().to_string())
            );
            let mount = format!(
                r#"<body name="g1_mount" pos="{px} {py} {}" euler="0 0 {yaw}"><attach model="g1" body="pelvis" prefix="g1/"/></body>"#,
                pz - G1_FILE_PELVIS_Z
            );
            (mount, xml_escape(&files.meshdir.display().to_string()))
        }
        None => {
            // A tripod-like pole under the camera; it stays out of the robot view.
            let mount = format!(
                r#"<body name="mount" pos="{px} {py} 0" euler="0 0 {yaw}" childclass="scene">
      <geom type="cylinder" fromto="0 0 0 0 0 {:.4}" size="0.02" rgba="0.25 0.25 0.27 1"/>
      <geom type="box" pos="{:.4} 0 {:.4}" size="0.015 0.045 0.015" rgba="0.1 0.1 0.1 1"/>
    </body>"#,
                cam_pos.z - 0.03,
                config.robot_camera.offset[0] - 0.02,
                cam_pos.z
            );
            (mount, ".".to_owned())
        }
    };

    let offwidth = config.ego_camera.width.max(config.robot_camera.width);
    let offheight = config.ego_camera.height.max(config.robot_camera.height);
    let rgb = SCENE_TEMPLATE
        .replace("@MESHDIR@", &meshdir)
        .replace(
            "@OFFSAMPLES@",
            if config.render.multisample { "4" } else { "0" },
        )
        .replace("@OFFWIDTH@", &offwidth.to_string())
        .replace("@OFFHEIGHT@", &offheight.to_string())
        .replace(
            "@SHADOWS@",
            if config.render.shadows {
                "true"
            } else {
                "false"
            },
        )
        .replace("@EGO_FOVY@", &config.ego_camera.fovy_deg.to_string())
        .replace("@ROBOT_CAMERA@", &robot_camera)
        .replace("@MODEL_ASSETS@", &assets)
        .replace("@OBJECTS@", &objects)
        .replace("@ROBOT@", &robot_xml);
    let segmentation = segmentation_variant(&rgb);
    SceneXml { rgb, segmentation }
}

/// A cube texture + material for a patterned object.
fn write_pattern_material(
    out: &mut String,
    name: &str,
    pattern: Pattern,
    rgba: [f32; 4],
    rgba2: [f32; 4],
) {
    let rgb1 = vec3(rgba);
    let rgb2 = vec3(rgba2);
    let texture = match pattern {
        Pattern::Checker => format!(
            r#"<texture name="tex_{name}" type="cube" builtin="checker" rgb1="{rgb1}" rgb2="{rgb2}" width="32" height="32"/>"#
        ),
        Pattern::Dots | Pattern::Plain => format!(
            r#"<texture name="tex_{name}" type="cube" builtin="flat" rgb1="{rgb1}" rgb2="{rgb1}" mark="random" random="0.08" markrgb="{rgb2}" width="64" height="64"/>"#
        ),
    };
    let _ = writeln!(out, "{texture}");
    let _ = writeln!(
        out,
        r#"<material name="mat_{name}" texture="tex_{name}" rgba="1 1 1 {}" specular="0.3"/>"#,
        rgba[3]
    );
}

/// The segmentation variant: geoms lose their materials, lights are removed, the headlight gives
/// full ambient light only and multisampling is off (no blended edges).
fn segmentation_variant(rgb: &str) -> String {
    rewrite_elements(rgb, |element| {
        if element.starts_with("<light ") {
            Cow::Borrowed("")
        } else if element.starts_with("<headlight ") {
            Cow::Borrowed(FLAT_HEADLIGHT)
        } else if element.starts_with("<quality ") {
            Cow::Owned(replace_attribute(element, "offsamples", "0"))
        } else if element.starts_with("<geom ") {
            Cow::Owned(remove_attribute(element, "material"))
        } else {
            Cow::Borrowed(element)
        }
    })
}

/// Rewrites each `<…>` tag of an MJCF text through `f` (an empty result drops the tag); the text
/// between tags is kept. Enough for the generated and Unitree files, which have no `>` in values.
pub(crate) fn rewrite_elements<'a>(
    xml: &'a str,
    mut f: impl FnMut(&'a str) -> Cow<'a, str>,
) -> String {
    let mut out = String::with_capacity(xml.len());
    let mut rest = xml;
    while let Some(pos) = rest.find('<') {
        out.push_str(&rest[..pos]);
        rest = &rest[pos..];
        let Some(end) = rest.find('>') else { break };
        out.push_str(&f(&rest[..=end]));
        rest = &rest[end + 1..];
    }
    out.push_str(rest);
    out
}

fn remove_attribute(element: &str, attr: &str) -> String {
    let key = format!(" {attr}=\"");
    match element.find(&key) {
        Some(start) => {
            let value_start = start + key.len();
            match element[value_start..].find('"') {
                Some(len) => format!("{}{}", &element[..start], &element[value_start + len + 1..]),
                None => element.to_owned(),
            }
        }
        None => element.to_owned(),
    }
}

fn replace_attribute(element: &str, attr: &str, value: &str) -> String {
    let without = remove_attribute(element, attr);
    let split = without.find(' ').unwrap_or(without.len());
    format!(
        "{} {attr}=\"{value}\"{}",
        &without[..split],
        &without[split..]
    )
}

fn vec4(v: [f32; 4]) -> String {
    format!("{} {} {} {}", v[0], v[1], v[2], v[3])
}

fn vec3(v: [f32; 4]) -> String {
    format!("{} {} {}", v[0], v[1], v[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segmentation_variant_strips_lights_and_materials() {
        let xml = r#"<visual><quality offsamples="4" shadowsize="2048"/><headlight ambient=".3 .3 .3"/></visual>
<light name="key" pos="0 0 3"/><geom name="floor" class="scene" type="plane" material="floor_mat"/>
<material name="floor_mat" texture="t"/>"#;
        let seg = segmentation_variant(xml);
        assert!(!seg.contains("<light "), "{seg}");
        assert!(seg.contains(FLAT_HEADLIGHT), "{seg}");
        assert!(seg.contains(r#"offsamples="0""#), "{seg}");
        assert!(
            seg.contains(r#"<geom name="floor" class="scene" type="plane"/>"#),
            "{seg}"
        );
        assert!(
            seg.contains(r#"<material name="floor_mat" texture="t"/>"#),
            "{seg}"
        );
    }
}
