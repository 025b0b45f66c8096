//! Errors of encoding and decoding messages. Each names the topic and the field at fault.

/// A received message broke its contract. The node that sees it logs it and drops the message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("{topic}: metadata `{field}` is missing (expected {expected})")]
    MissingField {
        topic: String,
        field: String,
        expected: &'static str,
    },
    #[error("{topic}: metadata `{field}` has the wrong type: expected {expected}, found {found}")]
    WrongType {
        topic: String,
        field: String,
        expected: &'static str,
        found: String,
    },
    #[error("{topic}: payload has Arrow type {found}, expected {expected}")]
    WrongDataType {
        topic: String,
        expected: &'static str,
        found: String,
    },
    #[error("{topic}: `{field}` has length {found}, expected {expected}")]
    WrongLength {
        topic: String,
        field: String,
        expected: usize,
        found: usize,
    },
    #[error("{topic}: `{field}` is not finite ({value})")]
    NotFinite {
        topic: String,
        field: String,
        value: f64,
    },
    #[error("{topic}: `{field}` is invalid: {reason}")]
    Invalid {
        topic: String,
        field: String,
        reason: String,
    },
}

/// A value could not be encoded because it breaks the contract it would be sent under.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error("cannot encode {kind}: `{field}` is invalid: {reason}")]
    Invalid {
        kind: &'static str,
        field: String,
        reason: String,
    },
    #[error("cannot encode {kind}: {source}")]
    Arrow {
        kind: &'static str,
        source: arrow::error::ArrowError,
    },
}
