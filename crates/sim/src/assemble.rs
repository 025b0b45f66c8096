//! Building blocks of [`crate::SimScene::load`]: locating and compiling the MJCF, labelling the
//! geoms, holding the G1's joints and resolving the scripted gaze targets.

use std::path::{Path, PathBuf};

use mujoco_rs::prelude::*;

use crate::config::{G1Mode, SceneConfig};
use crate::error::SimError;
use crate::labels::LabelTable;
use crate::render::BODY_GROUP;
use crate::robot::{G1_PREFIX, g1_limb, resolve_model_path};

/// The simulation's MuJoCo state (owning its model).
pub(crate) type Data = MjData<Box<MjModel>>;

/// A scripted gaze target resolved to a geom of the compiled scene.
#[derive(Debug, Clone)]
pub(crate) struct ResolvedTarget {
    /// `object` or `object/part`, as in the script.
    pub name: String,
    /// The geom whose centre the gaze goes to.
    pub geom_id: usize,
    /// The object's name.
    pub object: String,
}

/// The G1 file to use, per `g1` mode.
pub(crate) fn locate_g1(config: &SceneConfig) -> Result<Option<PathBuf>, SimError> {
    if config.g1 == G1Mode::Off {
        return Ok(None);
    }
    let (found, tried) = resolve_model_path(&config.g1_model, config.base_dir.as_deref());
    match (found, config.g1) {
        (Some(path), _) => Ok(Some(path)),
        (None, G1Mode::Required) => Err(SimError::MissingModel {
            path: config.g1_model.clone(),
            tried,
        }),
        (None, _) => {
            tracing::warn!(
                path = %config.g1_model.display(),
                "Unitree G1 model not found; the robot camera stands on a fixed mount"
            );
            Ok(None)
        }
    }
}

pub(crate) fn compile(xml: &str, dir: &Path, variant: &'static str) -> Result<MjModel, SimError> {
    let path = dir.join(format!("scene_{variant}.xml"));
    std::fs::write(&path, xml).map_err(|source| SimError::Io {
        what: "cannot write the scene MJCF",
        path: path.clone(),
        source,
    })?;
    MjModel::from_xml(&path).map_err(|e| SimError::Compile {
        variant,
        message: e.to_string(),
    })
}

pub(crate) fn element_id(
    model: &MjModel,
    kind: MjtObjBase,
    what: &'static str,
    name: &str,
) -> Result<usize, SimError> {
    model
        .name_to_id(kind, name)
        .ok_or_else(|| SimError::MissingElement {
            kind: what,
            name: name.to_owned(),
        })
}

/// Moves the G1's visual torso, pelvis and leg geoms to [`BODY_GROUP`] (see there).
pub(crate) fn move_g1_body_to_group(model: &mut MjModel) {
    let moved: Vec<usize> = (0..model.geom_bodyid().len())
        .filter(|&geom| {
            let body = usize::try_from(model.geom_bodyid()[geom]).unwrap_or(0);
            let name = model.id_to_name(MjtObjBase::mjOBJ_BODY, body).unwrap_or("");
            name.starts_with(G1_PREFIX)
                && matches!(g1_limb(name), "torso" | "legs")
                && model.geom_group()[geom] == 1
        })
        .collect();
    let group = i32::try_from(BODY_GROUP).unwrap_or(3);
    for geom in moved {
        model.geom_group_mut()[geom] = group;
    }
}

/// Sets the held G1 joint angles.
pub(crate) fn hold_joints(
    data: &mut Data,
    joints: &std::collections::BTreeMap<String, f64>,
) -> Result<(), SimError> {
    for (joint, &angle) in joints {
        let name = format!("{G1_PREFIX}{joint}");
        let id = data
            .model()
            .name_to_id(MjtObjBase::mjOBJ_JOINT, &name)
            .ok_or_else(|| SimError::InvalidConfig {
                field: format!("robot.joints.{joint}"),
                reason: "the G1 has no such joint".into(),
            })?;
        let address = data.model().jnt_qposadr()[id];
        let slot = usize::try_from(address)
            .ok()
            .and_then(|a| data.qpos_mut().get_mut(a));
        match slot {
            Some(q) => *q = angle,
            None => {
                return Err(SimError::MissingElement {
                    kind: "joint qpos",
                    name,
                });
            }
        }
    }
    Ok(())
}

/// Labels every geom (see [`crate::labels`]) and returns the table and the per-geom label ids.
pub(crate) fn assign_labels(
    model: &MjModel,
    config: &SceneConfig,
) -> Result<(LabelTable, Vec<u8>), SimError> {
    let mut table = LabelTable::new();
    table.intern("table");
    let geom_count = usize::try_from(model.ngeom()).unwrap_or(0);
    let mut geom_labels = Vec::with_capacity(geom_count);
    for geom in 0..geom_count {
        let body = usize::try_from(model.geom_bodyid()[geom]).unwrap_or(0);
        let body_name = model.id_to_name(MjtObjBase::mjOBJ_BODY, body).unwrap_or("");
        let geom_name = model.id_to_name(MjtObjBase::mjOBJ_GEOM, geom).unwrap_or("");
        let label = if body_name == "table" {
            Some("table".to_owned())
        } else if config.objects.iter().any(|o| o.name == body_name) {
            let part = geom_name
                .strip_prefix(body_name)
                .and_then(|rest| rest.strip_prefix('/'))
                .map(|part| part.split('#').next().unwrap_or(part));
            Some(match part {
                Some(part) if !part.is_empty() => format!("{body_name}/{part}"),
                _ => body_name.to_owned(),
            })
        } else if body_name.starts_with(G1_PREFIX) {
            Some(format!("{G1_PREFIX}{}", g1_limb(body_name)))
        } else {
            None
        };
        let id = match label {
            Some(name) => table.intern(&name).ok_or(SimError::TooManyLabels {
                count: table.names().len() + 1,
            })?,
            None => 0,
        };
        geom_labels.push(id);
    }
    Ok((table, geom_labels))
}

/// Resolves each gaze target to the geom the gaze goes to.
pub(crate) fn resolve_targets(
    model: &MjModel,
    config: &SceneConfig,
) -> Result<Vec<ResolvedTarget>, SimError> {
    config
        .gaze_targets
        .iter()
        .map(|target| {
            let (object, part) = match target.target.split_once('/') {
                Some((object, part)) => (object, Some(part)),
                None => (target.target.as_str(), None),
            };
            let kind = config
                .objects
                .iter()
                .find(|o| o.name == object)
                .map(|o| o.kind);
            let part = part.or_else(|| kind.and_then(|k| k.main_part()));
            let geom_id = match part {
                Some(part) => {
                    let exact = format!("{object}/{part}");
                    model
                        .name_to_id(MjtObjBase::mjOBJ_GEOM, &exact)
                        .or_else(|| model.name_to_id(MjtObjBase::mjOBJ_GEOM, &format!("{exact}#1")))
                        .ok_or(SimError::MissingElement {
                            kind: "geom",
                            name: exact,
                        })?
                }
                None => {
                    let body = element_id(model, MjtObjBase::mjOBJ_BODY, "body", object)?;
                    usize::try_from(model.body_geomadr()[body]).map_err(|_| {
                        SimError::MissingElement {
                            kind: "geom of body",
                            name: object.to_owned(),
                        }
                    })?
                }
            };
            Ok(ResolvedTarget {
                name: target.target.clone(),
                geom_id,
                object: object.to_owned(),
            })
        })
        .collect()
}
