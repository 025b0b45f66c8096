//! Re-stamping a replayed recording onto the clock of the graph it is replayed into.
//!
//! Every `stamp_ns` in a running gaze2act graph is on one clock, the host's UNIX time
//! (docs/ARCHITECTURE.md, "One clock per session"). A recording keeps the stamps of its own
//! session: another day's UNIX time, or a simulator's clock that starts near zero and may run
//! slower or faster than the wall clock. Replayed as they are, those stamps cannot be paired
//! with what live stages stamp now (the policy pairs a frame with the robot's state by time).
//!
//! [`StampMap`] maps each recorded stamp to *when the replayer sends it*: the recorded stamps
//! are matched to the recorder's receive times (`log_time`), which the replayer reproduces, so
//! a re-stamped message carries (about) the host time at which it goes out, whatever clock it
//! was stamped on. The map is monotonic and strictly increasing, so messages that shared a stamp
//! still share one (a frame, its gaze and its ground truth), and their order is kept (a trigger
//! between two frames stays between them).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, StructArray, UInt64Array};
use gaze2act_messages::{MetadataParameters, Parameter};

use crate::{RecordingError, RecordingReader};

/// The metadata key of a message's capture stamp.
pub const STAMP_KEY: &str = "stamp_ns";
/// Metadata keys ending so refer to another message's stamp (`trigger_stamp_ns`, …).
pub const STAMP_SUFFIX: &str = "_stamp_ns";
/// Where a re-stamped message keeps the stamp it was recorded with.
pub const RECORDED_STAMP_KEY: &str = "recorded_stamp_ns";

/// Recorded stamp → replay offset (ns after the pass's first message is due, at speed 1).
#[derive(Debug, Clone, Default)]
pub struct StampMap {
    /// `(recorded stamp, offset)`, both strictly increasing.
    knots: Vec<(u64, u64)>,
}

impl StampMap {
    /// Builds the map from `(recorded stamp, log time)` pairs of the replayed messages;
    /// `first_log_ns` is the log time of the first replayed message (the schedule's origin).
    ///
    /// Each stamp maps to the earliest log time it was seen at; the offsets are then made
    /// non-decreasing in the stamp (a late arrival never pulls an earlier stamp back) and
    /// strictly increasing by at least 1 ns, so that distinct stamps stay distinct.
    pub fn from_pairs(pairs: impl IntoIterator<Item = (u64, u64)>, first_log_ns: u64) -> Self {
        let mut earliest: BTreeMap<u64, u64> = BTreeMap::new();
        for (stamp, log) in pairs {
            let e = earliest.entry(stamp).or_insert(log);
            *e = (*e).min(log);
        }
        let mut knots = Vec::with_capacity(earliest.len());
        let mut last: Option<u64> = None;
        for (stamp, log) in earliest {
            let mut offset = log.saturating_sub(first_log_ns);
            if let Some(prev) = last {
                offset = offset.max(prev + 1);
            }
            knots.push((stamp, offset));
            last = Some(offset);
        }
        Self { knots }
    }

    /// Scans the messages of `path` whose topic `replayed` accepts (the readable part of a
    /// damaged file), pairing each `stamp_ns` with its log time.
    pub fn scan(path: &Path, replayed: impl Fn(&str) -> bool) -> Result<Self, RecordingError> {
        let mut pairs = Vec::new();
        let mut first_log_ns = None;
        for item in RecordingReader::open(path)? {
            let msg = match item {
                Ok(msg) => msg,
                Err(RecordingError::Damaged { .. }) => break,
                Err(_) => continue,
            };
            if !replayed(&msg.topic) {
                continue;
            }
            first_log_ns.get_or_insert(msg.log_time_ns);
            if let Some(Parameter::Integer(stamp)) = msg.parameters.get(STAMP_KEY)
                && let Ok(stamp) = u64::try_from(*stamp)
            {
                pairs.push((stamp, msg.log_time_ns));
            }
        }
        Ok(Self::from_pairs(pairs, first_log_ns.unwrap_or(0)))
    }

    /// The number of distinct recorded stamps.
    pub fn len(&self) -> usize {
        self.knots.len()
    }

    pub fn is_empty(&self) -> bool {
        self.knots.is_empty()
    }

    /// The replay offset of a recorded stamp: exact at a known stamp, linear between two, and
    /// at the recorded rate (slope 1) before the first or after the last.
    pub fn offset_of(&self, stamp: u64) -> u64 {
        let (Some(&first), Some(&last)) = (self.knots.first(), self.knots.last()) else {
            return 0;
        };
        if stamp <= first.0 {
            return first.1.saturating_sub(first.0 - stamp);
        }
        if stamp >= last.0 {
            return last.1.saturating_add(stamp - last.0);
        }
        let i = self.knots.partition_point(|&(s, _)| s < stamp);
        let (s1, o1) = self.knots[i];
        if s1 == stamp {
            return o1;
        }
        let (s0, o0) = self.knots[i - 1];
        let w = (stamp - s0) as f64 / (s1 - s0) as f64;
        o0 + ((o1 - o0) as f64 * w).round() as u64
    }
}

/// Re-stamps the messages of one replay pass: `new = anchor + offset(recorded) / speed`, where
/// `anchor` is the host time (UNIX ns) at which the pass's first message was due.
#[derive(Debug, Clone)]
pub struct Restamper<'a> {
    map: &'a StampMap,
    anchor_ns: u64,
    /// 1 at speed 0 (as fast as possible): the stamps then keep the recorded spacing.
    speed: f64,
}

impl<'a> Restamper<'a> {
    pub fn new(map: &'a StampMap, anchor_ns: u64, speed: f64) -> Self {
        let speed = if speed > 0.0 && speed.is_finite() {
            speed
        } else {
            1.0
        };
        Self {
            map,
            anchor_ns,
            speed,
        }
    }

    /// The live stamp of a recorded one.
    pub fn stamp(&self, recorded: u64) -> u64 {
        let offset = self.map.offset_of(recorded) as f64 / self.speed;
        self.anchor_ns.saturating_add(offset.round() as u64)
    }

    /// Re-stamps one message in place: `stamp_ns` (the original kept as
    /// [`RECORDED_STAMP_KEY`]), every other `…_stamp_ns` key, and a `stamp_ns` column of a
    /// struct payload (the per-slot stamps of `targets`). Other values are left as they are.
    pub fn apply(&self, parameters: &mut MetadataParameters, array: ArrayRef) -> ArrayRef {
        if let Some(Parameter::Integer(recorded)) = parameters.get(STAMP_KEY).cloned() {
            parameters.insert(RECORDED_STAMP_KEY.to_owned(), Parameter::Integer(recorded));
        }
        for (key, value) in parameters.iter_mut() {
            let is_stamp = key == STAMP_KEY
                || (key.ends_with(STAMP_SUFFIX) && key.as_str() != RECORDED_STAMP_KEY);
            if let (true, Parameter::Integer(v)) = (is_stamp, value)
                && let Ok(recorded) = u64::try_from(*v)
            {
                *v = i64::try_from(self.stamp(recorded)).unwrap_or(i64::MAX);
            }
        }
        self.restamp_struct_column(array)
    }

    fn restamp_struct_column(&self, array: ArrayRef) -> ArrayRef {
        let Some(rows) = array.as_any().downcast_ref::<StructArray>() else {
            return array;
        };
        let Some(index) = rows.column_names().iter().position(|n| *n == STAMP_KEY) else {
            return array;
        };
        let Some(stamps) = rows.column(index).as_any().downcast_ref::<UInt64Array>() else {
            return array;
        };
        let restamped: UInt64Array = stamps.iter().map(|s| s.map(|s| self.stamp(s))).collect();
        let mut columns = rows.columns().to_vec();
        columns[index] = Arc::new(restamped);
        match StructArray::try_new(rows.fields().clone(), columns, rows.nulls().cloned()) {
            Ok(a) => Arc::new(a),
            Err(_) => array,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{Float32Array, StringArray};
    use arrow::datatypes::{DataType, Field};

    const MS: u64 = 1_000_000;

    /// A simulator recording: stamps every 100 ms of simulated time, received every 300 ms of
    /// wall time (the scene rendered at a third of real time).
    fn slow_sim() -> StampMap {
        let pairs = (0..10u64).map(|i| (i * 100 * MS, 1_000_000 * MS + i * 300 * MS));
        StampMap::from_pairs(pairs, 1_000_000 * MS)
    }

    #[test]
    fn stamps_follow_the_replayed_wall_clock_not_the_recorded_one() {
        let map = slow_sim();
        let live = Restamper::new(&map, 5_000 * MS, 1.0);
        assert_eq!(live.stamp(0), 5_000 * MS);
        assert_eq!(live.stamp(900 * MS), 5_000 * MS + 2_700 * MS);
        // Twice as fast: half the spacing.
        let fast = Restamper::new(&map, 5_000 * MS, 2.0);
        assert_eq!(fast.stamp(900 * MS), 5_000 * MS + 1_350 * MS);
    }

    #[test]
    fn order_and_equality_are_kept() {
        let map = slow_sim();
        let live = Restamper::new(&map, 0, 1.0);
        // A trigger at 250 ms (between the frames at 200 and 300 ms) stays between them.
        let (a, t, b) = (
            live.stamp(200 * MS),
            live.stamp(250 * MS),
            live.stamp(300 * MS),
        );
        assert!(a < t && t < b, "{a} {t} {b}");
        assert_eq!(live.stamp(200 * MS), a);
        // Before the first and after the last: the recorded spacing.
        assert_eq!(live.stamp(1_000 * MS), 2_700 * MS + 100 * MS);
    }

    #[test]
    fn late_and_repeated_arrivals_keep_the_map_strictly_increasing() {
        // Stamp 20 first arrived before stamp 10; stamp 30 twice.
        let map = StampMap::from_pairs([(10, 500), (20, 400), (30, 900), (30, 600)], 400);
        assert_eq!(map.len(), 3);
        let offsets: Vec<u64> = [10, 20, 30].iter().map(|&s| map.offset_of(s)).collect();
        assert_eq!(offsets, vec![100, 101, 200]);
    }

    #[test]
    fn metadata_and_struct_stamps_are_rewritten_and_the_original_kept() {
        let map = slow_sim();
        let live = Restamper::new(&map, 7_000 * MS, 1.0);
        let mut params = MetadataParameters::from([
            ("stamp_ns".to_owned(), Parameter::Integer((300 * MS) as i64)),
            (
                "trigger_stamp_ns".to_owned(),
                Parameter::Integer((100 * MS) as i64),
            ),
            ("seq".to_owned(), Parameter::Integer(3)),
        ]);
        let rows = StructArray::from(vec![
            (
                Arc::new(Field::new("stamp_ns", DataType::UInt64, false)),
                Arc::new(UInt64Array::from(vec![300 * MS])) as ArrayRef,
            ),
            (
                Arc::new(Field::new("keyword", DataType::Utf8, false)),
                Arc::new(StringArray::from(vec!["handover"])) as ArrayRef,
            ),
        ]);
        let out = live.apply(&mut params, Arc::new(rows));
        let int = |k: &str| match params.get(k) {
            Some(Parameter::Integer(v)) => *v as u64,
            other => panic!("{k}: {other:?}"),
        };
        assert_eq!(int("stamp_ns"), 7_000 * MS + 900 * MS);
        assert_eq!(int("trigger_stamp_ns"), 7_000 * MS + 300 * MS);
        assert_eq!(int(RECORDED_STAMP_KEY), 300 * MS);
        assert_eq!(int("seq"), 3);
        let rows = out.as_any().downcast_ref::<StructArray>().expect("struct");
        let stamps = rows
            .column_by_name("stamp_ns")
            .and_then(|c| c.as_any().downcast_ref::<UInt64Array>())
            .expect("stamps");
        assert_eq!(stamps.value(0), 7_000 * MS + 900 * MS);
        // Other payloads pass through untouched.
        let plain: ArrayRef = Arc::new(Float32Array::from(vec![1.0, 2.0]));
        let same = live.apply(&mut MetadataParameters::new(), plain.clone());
        assert_eq!(same.to_data(), plain.to_data());
    }
}
