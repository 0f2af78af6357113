//! Validation of configuration values, one way for every table: a [`Validate`] impl checks
//! each field with [`ensure`] (or [`ensure_count`]) and names the field in its error, so a
//! message always says which key, what was expected and what arrived. NaN and infinities
//! are refused by every range.

use std::fmt::Display;
use std::ops::{Bound, RangeBounds};

/// A configuration value out of its range.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldError {
    /// The field's dotted path within its table (`task.pitch_limit_rad`).
    pub field: String,
    /// What was expected and what arrived.
    pub message: String,
}

impl FieldError {
    /// An error of `field`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self { field: field.into(), message: message.into() }
    }

    /// The same error with `prefix.` before its field (a table checked inside another).
    pub fn within(mut self, prefix: &str) -> Self {
        self.field = format!("{prefix}.{}", self.field);
        self
    }
}

/// A table of plain values that can check itself.
pub trait Validate {
    /// Checks every field; the first one out of range is the error.
    fn validate(&self) -> Result<(), FieldError>;
}

fn describe<T: Display>(range: &impl RangeBounds<T>) -> String {
    let lo = match range.start_bound() {
        Bound::Included(v) => format!("[{v}"),
        Bound::Excluded(v) => format!("({v}"),
        Bound::Unbounded => "(-inf".to_owned(),
    };
    let hi = match range.end_bound() {
        Bound::Included(v) => format!("{v}]"),
        Bound::Excluded(v) => format!("{v})"),
        Bound::Unbounded => "inf)".to_owned(),
    };
    format!("{lo}, {hi}")
}

/// `field` must be a finite number in `range`.
pub fn ensure(field: &str, value: f64, range: impl RangeBounds<f64>) -> Result<(), FieldError> {
    if value.is_finite() && range.contains(&value) {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("expected a finite value in {}, got {value}", describe(&range))))
    }
}

/// `field` must be a count in `range`.
pub fn ensure_count(field: &str, value: usize, range: impl RangeBounds<usize>) -> Result<(), FieldError> {
    if range.contains(&value) {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("expected a count in {}, got {value}", describe(&range))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_refuse_nan_infinities_and_values_outside_them() {
        assert!(ensure("a", 0.5, 0.0..=1.0).is_ok());
        let e = ensure("task.x", f64::NAN, 0.0..=1.0).unwrap_err();
        assert_eq!(e.field, "task.x");
        assert_eq!(e.message, "expected a finite value in [0, 1], got NaN");
        assert!(ensure("a", f64::INFINITY, 0.0..).is_err());
        assert_eq!(ensure("a", 0.0, 0.0..).map_err(|e| e.message), Ok(()));
        let open = ensure("a", 0.0, (Bound::Excluded(0.0), Bound::Unbounded)).unwrap_err();
        assert_eq!(open.message, "expected a finite value in (0, inf), got 0");
        assert_eq!(ensure_count("n", 0, 1..=64).unwrap_err().message, "expected a count in [1, 64], got 0");
        assert_eq!(FieldError::new("rate", "m").within("erosion").field, "erosion.rate");
    }
}
