//! Fixtures shared by the unit tests.

use dora_message::metadata::{MetadataParameters, Parameter};

pub(crate) fn every_variant() -> MetadataParameters {
    let ts = chrono::DateTime::from_timestamp(1_700_000_000, 123_456_789).expect("valid time");
    MetadataParameters::from([
        ("bool".to_owned(), Parameter::Bool(true)),
        ("int".to_owned(), Parameter::Integer(i64::MIN)),
        ("int_max".to_owned(), Parameter::Integer(i64::MAX)),
        (
            "string".to_owned(),
            Parameter::String("ünïcode \"q\"\n".to_owned()),
        ),
        (
            "list_int".to_owned(),
            Parameter::ListInt(vec![-1, 0, i64::MAX]),
        ),
        ("float".to_owned(), Parameter::Float(0.1 + 0.2)),
        (
            "float_tiny".to_owned(),
            Parameter::Float(f64::MIN_POSITIVE / 3.0),
        ),
        ("float_negzero".to_owned(), Parameter::Float(-0.0)),
        ("float_nan".to_owned(), Parameter::Float(f64::NAN)),
        ("float_inf".to_owned(), Parameter::Float(f64::NEG_INFINITY)),
        (
            "list_float".to_owned(),
            Parameter::ListFloat(vec![1.0 / 3.0, -2.5e-300]),
        ),
        (
            "list_float_inf".to_owned(),
            Parameter::ListFloat(vec![1.0, f64::INFINITY]),
        ),
        (
            "list_string".to_owned(),
            Parameter::ListString(vec!["a".into(), String::new()]),
        ),
        ("timestamp".to_owned(), Parameter::Timestamp(ts)),
    ])
}

/// Compares floats by bits so NaN == NaN and -0.0 != 0.0.
pub(crate) fn assert_same(a: &MetadataParameters, b: &MetadataParameters) {
    assert_eq!(a.len(), b.len());
    for ((ka, va), (kb, vb)) in a.iter().zip(b) {
        assert_eq!(ka, kb);
        match (va, vb) {
            (Parameter::Float(x), Parameter::Float(y)) => {
                assert_eq!(x.to_bits(), y.to_bits(), "{ka}")
            }
            (Parameter::ListFloat(x), Parameter::ListFloat(y)) => {
                let x: Vec<u64> = x.iter().map(|f| f.to_bits()).collect();
                let y: Vec<u64> = y.iter().map(|f| f.to_bits()).collect();
                assert_eq!(x, y, "{ka}");
            }
            _ => assert_eq!(va, vb, "{ka}"),
        }
    }
}
