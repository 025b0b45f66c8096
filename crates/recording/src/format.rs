//! The on-disk layout: channel names, metadata keys and the `dora-arrow-ipc` payload codec.

use std::io::Cursor;
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, RecordBatch};
use arrow::datatypes::{Field, Schema};
use arrow::ipc::reader::StreamReader;
use arrow::ipc::writer::StreamWriter;
use dora_message::metadata::MetadataParameters;

use crate::params::{parameters_from_json, parameters_to_json};

/// Message encoding of the channels that hold dora messages.
pub const MESSAGE_ENCODING: &str = "dora-arrow-ipc";
/// Arrow schema metadata key holding the JSON of the message's [`MetadataParameters`].
pub const PARAMETERS_KEY: &str = "dora.parameters";
/// Name of the single column of the stored record batch.
pub const PAYLOAD_COLUMN: &str = "payload";
/// Channel metadata key: the dora output the topic was received from (`node/output`).
pub const SOURCE_KEY: &str = "dora.source";
/// Channel metadata key: the Arrow data type of the payloads, as Arrow displays it.
pub const DATA_TYPE_KEY: &str = "dora.data_type";
/// Channel metadata key on Foxglove image channels: the dora topic they mirror.
pub const MIRRORS_KEY: &str = "dora.mirrors";
/// Suffix of the Foxglove image channel that mirrors an image topic.
pub const FOXGLOVE_SUFFIX: &str = "/foxglove";
/// MCAP header profile written by [`crate::RecordingWriter`].
pub const PROFILE: &str = "gaze2act-dora";

/// Encodes one dora message as an Arrow IPC stream: schema (with the parameters in its
/// custom metadata) followed by one single-column record batch holding `array`.
pub fn encode_payload(
    array: &dyn Array,
    parameters: &MetadataParameters,
) -> Result<Vec<u8>, PayloadError> {
    let json = parameters_to_json(parameters).map_err(PayloadError::Parameters)?;
    let field = Field::new(PAYLOAD_COLUMN, array.data_type().clone(), true);
    let schema = Arc::new(
        Schema::new(vec![field]).with_metadata(std::collections::HashMap::from([(
            PARAMETERS_KEY.to_owned(),
            json,
        )])),
    );
    let column: ArrayRef = arrow::array::make_array(array.to_data());
    let batch = RecordBatch::try_new(schema.clone(), vec![column]).map_err(PayloadError::Arrow)?;
    let mut buf = Vec::with_capacity(array.get_array_memory_size() + 512);
    let mut writer = StreamWriter::try_new(&mut buf, &schema).map_err(PayloadError::Arrow)?;
    writer.write(&batch).map_err(PayloadError::Arrow)?;
    writer.finish().map_err(PayloadError::Arrow)?;
    drop(writer);
    Ok(buf)
}

/// Decodes a payload written by [`encode_payload`].
pub fn decode_payload(bytes: &[u8]) -> Result<(ArrayRef, MetadataParameters), PayloadError> {
    let mut reader =
        StreamReader::try_new(Cursor::new(bytes), None).map_err(PayloadError::Arrow)?;
    let schema = reader.schema();
    let parameters = match schema.metadata().get(PARAMETERS_KEY) {
        Some(json) => parameters_from_json(json).map_err(PayloadError::Parameters)?,
        None => MetadataParameters::new(),
    };
    let batch = reader
        .next()
        .ok_or(PayloadError::Shape("the IPC stream holds no record batch"))?
        .map_err(PayloadError::Arrow)?;
    if batch.num_columns() != 1 {
        return Err(PayloadError::Shape(
            "the record batch must have exactly one column",
        ));
    }
    Ok((batch.column(0).clone(), parameters))
}

/// Why a payload could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum PayloadError {
    /// Arrow IPC failed.
    #[error("Arrow IPC: {0}")]
    Arrow(#[source] arrow::error::ArrowError),
    /// The parameters JSON is invalid.
    #[error("metadata parameters: {0}")]
    Parameters(#[source] serde_json::Error),
    /// The stream is valid Arrow but not shaped like a dora message.
    #[error("{0}")]
    Shape(&'static str),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{assert_same, every_variant};
    use arrow::array::{Float32Array, Int64Array, StringArray, StructArray, UInt8Array};
    use arrow::datatypes::DataType;

    fn arrays() -> Vec<ArrayRef> {
        let ints: ArrayRef = Arc::new(Int64Array::from(vec![Some(1), None, Some(-3)]));
        let strs: ArrayRef = Arc::new(StringArray::from(vec![Some("a"), None, Some("ccc")]));
        let strukt = StructArray::from(vec![
            (Arc::new(Field::new("slot", DataType::Int64, true)), ints),
            (Arc::new(Field::new("name", DataType::Utf8, true)), strs),
        ]);
        vec![
            Arc::new(UInt8Array::from((0..=255u8).collect::<Vec<_>>())),
            Arc::new(UInt8Array::from(Vec::<u8>::new())),
            Arc::new(Float32Array::from(vec![1.5, f32::NAN, -0.0])),
            Arc::new(StringArray::from(vec!["keyword", "ünï"])),
            Arc::new(strukt),
            Arc::new(arrow::array::NullArray::new(0)),
            // A slice with an offset must come back as just the slice.
            Arc::new(UInt8Array::from(vec![9u8, 8, 7, 6, 5]).slice(1, 3)),
        ]
    }

    #[test]
    fn arrays_and_parameters_round_trip() -> Result<(), PayloadError> {
        let params = every_variant();
        for array in arrays() {
            let bytes = encode_payload(&array, &params)?;
            let (back, back_params) = decode_payload(&bytes)?;
            assert_eq!(back.to_data(), array.to_data(), "{:?}", array.data_type());
            assert_same(&params, &back_params);
        }
        Ok(())
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        assert!(decode_payload(b"").is_err());
        assert!(decode_payload(&[0xff; 64]).is_err());
    }
}
