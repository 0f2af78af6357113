//! The one error type of the core. The binding maps it onto `soildoze.SoilDozeError`.

use thiserror::Error;

/// Everything that can go wrong in the core. Each message names the field or argument,
/// what was expected and what arrived.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// A long call was interrupted by its caller (a signal, in Python `KeyboardInterrupt`).
    #[error("interrupted")]
    Interrupted,
    /// A soil-material file failed to parse or validate.
    #[error("{source_name}: {field}: {message}")]
    Material {
        /// The file (or preset name) the material came from.
        source_name: String,
        /// The dotted path of the offending field (`strength.friction_table`).
        field: String,
        /// What was expected and what arrived.
        message: String,
    },
    /// A scene file failed to parse, validate or take an override.
    #[error("{source_name}: {field}: {message}")]
    Scene {
        /// The file (or embedded scene) the scene came from.
        source_name: String,
        /// The dotted path of the offending field (`blade.slices`).
        field: String,
        /// What was expected and what arrived.
        message: String,
    },
    /// A function argument is outside its domain.
    #[error("{name}: expected {expected}, got {got}")]
    InvalidArgument {
        /// The argument's name as the caller spelled it.
        name: String,
        /// What the argument must be.
        expected: String,
        /// What arrived.
        got: String,
    },
    /// A named thing (preset, scene) does not exist.
    #[error("no {kind} named {name:?}; available: {available}")]
    NotFound {
        /// What kind of thing was looked up ("soil preset").
        kind: String,
        /// The name asked for.
        name: String,
        /// The names that exist, comma-separated.
        available: String,
    },
    /// Reading a file failed.
    #[error("{path}: {message}")]
    Io {
        /// The path that could not be read.
        path: String,
        /// The operating system's message.
        message: String,
    },
}

/// "line L, column C (`key`)" of a TOML parse error, for messages that name the field.
pub(crate) fn toml_location(text: &str, e: &toml::de::Error) -> String {
    let Some(span) = e.span() else { return "file".into() };
    let before = &text[..span.start.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, str::len) + 1;
    let key = text
        .lines()
        .nth(line - 1)
        .and_then(|l| l.split('=').next())
        .map(str::trim)
        .filter(|k| !k.is_empty() && !k.starts_with('['));
    match key {
        Some(k) => format!("line {line}, column {col} (`{k}`)"),
        None => format!("line {line}, column {col}"),
    }
}

/// The core's result type.
pub type SimResult<T> = Result<T, SimError>;

impl SimError {
    /// Shorthand for [`SimError::InvalidArgument`].
    pub fn invalid(name: &str, expected: &str, got: impl std::fmt::Display) -> Self {
        SimError::InvalidArgument {
            name: name.to_owned(),
            expected: expected.to_owned(),
            got: got.to_string(),
        }
    }
}
