//! Grounded targets, one per slot, with their masks in the robot camera image.

use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, BooleanArray, Float32Array, ListArray, StringArray, StructArray, UInt8Array,
    UInt32Array, UInt64Array,
};
use arrow::datatypes::{DataType, Field, UInt32Type};

use crate::params::{Fields, ParamsBuilder};
use crate::rle::RleMask;
use crate::{DecodeError, EncodeError, Encoded, Message, MetadataParameters, PixelBox, PixelPoint};

/// Where a slot's target stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TargetStatus {
    /// Just grounded from a trigger.
    Grounded,
    /// Followed into the current robot frame.
    Tracked,
    /// Not seen in the current frame (e.g. the hand covers it); the last mask is held.
    Held,
    /// Could not be re-acquired; the mask is the last one seen.
    Lost,
    /// Grounding found no clear winner; the mask is the best guess and must not be acted on.
    Ambiguous,
}

impl TargetStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Grounded => "grounded",
            Self::Tracked => "tracked",
            Self::Held => "held",
            Self::Lost => "lost",
            Self::Ambiguous => "ambiguous",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        [
            Self::Grounded,
            Self::Tracked,
            Self::Held,
            Self::Lost,
            Self::Ambiguous,
        ]
        .into_iter()
        .find(|t| t.as_str() == s)
    }
}

/// One slot's target in the robot camera image.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    pub slot: u8,
    pub status: TargetStatus,
    /// `m_t`, sized like the robot frame.
    pub mask: RleMask,
    /// Bounding box of `mask` in robot-image pixels.
    pub bbox: PixelBox,
    /// `p_t`, the fixation point transferred to robot-image pixels, when one was found.
    pub point: Option<PixelPoint>,
    /// Whether `p_t` lies inside `m_t` (the heatmap prompt is drawn only then).
    pub point_in_mask: bool,
    /// Cosine similarity of the chosen candidate.
    pub score: f32,
    /// Score minus the runner-up's score; small means ambiguous.
    pub margin: f32,
    /// When this slot was last grounded or updated, in nanoseconds.
    pub stamp_ns: u64,
}

/// All current targets for one robot frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Targets {
    pub targets: Vec<Target>,
    /// `stamp_ns` of the robot frame the masks refer to.
    pub stamp_ns: u64,
    /// `seq` of that robot frame, when known.
    pub frame_seq: Option<u64>,
    /// `stamp_ns` of the trigger this message answers: set by grounding on every answer,
    /// grounded or not (an empty answer gives up on that trigger), so that a stage holding
    /// frames for a trigger knows when its answer came. `None` on tracked frames.
    pub trigger_stamp_ns: Option<u64>,
}

impl Targets {
    pub fn slot(&self, slot: u8) -> Option<&Target> {
        self.targets.iter().find(|t| t.slot == slot)
    }
}

fn field(name: &str, data_type: DataType, nullable: bool) -> Arc<Field> {
    Arc::new(Field::new(name, data_type, nullable))
}

fn columns(targets: &[Target]) -> Vec<(Arc<Field>, ArrayRef)> {
    let u32s = |f: fn(&Target) -> u32| -> ArrayRef {
        Arc::new(UInt32Array::from_iter_values(targets.iter().map(f)))
    };
    let f32s = |f: fn(&Target) -> f32| -> ArrayRef {
        Arc::new(Float32Array::from_iter_values(targets.iter().map(f)))
    };
    let point = |f: fn(&PixelPoint) -> f32| -> ArrayRef {
        Arc::new(Float32Array::from_iter(
            targets.iter().map(|t| t.point.as_ref().map(f)),
        ))
    };
    let rle = ListArray::from_iter_primitive::<UInt32Type, _, _>(
        targets
            .iter()
            .map(|t| Some(t.mask.counts().iter().map(|&c| Some(c)).collect::<Vec<_>>())),
    );
    let list_type = rle.data_type().clone();
    vec![
        (
            field("slot", DataType::UInt8, false),
            Arc::new(UInt8Array::from_iter_values(targets.iter().map(|t| t.slot))),
        ),
        (
            field("status", DataType::Utf8, false),
            Arc::new(StringArray::from_iter_values(
                targets.iter().map(|t| t.status.as_str()),
            )),
        ),
        (
            field("width", DataType::UInt32, false),
            u32s(|t| t.mask.width()),
        ),
        (
            field("height", DataType::UInt32, false),
            u32s(|t| t.mask.height()),
        ),
        (field("rle", list_type, false), Arc::new(rle)),
        (
            field("bbox_x0", DataType::UInt32, false),
            u32s(|t| t.bbox.x0),
        ),
        (
            field("bbox_y0", DataType::UInt32, false),
            u32s(|t| t.bbox.y0),
        ),
        (
            field("bbox_x1", DataType::UInt32, false),
            u32s(|t| t.bbox.x1),
        ),
        (
            field("bbox_y1", DataType::UInt32, false),
            u32s(|t| t.bbox.y1),
        ),
        (field("point_u", DataType::Float32, true), point(|p| p.u)),
        (field("point_v", DataType::Float32, true), point(|p| p.v)),
        (
            field("point_in_mask", DataType::Boolean, false),
            Arc::new(BooleanArray::from(
                targets.iter().map(|t| t.point_in_mask).collect::<Vec<_>>(),
            )),
        ),
        (field("score", DataType::Float32, false), f32s(|t| t.score)),
        (
            field("margin", DataType::Float32, false),
            f32s(|t| t.margin),
        ),
        (
            field("stamp_ns", DataType::UInt64, false),
            Arc::new(UInt64Array::from_iter_values(
                targets.iter().map(|t| t.stamp_ns),
            )),
        ),
    ]
}

fn check_target(t: &Target) -> Result<(), String> {
    let finite =
        t.score.is_finite() && t.margin.is_finite() && t.point.is_none_or(|p| p.is_finite());
    if !finite {
        return Err(format!(
            "slot {}: score, margin and point must be finite",
            t.slot
        ));
    }
    let b = t.bbox;
    if b.x0 > b.x1 || b.y0 > b.y1 || b.x1 > t.mask.width() || b.y1 > t.mask.height() {
        return Err(format!(
            "slot {}: bbox {b:?} is not inside the {}×{} mask",
            t.slot,
            t.mask.width(),
            t.mask.height()
        ));
    }
    Ok(())
}

impl Message for Targets {
    fn encode(&self) -> Result<Encoded, EncodeError> {
        for t in &self.targets {
            check_target(t).map_err(|reason| EncodeError::Invalid {
                kind: "targets",
                field: format!("targets[slot {}]", t.slot),
                reason,
            })?;
        }
        let mut params = ParamsBuilder::default().u64("stamp_ns", self.stamp_ns);
        if let Some(seq) = self.frame_seq {
            params = params.u64("frame_seq", seq);
        }
        if let Some(stamp) = self.trigger_stamp_ns {
            params = params.u64("trigger_stamp_ns", stamp);
        }
        let array: ArrayRef = Arc::new(StructArray::from(columns(&self.targets)));
        Ok(Encoded {
            array,
            parameters: params.build(),
        })
    }

    fn decode(
        topic: &str,
        array: &dyn Array,
        parameters: &MetadataParameters,
    ) -> Result<Self, DecodeError> {
        let f = Fields::new(topic, parameters);
        let rows = array
            .as_any()
            .downcast_ref::<StructArray>()
            .ok_or_else(|| f.wrong_data_type("Struct (one row per slot)", array.data_type()))?;
        let cols = Columns { f: &f, rows };
        let slot = cols.get::<UInt8Array>("slot")?;
        let status = cols.get::<StringArray>("status")?;
        let width = cols.get::<UInt32Array>("width")?;
        let height = cols.get::<UInt32Array>("height")?;
        let rle = cols.get::<ListArray>("rle")?;
        let bbox = [
            cols.get::<UInt32Array>("bbox_x0")?,
            cols.get::<UInt32Array>("bbox_y0")?,
            cols.get::<UInt32Array>("bbox_x1")?,
            cols.get::<UInt32Array>("bbox_y1")?,
        ];
        let point_u = cols.get::<Float32Array>("point_u")?;
        let point_v = cols.get::<Float32Array>("point_v")?;
        let point_in_mask = cols.get::<BooleanArray>("point_in_mask")?;
        let score = cols.get::<Float32Array>("score")?;
        let margin = cols.get::<Float32Array>("margin")?;
        let stamp = cols.get::<UInt64Array>("stamp_ns")?;

        let mut targets = Vec::with_capacity(rows.len());
        for i in 0..rows.len() {
            let at = |name: &str| format!("targets[{i}].{name}");
            let status_str = status.value(i);
            let status = TargetStatus::parse(status_str).ok_or_else(|| {
                f.invalid(
                    &at("status"),
                    format!("`{status_str}` is not a target status"),
                )
            })?;
            let counts = rle.value(i);
            let counts = counts
                .as_any()
                .downcast_ref::<UInt32Array>()
                .filter(|c| c.null_count() == 0)
                .ok_or_else(|| f.invalid(&at("rle"), "runs must be non-null UInt32"))?;
            let mask =
                RleMask::from_counts(width.value(i), height.value(i), counts.values().to_vec())
                    .map_err(|e| f.invalid(&at("rle"), e.to_string()))?;
            let point = match (point_u.is_valid(i), point_v.is_valid(i)) {
                (true, true) => Some(PixelPoint::new(
                    f.finite(&at("point_u"), f64::from(point_u.value(i)))? as f32,
                    f.finite(&at("point_v"), f64::from(point_v.value(i)))? as f32,
                )),
                (false, false) => None,
                _ => return Err(f.invalid(&at("point"), "only one of point_u/point_v is set")),
            };
            let target = Target {
                slot: slot.value(i),
                status,
                mask,
                bbox: PixelBox {
                    x0: bbox[0].value(i),
                    y0: bbox[1].value(i),
                    x1: bbox[2].value(i),
                    y1: bbox[3].value(i),
                },
                point,
                point_in_mask: point_in_mask.value(i),
                score: f.finite(&at("score"), f64::from(score.value(i)))? as f32,
                margin: f.finite(&at("margin"), f64::from(margin.value(i)))? as f32,
                stamp_ns: stamp.value(i),
            };
            check_target(&target).map_err(|reason| f.invalid(&at("bbox"), reason))?;
            if targets.iter().any(|t: &Target| t.slot == target.slot) {
                return Err(f.invalid(&at("slot"), format!("slot {} appears twice", target.slot)));
            }
            targets.push(target);
        }
        Ok(Self {
            targets,
            stamp_ns: f.u64("stamp_ns")?,
            frame_seq: f.opt_u64("frame_seq")?,
            trigger_stamp_ns: f.opt_u64("trigger_stamp_ns")?,
        })
    }
}

/// Typed column access on the targets struct, with errors naming the column.
struct Columns<'a> {
    f: &'a Fields<'a>,
    rows: &'a StructArray,
}

impl Columns<'_> {
    fn get<T: Array + 'static>(&self, name: &str) -> Result<&T, DecodeError> {
        let column = self.rows.column_by_name(name).ok_or_else(|| {
            self.f
                .missing(&format!("column {name}"), std::any::type_name::<T>())
        })?;
        let typed = column.as_any().downcast_ref::<T>().ok_or_else(|| {
            self.f.invalid(
                name,
                format!("column has Arrow type {}", column.data_type()),
            )
        })?;
        // Only the point columns may be null (no fixation point found).
        if !name.starts_with("point_") && column.null_count() > 0 {
            return Err(self
                .f
                .invalid(name, format!("{} null entries", column.null_count())));
        }
        Ok(typed)
    }
}
