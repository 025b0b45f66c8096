//! Typed access to dora metadata parameters, producing [`DecodeError`]s that name topic and field.

use crate::{DecodeError, MetadataParameters, Parameter};

/// The topic being decoded plus its parameters; every accessor names both in its errors.
/// Public so that contracts defined beside their stage (e.g. `gaze2act_aria::EyeGaze`) decode
/// with the same checks and messages.
pub struct Fields<'a> {
    pub topic: &'a str,
    params: &'a MetadataParameters,
}

fn type_name(p: &Parameter) -> String {
    match p {
        Parameter::Bool(_) => "bool",
        Parameter::Integer(_) => "integer",
        Parameter::String(_) => "string",
        Parameter::ListInt(_) => "list of integers",
        Parameter::Float(_) => "float",
        Parameter::ListFloat(_) => "list of floats",
        Parameter::ListString(_) => "list of strings",
        Parameter::Timestamp(_) => "timestamp",
    }
    .to_owned()
}

impl<'a> Fields<'a> {
    pub fn new(topic: &'a str, params: &'a MetadataParameters) -> Self {
        Self { topic, params }
    }

    pub fn missing(&self, field: &str, expected: &'static str) -> DecodeError {
        DecodeError::MissingField {
            topic: self.topic.to_owned(),
            field: field.to_owned(),
            expected,
        }
    }

    pub fn invalid(&self, field: &str, reason: impl Into<String>) -> DecodeError {
        DecodeError::Invalid {
            topic: self.topic.to_owned(),
            field: field.to_owned(),
            reason: reason.into(),
        }
    }

    pub fn wrong_length(&self, field: &str, expected: usize, found: usize) -> DecodeError {
        DecodeError::WrongLength {
            topic: self.topic.to_owned(),
            field: field.to_owned(),
            expected,
            found,
        }
    }

    pub fn wrong_data_type(
        &self,
        expected: &'static str,
        found: &arrow::datatypes::DataType,
    ) -> DecodeError {
        DecodeError::WrongDataType {
            topic: self.topic.to_owned(),
            expected,
            found: found.to_string(),
        }
    }

    /// The payload as the Arrow array type `A` of `data_type`; `expected` describes it in the
    /// error (e.g. `"Float32 [u, v]"`). Length and nulls are the caller's to check.
    pub fn payload<'b, A: arrow::array::Array + 'static>(
        &self,
        array: &'b dyn arrow::array::Array,
        data_type: &arrow::datatypes::DataType,
        expected: &'static str,
    ) -> Result<&'b A, DecodeError> {
        array
            .as_any()
            .downcast_ref::<A>()
            .filter(|_| array.data_type() == data_type)
            .ok_or_else(|| self.wrong_data_type(expected, array.data_type()))
    }

    /// Checks that a float is finite; `field` names it in the error.
    pub fn finite(&self, field: &str, value: f64) -> Result<f64, DecodeError> {
        if value.is_finite() {
            Ok(value)
        } else {
            Err(DecodeError::NotFinite {
                topic: self.topic.to_owned(),
                field: field.to_owned(),
                value,
            })
        }
    }

    pub fn get(&self, field: &str) -> Option<&'a Parameter> {
        self.params.get(field)
    }

    fn wrong_type(&self, field: &str, expected: &'static str, found: &Parameter) -> DecodeError {
        DecodeError::WrongType {
            topic: self.topic.to_owned(),
            field: field.to_owned(),
            expected,
            found: type_name(found),
        }
    }

    pub fn opt_int(&self, field: &str) -> Result<Option<i64>, DecodeError> {
        match self.get(field) {
            None => Ok(None),
            Some(Parameter::Integer(v)) => Ok(Some(*v)),
            Some(other) => Err(self.wrong_type(field, "integer", other)),
        }
    }

    /// A required integer in `lo..=hi`.
    pub fn int_in(&self, field: &str, lo: i64, hi: i64) -> Result<i64, DecodeError> {
        let v = self
            .opt_int(field)?
            .ok_or_else(|| self.missing(field, "integer"))?;
        self.check_range(field, v, lo, hi)
    }

    pub fn opt_int_in(&self, field: &str, lo: i64, hi: i64) -> Result<Option<i64>, DecodeError> {
        self.opt_int(field)?
            .map(|v| self.check_range(field, v, lo, hi))
            .transpose()
    }

    fn check_range(&self, field: &str, v: i64, lo: i64, hi: i64) -> Result<i64, DecodeError> {
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(self.invalid(field, format!("{v} is outside {lo}..={hi}")))
        }
    }

    /// A required non-negative timestamp or counter.
    pub fn u64(&self, field: &str) -> Result<u64, DecodeError> {
        Ok(self.int_in(field, 0, i64::MAX)? as u64)
    }

    pub fn opt_u64(&self, field: &str) -> Result<Option<u64>, DecodeError> {
        Ok(self.opt_int_in(field, 0, i64::MAX)?.map(|v| v as u64))
    }

    pub fn opt_float(&self, field: &str) -> Result<Option<f64>, DecodeError> {
        match self.get(field) {
            None => Ok(None),
            Some(Parameter::Float(v)) => self.finite(field, *v).map(Some),
            // Integers are accepted where floats are expected (YAML/JSON writers drop the `.0`).
            Some(Parameter::Integer(v)) => Ok(Some(*v as f64)),
            Some(other) => Err(self.wrong_type(field, "float", other)),
        }
    }

    pub fn float(&self, field: &str) -> Result<f64, DecodeError> {
        self.opt_float(field)?
            .ok_or_else(|| self.missing(field, "float"))
    }

    pub fn opt_str(&self, field: &str) -> Result<Option<&'a str>, DecodeError> {
        match self.get(field) {
            None => Ok(None),
            Some(Parameter::String(v)) => Ok(Some(v.as_str())),
            Some(other) => Err(self.wrong_type(field, "string", other)),
        }
    }

    pub fn str(&self, field: &str) -> Result<&'a str, DecodeError> {
        self.opt_str(field)?
            .ok_or_else(|| self.missing(field, "string"))
    }

    pub fn list_str(&self, field: &str) -> Result<&'a [String], DecodeError> {
        match self.get(field) {
            None => Err(self.missing(field, "list of strings")),
            Some(Parameter::ListString(v)) => Ok(v),
            Some(other) => Err(self.wrong_type(field, "list of strings", other)),
        }
    }

    pub fn list_int(&self, field: &str) -> Result<&'a [i64], DecodeError> {
        match self.get(field) {
            None => Err(self.missing(field, "list of integers")),
            Some(Parameter::ListInt(v)) => Ok(v),
            Some(other) => Err(self.wrong_type(field, "list of integers", other)),
        }
    }

    pub fn list_float(&self, field: &str) -> Result<Vec<f64>, DecodeError> {
        let values = match self.get(field) {
            None => return Err(self.missing(field, "list of floats")),
            Some(Parameter::ListFloat(v)) => v.clone(),
            Some(Parameter::ListInt(v)) => v.iter().map(|&i| i as f64).collect(),
            Some(other) => return Err(self.wrong_type(field, "list of floats", other)),
        };
        for (i, &v) in values.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), v)?;
        }
        Ok(values)
    }
}

/// Builds parameter maps with the integer/float/string conventions of the contracts.
#[derive(Default)]
pub struct ParamsBuilder(MetadataParameters);

impl ParamsBuilder {
    pub fn int(mut self, key: &str, v: impl Into<i64>) -> Self {
        self.0.insert(key.to_owned(), Parameter::Integer(v.into()));
        self
    }
    /// Unsigned counters and nanosecond stamps; saturate rather than wrap past i64::MAX.
    pub fn u64(self, key: &str, v: u64) -> Self {
        self.int(key, i64::try_from(v).unwrap_or(i64::MAX))
    }
    pub fn float(mut self, key: &str, v: f64) -> Self {
        self.0.insert(key.to_owned(), Parameter::Float(v));
        self
    }
    pub fn str(mut self, key: &str, v: &str) -> Self {
        self.0
            .insert(key.to_owned(), Parameter::String(v.to_owned()));
        self
    }
    pub fn list_str(mut self, key: &str, v: Vec<String>) -> Self {
        self.0.insert(key.to_owned(), Parameter::ListString(v));
        self
    }
    pub fn list_int(mut self, key: &str, v: Vec<i64>) -> Self {
        self.0.insert(key.to_owned(), Parameter::ListInt(v));
        self
    }
    pub fn list_float(mut self, key: &str, v: Vec<f64>) -> Self {
        self.0.insert(key.to_owned(), Parameter::ListFloat(v));
        self
    }
    pub fn build(self) -> MetadataParameters {
        self.0
    }
}
