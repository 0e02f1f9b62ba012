//! The controller's one error type. Every failure of vision or pose estimation is a value
//! of [`Error`], never a panic or a NaN that could reach a motor command.

use crate::pose::p3p::P3pError;

/// Result with the controller's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong between a frame and a pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A configuration value is out of range; `field` is its path in the scene file.
    #[error("invalid `{field}`: {reason}")]
    InvalidConfig { field: String, reason: String },
    /// A value that must be finite is NaN or infinite.
    #[error("{0} is not finite")]
    NonFinite(&'static str),
    /// A point lies at or behind the camera's plane.
    #[error("the point lies behind the camera")]
    BehindCamera,
    /// Undistortion did not converge at this pixel (outside the lens model's valid region).
    #[error("cannot undistort pixel ({x:.2}, {y:.2}): outside the lens model's valid region")]
    Undistortion { x: f64, y: f64 },
    /// The frame's buffer does not match its stated size, or the frame is too small.
    #[error("bad frame: {0}")]
    BadFrame(String),
    /// The frame holds only part of the image (a region of interest) and the vision
    /// needs pixels outside it: hand it the whole frame.
    #[error("the frame holds only its region of interest and the vision needs more of it")]
    FrameIncomplete,
    /// The frame has no usable contrast (all black, all white, or flat).
    #[error("no target: the frame has no contrast (grey levels {min}..{max})")]
    NoContrast { min: u8, max: u8 },
    /// Fewer than four tire-shaped blobs were found.
    #[error("no target: found {found} of the 4 tires (front pair and two rear tires)")]
    TooFewTires { found: usize },
    /// The front pair cannot be told from the rear tires.
    #[error("ambiguous tire labels: {0}")]
    AmbiguousLabels(String),
    /// The keypoints, or a solved triangle, are degenerate (collinear or coincident).
    #[error("degenerate triangle: {0}")]
    DegenerateTriangle(String),
    /// P3P's inputs were degenerate.
    /// (Not a `source`: a printed error chain would say it twice.)
    #[error("P3P: {0}")]
    P3p(P3pError),
    /// P3P found no real root with positive depths.
    #[error("P3P has no real solution for these keypoints")]
    NoRealRoot,
    /// The solved pose does not explain what the camera saw (a check after solving).
    #[error("the solved pose is inconsistent with the frame: {0}")]
    Inconsistent(String),
    /// The selection rule found no acceptable candidate.
    #[error("no P3P candidate satisfies the selection rule `{rule}` ({candidates} candidates)")]
    NoAcceptableSolution {
        rule: &'static str,
        candidates: usize,
    },
    /// The selection rule found several acceptable candidates.
    #[error("ambiguous P3P: {count} candidates satisfy the rule `{rule}`")]
    AmbiguousSolution { rule: &'static str, count: usize },
}

impl From<P3pError> for Error {
    fn from(e: P3pError) -> Self {
        Self::P3p(e)
    }
}

impl Error {
    /// An [`Error::InvalidConfig`] for `field`.
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::InvalidConfig {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// True for the "the target is not in this frame" family: a frame, not a bug.
    pub fn is_no_target(&self) -> bool {
        matches!(
            self,
            Self::NoContrast { .. }
                | Self::TooFewTires { .. }
                | Self::AmbiguousLabels(_)
                | Self::Inconsistent(_)
        )
    }
}

/// `Ok` when `v` is finite.
pub(crate) fn check_finite(field: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(field, "must be a finite number"))
    }
}

/// `Ok` when `v` is finite and strictly positive.
pub(crate) fn check_positive(field: &str, v: f64) -> Result<()> {
    check_finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(field, format!("must be positive, got {v}")))
    }
}
