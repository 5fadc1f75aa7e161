//! The one error type of configuration validation: it names the offending field.

use std::fmt;

/// A rejected configuration value: `field` is a dotted path such as `robots.radii_m[2]`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct ConfigError {
    pub field: String,
    pub reason: String,
}

impl ConfigError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        ConfigError { field: field.into(), reason: reason.into() }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

/// Helper for validators: `check(cond, field, reason)`.
pub fn check(ok: bool, field: impl Into<String>, reason: impl Into<String>) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::new(field, reason))
    }
}

/// Rejects NaN/inf and values not strictly positive.
pub fn positive(v: f64, field: &str) -> Result<(), ConfigError> {
    check(v.is_finite(), field, format!("must be a finite number, got {v}"))?;
    check(v > 0.0, field, format!("must be > 0, got {v}"))
}

/// Rejects NaN/inf and negative values.
pub fn non_negative(v: f64, field: &str) -> Result<(), ConfigError> {
    check(v.is_finite(), field, format!("must be a finite number, got {v}"))?;
    check(v >= 0.0, field, format!("must be >= 0, got {v}"))
}
