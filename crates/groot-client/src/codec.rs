//! msgpack messages as GR00T's `MsgSerializer` writes them: maps with string keys, numpy arrays
//! as `{"__ndarray_class__": true, "as_npy": <bytes of np.save>}`.

use std::io::Cursor;

use ndarray::{ArrayD, IxDyn};
use ndarray_npy::{ReadNpyExt, WriteNpyExt};

use crate::GrootError;

pub use rmpv::Value;

/// A numpy array of one of the element types the G1 observation and actions use.
#[derive(Debug, Clone, PartialEq)]
pub enum Array {
    U8(ArrayD<u8>),
    F32(ArrayD<f32>),
    F64(ArrayD<f64>),
}

impl Array {
    pub fn shape(&self) -> &[usize] {
        match self {
            Array::U8(a) => a.shape(),
            Array::F32(a) => a.shape(),
            Array::F64(a) => a.shape(),
        }
    }

    /// The values as f32 (row-major), whatever the element type.
    pub fn to_f32(&self) -> Vec<f32> {
        match self {
            Array::U8(a) => a.iter().map(|&v| f32::from(v)).collect(),
            Array::F32(a) => a.iter().copied().collect(),
            Array::F64(a) => a.iter().map(|&v| v as f32).collect(),
        }
    }

    /// `values` in `shape` (row-major).
    pub fn f32(shape: &[usize], values: Vec<f32>) -> Result<Self, GrootError> {
        ArrayD::from_shape_vec(IxDyn(shape), values)
            .map(Array::F32)
            .map_err(|e| GrootError::Codec(format!("array of shape {shape:?}: {e}")))
    }

    /// The `.npy` bytes numpy's `np.save` writes.
    pub fn to_npy(&self) -> Result<Vec<u8>, GrootError> {
        let mut out = Vec::new();
        let result = match self {
            Array::U8(a) => a.write_npy(&mut out),
            Array::F32(a) => a.write_npy(&mut out),
            Array::F64(a) => a.write_npy(&mut out),
        };
        result.map_err(|e| GrootError::Codec(format!("writing .npy: {e}")))?;
        Ok(out)
    }

    /// Reads `.npy` bytes of u8, f32 or f64 elements (other types: an error naming them).
    pub fn from_npy(bytes: &[u8]) -> Result<Self, GrootError> {
        if let Ok(a) = ArrayD::<f32>::read_npy(Cursor::new(bytes)) {
            return Ok(Array::F32(a));
        }
        if let Ok(a) = ArrayD::<f64>::read_npy(Cursor::new(bytes)) {
            return Ok(Array::F64(a));
        }
        match ArrayD::<u8>::read_npy(Cursor::new(bytes)) {
            Ok(a) => Ok(Array::U8(a)),
            Err(e) => Err(GrootError::Codec(format!(
                "an .npy array that is not u8, f32 or f64 (or not .npy at all): {e}"
            ))),
        }
    }

    /// `{"__ndarray_class__": true, "as_npy": …}`.
    pub fn to_value(&self) -> Result<Value, GrootError> {
        Ok(Value::Map(vec![
            (NDARRAY_KEY.into(), Value::Boolean(true)),
            ("as_npy".into(), Value::Binary(self.to_npy()?)),
        ]))
    }

    /// The array a value encodes, `None` when it is not an encoded array.
    pub fn from_value(value: &Value) -> Option<Result<Self, GrootError>> {
        get(value, NDARRAY_KEY)?;
        Some(match get(value, "as_npy") {
            Some(Value::Binary(bytes)) => Self::from_npy(bytes),
            _ => Err(GrootError::Codec(
                "an __ndarray_class__ map without binary `as_npy`".into(),
            )),
        })
    }
}

const NDARRAY_KEY: &str = "__ndarray_class__";

/// The value under string key `key` of a map (`None` for other values or keys).
pub fn get<'a>(value: &'a Value, key: &str) -> Option<&'a Value> {
    value
        .as_map()?
        .iter()
        .find(|(k, _)| k.as_str() == Some(key))
        .map(|(_, v)| v)
}

/// A map with string keys, in the given order.
pub fn map(entries: Vec<(&str, Value)>) -> Value {
    Value::Map(
        entries
            .into_iter()
            .map(|(k, v)| (Value::from(k), v))
            .collect(),
    )
}

pub fn to_bytes(value: &Value) -> Result<Vec<u8>, GrootError> {
    let mut out = Vec::new();
    rmpv::encode::write_value(&mut out, value)
        .map_err(|e| GrootError::Codec(format!("encoding msgpack: {e}")))?;
    Ok(out)
}

pub fn from_bytes(bytes: &[u8]) -> Result<Value, GrootError> {
    let mut cursor = Cursor::new(bytes);
    let value = rmpv::decode::read_value(&mut cursor)
        .map_err(|e| GrootError::Codec(format!("decoding msgpack ({} bytes): {e}", bytes.len())))?;
    if cursor.position() as usize != bytes.len() {
        return Err(GrootError::Codec(format!(
            "{} bytes after the msgpack message",
            bytes.len() - cursor.position() as usize
        )));
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_round_trip_through_npy_and_msgpack() {
        let a = Array::f32(&[2, 3], vec![0.0, 1.5, -2.0, 3.25, 4.0, 5.0]).unwrap();
        let img =
            Array::U8(ArrayD::from_shape_vec(IxDyn(&[1, 2, 2, 3]), (0..12).collect()).unwrap());
        let msg = map(vec![
            ("a", a.to_value().unwrap()),
            ("img", img.to_value().unwrap()),
        ]);
        let back = from_bytes(&to_bytes(&msg).unwrap()).unwrap();
        assert_eq!(
            Array::from_value(get(&back, "a").unwrap())
                .unwrap()
                .unwrap(),
            a
        );
        assert_eq!(
            Array::from_value(get(&back, "img").unwrap())
                .unwrap()
                .unwrap(),
            img
        );
        // numpy's header, as np.save writes it.
        let npy = a.to_npy().unwrap();
        assert_eq!(&npy[..6], b"\x93NUMPY");
        let header = String::from_utf8_lossy(&npy[10..]);
        assert!(
            header.contains("'descr': '<f4'") && header.contains("(2, 3)"),
            "{header}"
        );
        assert!(Array::from_value(&Value::from(3)).is_none());
        assert!(from_bytes(&[0x92, 0x01]).is_err(), "a truncated array");
        assert!(
            from_bytes(&[0x01, 0x02]).is_err(),
            "bytes after the message"
        );
    }
}
