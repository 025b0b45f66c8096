//! The user's spoken selection: a keyword and the target slot it addresses.

use std::sync::Arc;

use arrow::array::{Array, ArrayRef, StringArray};
use arrow::datatypes::DataType;

use crate::params::{Fields, ParamsBuilder};
use crate::{DecodeError, EncodeError, Encoded, Message, MetadataParameters};

/// A select event. Slot 0 is the object to manipulate, slot 1 the placement target, …;
/// re-triggering a slot replaces its target (dynamic intent steering).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Trigger {
    /// The keyword heard, e.g. `handover`.
    pub keyword: String,
    pub slot: u8,
    /// When the keyword was heard, in nanoseconds (the ego frames' clock).
    pub stamp_ns: u64,
}

/// Highest slot number accepted; the pipeline addresses a handful of targets at most.
pub const MAX_SLOT: u8 = 15;

impl Message for Trigger {
    fn encode(&self) -> Result<Encoded, EncodeError> {
        if self.keyword.trim().is_empty() || self.slot > MAX_SLOT {
            return Err(EncodeError::Invalid {
                kind: "trigger",
                field: "keyword/slot".into(),
                reason: format!(
                    "keyword {:?} must be non-empty and slot {} ≤ {MAX_SLOT}",
                    self.keyword, self.slot
                ),
            });
        }
        let parameters = ParamsBuilder::default()
            .int("slot", self.slot)
            .u64("stamp_ns", self.stamp_ns)
            .build();
        let array: ArrayRef = Arc::new(StringArray::from(vec![self.keyword.as_str()]));
        Ok(Encoded { array, parameters })
    }

    fn decode(
        topic: &str,
        array: &dyn Array,
        parameters: &MetadataParameters,
    ) -> Result<Self, DecodeError> {
        let f = Fields::new(topic, parameters);
        let keywords = f.payload::<StringArray>(array, &DataType::Utf8, "Utf8 [keyword]")?;
        if keywords.len() != 1 || keywords.null_count() > 0 {
            return Err(f.wrong_length("keyword", 1, keywords.len() - keywords.null_count()));
        }
        let keyword = keywords.value(0).trim();
        if keyword.is_empty() {
            return Err(f.invalid("keyword", "empty"));
        }
        Ok(Self {
            keyword: keyword.to_owned(),
            slot: f.int_in("slot", 0, i64::from(MAX_SLOT))? as u8,
            stamp_ns: f.u64("stamp_ns")?,
        })
    }
}
