//! One invalid value of a scene (its field's path and why), the checks that make one, and
//! how values and names are printed in messages.

use docksim_world::config::ConfigIssue;

/// One invalid value: its field's path and why (the scene-level validation error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid `{field}`: {reason}")]
pub struct SceneIssue {
    /// The field's path, e.g. `target.motion.z[0].frequency_hz`.
    pub field: String,
    /// Why.
    pub reason: String,
}

impl SceneIssue {
    /// An issue with `field`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl From<ConfigIssue> for SceneIssue {
    fn from(e: ConfigIssue) -> Self {
        Self::new(e.field, e.reason)
    }
}

impl From<controller::Error> for SceneIssue {
    fn from(e: controller::Error) -> Self {
        match e {
            controller::Error::InvalidConfig { field, reason } => Self { field, reason },
            other => Self {
                field: ".".into(),
                reason: other.to_string(),
            },
        }
    }
}

impl From<docksim_world::stewart::StewartError> for SceneIssue {
    fn from(e: docksim_world::stewart::StewartError) -> Self {
        match e {
            docksim_world::stewart::StewartError::InvalidGeometry { field, reason } => {
                Self { field, reason }
            }
            other => Self {
                field: ".".into(),
                reason: other.to_string(),
            },
        }
    }
}

/// `Ok` when finite.
pub fn check_finite(field: &str, v: f64) -> Result<(), SceneIssue> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(SceneIssue::new(field, "must be a finite number"))
    }
}

/// `Ok` when finite and positive.
pub fn check_positive(field: &str, v: f64) -> Result<(), SceneIssue> {
    check_finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(SceneIssue::new(
            field,
            format!("must be positive, got {}", num(v)),
        ))
    }
}

/// `Ok` when finite and not negative.
pub fn check_non_negative(field: &str, v: f64) -> Result<(), SceneIssue> {
    check_finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(SceneIssue::new(
            field,
            format!("must not be negative, got {}", num(v)),
        ))
    }
}

pub fn check_vec(field: &str, v: &[f64; 3]) -> Result<(), SceneIssue> {
    for (i, x) in v.iter().enumerate() {
        check_finite(&format!("{field}[{i}]"), *x)?;
    }
    Ok(())
}

/// `v` for a message: plain when it reads well (`0.25`, `1250`), in scientific notation
/// when it is huge or tiny (`1e308`, not 309 digits; `1e-9`, not `0.000000001`).
pub fn num(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-4..1e7).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// `e` and its sources, joined by ": ", as `docksim` prints an error: for an error put
/// into a message whole (an error chain's sources are not repeated in its messages).
pub fn chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        out.push_str(": ");
        out.push_str(&c.to_string());
        cause = c.source();
    }
    out
}

/// `text` safe for a terminal: control characters (escape sequences, newlines, NUL)
/// escaped as `\u{1b}`, `\n`, ...; everything else as it is.
pub fn printable(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}
