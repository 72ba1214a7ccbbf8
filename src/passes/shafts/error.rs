//! The one error type of the light-shaft references.

/// Bad parameters or input files; the message names the offending field.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ShaftsError {
    #[error("invalid parameter: {0}")]
    Param(String),
    #[error("invalid JSON: {0}")]
    Json(String),
}

pub(crate) fn param<T>(msg: impl Into<String>) -> Result<T, ShaftsError> {
    Err(ShaftsError::Param(msg.into()))
}

/// Checks that `v` is finite and in [lo, hi], naming `what` otherwise.
pub(crate) fn check_range(what: &str, v: f32, lo: f32, hi: f32) -> Result<(), ShaftsError> {
    if !v.is_finite() {
        return param(format!("{what} = {v} is not finite"));
    }
    if v < lo || v > hi {
        return param(format!("{what} = {v} must lie in [{lo}, {hi}]"));
    }
    Ok(())
}
