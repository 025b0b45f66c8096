//! The shipped waist and arm limits agree with Unitree's G1 MJCF, when the model is present
//! (`../shared/models/unitree_g1/g1_29dof.xml` from the repository root, or `$G1_MJCF`).

use std::collections::BTreeMap;
use std::path::PathBuf;

use gaze2act_g1_control::{ControlConfig, Group, WAIST_JOINTS};

/// `name → (lower, upper)` of every `<joint …>` with both attributes. A scan, not an XML parser:
/// enough for Unitree's MJCF, whose joint elements carry plain double-quoted attributes.
fn mjcf_ranges(xml: &str) -> BTreeMap<String, (f64, f64)> {
    let mut out = BTreeMap::new();
    for element in xml.split("<joint").skip(1) {
        // `<jointpos …>` sensors and the like are other elements.
        if !element.starts_with(char::is_whitespace) {
            continue;
        }
        let element = &element[..element.find('>').unwrap_or(element.len())];
        let (Some(name), Some(range)) = (attribute(element, "name"), attribute(element, "range"))
        else {
            continue;
        };
        let bounds: Vec<f64> = range
            .split_whitespace()
            .map(|v| v.parse().expect("numeric range"))
            .collect();
        assert_eq!(bounds.len(), 2, "joint {name}: range {range:?}");
        out.insert(name.to_owned(), (bounds[0], bounds[1]));
    }
    out
}

fn attribute<'a>(element: &'a str, key: &str) -> Option<&'a str> {
    let needle = format!(" {key}=\"");
    let needle_nl = format!("\n{key}=\"");
    let start = element.find(&needle).or_else(|| element.find(&needle_nl))? + needle.len();
    let len = element[start..].find('"')?;
    Some(&element[start..start + len])
}

#[test]
fn arm_and_waist_limits_match_the_g1_mjcf() {
    // Beside the checkout, or the copy scripts/setup.sh keeps in the deps folder.
    let model = "shared/models/unitree_g1/g1_29dof.xml";
    let beside = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../..")
        .join(model);
    let deps = std::env::var_os("GAZE2ACT_DEPS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").unwrap_or_default()).join(".cache/gaze2act/deps")
        })
        .join(model);
    let path = std::env::var_os("G1_MJCF")
        .map(PathBuf::from)
        .unwrap_or(if beside.is_file() { beside } else { deps });
    let Ok(xml) = std::fs::read_to_string(&path) else {
        println!(
            "note: skipping the MJCF cross-check: no G1 model at {} (set G1_MJCF)",
            path.display()
        );
        return;
    };
    let mjcf = mjcf_ranges(&xml);
    let shipped = ControlConfig::load(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/g1-actuator.yml"),
    )
    .expect("the shipped config loads");
    let names = WAIST_JOINTS
        .into_iter()
        .chain(Group::LeftArm.joint_names())
        .chain(Group::RightArm.joint_names());
    let mut checked = 0;
    for name in names {
        let &(lower, upper) = mjcf
            .get(name)
            .unwrap_or_else(|| panic!("{name} is not a ranged joint of {}", path.display()));
        let ours = shipped.limits[name];
        assert!(
            (f64::from(ours.lower) - lower).abs() < 1e-6
                && (f64::from(ours.upper) - upper).abs() < 1e-6,
            "{name}: shipped [{}, {}], MJCF [{lower}, {upper}]",
            ours.lower,
            ours.upper
        );
        checked += 1;
    }
    assert_eq!(checked, 17);
}

#[test]
fn the_scan_reads_multi_line_joint_elements() {
    let xml = r#"<body><joint name="a_joint" pos="0 0 0" axis="0 1 0"
        range="-1.5 2.25" class="x"/><jointpos name="s" joint="a_joint"/>
        <joint name="free" type="free"/></body>"#;
    let ranges = mjcf_ranges(xml);
    assert_eq!(ranges.len(), 1);
    assert_eq!(ranges["a_joint"], (-1.5, 2.25));
}
