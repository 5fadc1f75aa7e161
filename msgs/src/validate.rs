//! Checking messages that arrived from the network.

use std::fmt;

/// Why a received message was rejected. `field` names the offending field with a path such as
/// `"hull[2].x"` or `"values"`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ValidationError {
    /// A float that must be finite is NaN or infinite.
    NotFinite { field: String },
    /// A sequence has the wrong length.
    Length { field: String, expected: usize, actual: usize },
    /// A sequence is shorter than it must be.
    TooShort { field: String, min: usize, actual: usize },
    /// A sequence or string is longer than its documented bound.
    TooLong { field: String, max: usize, actual: usize },
    /// A value is outside its allowed range.
    OutOfRange { field: String, detail: String },
}

impl ValidationError {
    /// The field path this error is about.
    pub fn field(&self) -> &str {
        match self {
            ValidationError::NotFinite { field }
            | ValidationError::Length { field, .. }
            | ValidationError::TooShort { field, .. }
            | ValidationError::TooLong { field, .. }
            | ValidationError::OutOfRange { field, .. } => field,
        }
    }
}

impl fmt::Display for ValidationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ValidationError::NotFinite { field } => write!(f, "{field}: not a finite number"),
            ValidationError::Length { field, expected, actual } => {
                write!(f, "{field}: length {actual}, expected {expected}")
            }
            ValidationError::TooShort { field, min, actual } => {
                write!(f, "{field}: length {actual}, need at least {min}")
            }
            ValidationError::TooLong { field, max, actual } => {
                write!(f, "{field}: length {actual}, at most {max} allowed")
            }
            ValidationError::OutOfRange { field, detail } => write!(f, "{field}: {detail}"),
        }
    }
}

impl std::error::Error for ValidationError {}

/// Sanity checks for a message received from the network: finite numbers where numbers must be
/// finite, consistent lengths, values in range. Returns the first problem found.
pub trait Validate {
    fn validate(&self) -> Result<(), ValidationError>;
}

pub(crate) fn finite(field: &str, v: f64) -> Result<(), ValidationError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ValidationError::NotFinite { field: field.to_owned() })
    }
}

pub(crate) fn finite_all(field: &str, vs: &[f64]) -> Result<(), ValidationError> {
    match vs.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(ValidationError::NotFinite { field: format!("{field}[{i}]") }),
    }
}

pub(crate) fn positive(field: &str, v: f64) -> Result<(), ValidationError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(ValidationError::OutOfRange { field: field.to_owned(), detail: format!("{v} is not > 0") })
    }
}

pub(crate) fn non_negative(field: &str, v: f64) -> Result<(), ValidationError> {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(ValidationError::OutOfRange { field: field.to_owned(), detail: format!("{v} is negative") })
    }
}

pub(crate) fn same_len(field: &str, expected: usize, actual: usize) -> Result<(), ValidationError> {
    if expected == actual {
        Ok(())
    } else {
        Err(ValidationError::Length { field: field.to_owned(), expected, actual })
    }
}

/// A sequence or string of `actual` elements (bytes for a string) is within the bound `max`.
pub(crate) fn at_most(field: &str, max: usize, actual: usize) -> Result<(), ValidationError> {
    if actual <= max {
        Ok(())
    } else {
        Err(ValidationError::TooLong { field: field.to_owned(), max, actual })
    }
}

/// Prefixes the field path of an error from a nested check, e.g. `header` + `stamp.nanosec`.
pub(crate) fn nested<T>(prefix: &str, r: Result<T, ValidationError>) -> Result<T, ValidationError> {
    r.map_err(|e| {
        let join = |f: &str| format!("{prefix}.{f}");
        match e {
            ValidationError::NotFinite { field } => ValidationError::NotFinite { field: join(&field) },
            ValidationError::Length { field, expected, actual } => {
                ValidationError::Length { field: join(&field), expected, actual }
            }
            ValidationError::TooShort { field, min, actual } => {
                ValidationError::TooShort { field: join(&field), min, actual }
            }
            ValidationError::TooLong { field, max, actual } => {
                ValidationError::TooLong { field: join(&field), max, actual }
            }
            ValidationError::OutOfRange { field, detail } => {
                ValidationError::OutOfRange { field: join(&field), detail }
            }
        }
    })
}
