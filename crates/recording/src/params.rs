//! Exact, lossless JSON form of dora [`MetadataParameters`].
//!
//! Each parameter is written with `Parameter`'s own serde form (`{"Integer": 7}`,
//! `{"Timestamp": "2024-01-01T00:00:00.123456789Z"}`, …). JSON has no NaN or infinity, so a
//! `Float` / `ListFloat` holding a non-finite value is written as its IEEE-754 bit pattern
//! instead: `{"FloatBits": 9221120237041090560}` / `{"ListFloatBits": [...]}`. Finite floats are
//! written in shortest round-trip form and parsed with `serde_json`'s `float_roundtrip`, so every
//! value comes back bit for bit.

use dora_message::metadata::{MetadataParameters, Parameter};
use serde_json::{Map, Value};

const FLOAT_BITS: &str = "FloatBits";
const LIST_FLOAT_BITS: &str = "ListFloatBits";

/// Serialises parameters to the JSON stored under [`crate::format::PARAMETERS_KEY`].
pub fn parameters_to_json(parameters: &MetadataParameters) -> Result<String, serde_json::Error> {
    let mut map = Map::with_capacity(parameters.len());
    for (key, parameter) in parameters {
        let value = match parameter {
            Parameter::Float(f) if !f.is_finite() => tagged(FLOAT_BITS, f.to_bits().into()),
            Parameter::ListFloat(list) if list.iter().any(|f| !f.is_finite()) => tagged(
                LIST_FLOAT_BITS,
                list.iter().map(|f| Value::from(f.to_bits())).collect(),
            ),
            other => serde_json::to_value(other)?,
        };
        map.insert(key.clone(), value);
    }
    serde_json::to_string(&Value::Object(map))
}

/// Parses the JSON written by [`parameters_to_json`].
pub fn parameters_from_json(json: &str) -> Result<MetadataParameters, serde_json::Error> {
    let map: Map<String, Value> = serde_json::from_str(json)?;
    let mut parameters = MetadataParameters::new();
    for (key, value) in map {
        let parameter = match &value {
            Value::Object(obj) if obj.len() == 1 && obj.contains_key(FLOAT_BITS) => {
                let bits: u64 = serde_json::from_value(obj[FLOAT_BITS].clone())?;
                Parameter::Float(f64::from_bits(bits))
            }
            Value::Object(obj) if obj.len() == 1 && obj.contains_key(LIST_FLOAT_BITS) => {
                let bits: Vec<u64> = serde_json::from_value(obj[LIST_FLOAT_BITS].clone())?;
                Parameter::ListFloat(bits.into_iter().map(f64::from_bits).collect())
            }
            _ => serde_json::from_value(value)?,
        };
        parameters.insert(key, parameter);
    }
    Ok(parameters)
}

fn tagged(tag: &str, value: Value) -> Value {
    let mut map = Map::with_capacity(1);
    map.insert(tag.to_owned(), value);
    Value::Object(map)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{assert_same, every_variant};

    #[test]
    fn every_variant_round_trips_bit_exactly() -> Result<(), serde_json::Error> {
        let params = every_variant();
        let json = parameters_to_json(&params)?;
        let back = parameters_from_json(&json)?;
        assert_same(&params, &back);
        Ok(())
    }

    #[test]
    fn finite_values_use_the_plain_serde_form() -> Result<(), serde_json::Error> {
        let params = MetadataParameters::from([("w".to_owned(), Parameter::Integer(640))]);
        assert_eq!(parameters_to_json(&params)?, r#"{"w":{"Integer":640}}"#);
        Ok(())
    }
}
