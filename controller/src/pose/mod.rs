//! Pose of the landing gear from its keypoints (paper III-A1): P3P (eq. 1-2, and Lambda
//! Twist beside it) gives every candidate for A, B, C in the camera frame; the camera's
//! mount takes them into O1; the paper's formulas give O2 and φ2, θ2, ψ2; an explicit,
//! reported rule picks one candidate.

pub mod attitude;
pub mod estimate;
pub mod fit;
pub mod p3p;
pub mod refine;

pub use attitude::{RollCorrection, circumcentre, pose_from_keypoints};
pub use estimate::{Candidate, PoseConfig, PoseSolution, Selection, candidates, solve_pose};
pub use p3p::{P3pError, P3pMethod, P3pSolution, P3pSolutions};
