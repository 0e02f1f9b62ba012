//! From three keypoints in pixels to every P3P candidate pose and the selected one.

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

use super::attitude::{RollCorrection, pose_from_keypoints};
use super::p3p::P3pMethod;
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::gear::{GearGeometry, GearPose};

/// How one P3P candidate is chosen: an explicit, reported step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// The paper's "unique positive solution": the candidate whose rear points lie beyond
    /// the foot of the perpendicular from A on their rays, i.e. the `+` roots of eq. 2,
    /// l_OB = l_OA cos α + √(L_C² − l_OA² sin²α) and likewise for C. It is an error when
    /// none or several candidates qualify.
    #[default]
    PaperPositive,
    /// The candidate whose A, B, C lie closest to the previous pose's; without a previous
    /// pose, falls back to [`Selection::PaperPositive`].
    Continuity,
}

impl Selection {
    /// The rule's name, as reported.
    pub fn name(self) -> &'static str {
        match self {
            Self::PaperPositive => "paper_positive",
            Self::Continuity => "continuity",
        }
    }
}

/// Pose settings: the scene file's `pose` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseConfig {
    /// The P3P solver.
    pub solver: P3pMethod,
    /// The candidate selection rule.
    pub selection: Selection,
    /// The paper's linear roll correction against yaw (off by default).
    pub roll_correction: RollCorrection,
    /// Passes of model-based keypoint refinement (0 = the raw blob centroids, as the paper).
    pub refine_iterations: u32,
}

impl Default for PoseConfig {
    fn default() -> Self {
        Self {
            solver: P3pMethod::default(),
            selection: Selection::default(),
            roll_correction: RollCorrection::default(),
            refine_iterations: 3,
        }
    }
}

impl PoseConfig {
    /// Checks every field; the error names it under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        self.roll_correction
            .validate(&format!("{prefix}.roll_correction"))?;
        if self.refine_iterations > 20 {
            return Err(Error::invalid(
                format!("{prefix}.refine_iterations"),
                "must be within 0..=20",
            ));
        }
        Ok(())
    }
}

/// One P3P candidate, as a pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Candidate {
    /// The pose from this candidate's A, B, C (before any roll correction).
    pub pose: GearPose,
    /// A, B, C in O1, mm.
    pub points_nav: [DVec3; 3],
    /// Distances from the camera to A, B, C, mm.
    pub depths_mm: [f64; 3],
    /// True when both rear points are the `+` roots of eq. 2 (the paper's positive solution).
    pub positive_branch: bool,
}

/// Every candidate and the chosen one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseSolution {
    /// The selected pose, roll correction applied when enabled.
    pub pose: GearPose,
    /// Every candidate the solver returned.
    pub candidates: Vec<Candidate>,
    /// Index of the selected candidate.
    pub selected: usize,
    /// The rule that chose it (`paper_positive`, `continuity`, or
    /// `paper_positive (no previous pose)`).
    pub rule: &'static str,
    /// The solver's name.
    pub solver: &'static str,
}

/// Every P3P candidate pose for keypoints A, B, C (pixels, as in the image), before any
/// selection.
pub fn candidates(
    camera: &Camera,
    gear: &GearGeometry,
    config: &PoseConfig,
    keypoints_px: &[DVec2; 3],
) -> Result<Vec<Candidate>> {
    let mut bearings = [DVec3::ZERO; 3];
    for (b, kp) in bearings.iter_mut().zip(keypoints_px) {
        *b = camera.pixel_to_cam_ray(*kp)?;
    }
    let spread = bearings[0].cross(bearings[1]).dot(bearings[2]).abs();
    if spread < 1e-12 {
        return Err(Error::DegenerateTriangle(format!(
            "the keypoints {:?} lie on one line in the image",
            keypoints_px.map(|p| [p.x, p.y])
        )));
    }
    let model = gear.keypoints();
    let solutions = config.solver.solve(&bearings, &model)?;
    let (cos_ab, cos_ac) = (bearings[0].dot(bearings[1]), bearings[0].dot(bearings[2]));
    let to_nav = camera.nav_from_cam();
    let mut candidates = Vec::with_capacity(solutions.len());
    for s in &solutions {
        let points_nav = s.points.map(|p| to_nav * p);
        let Ok(pose) = pose_from_keypoints(&points_nav) else {
            continue;
        };
        let [la, lb, lc] = s.depths;
        // Tolerance: a root exactly on the branch point belongs to both branches.
        let tol = 1e-9 * la.max(1.0);
        let positive_branch = lb - la * cos_ab >= -tol && lc - la * cos_ac >= -tol;
        candidates.push(Candidate {
            pose,
            points_nav,
            depths_mm: s.depths,
            positive_branch,
        });
    }
    if candidates.is_empty() {
        return Err(Error::NoRealRoot);
    }
    Ok(candidates)
}

/// Solves the pose from keypoints A, B, C (pixels, as in the image).
pub fn solve_pose(
    camera: &Camera,
    gear: &GearGeometry,
    config: &PoseConfig,
    keypoints_px: &[DVec2; 3],
    previous: Option<&GearPose>,
) -> Result<PoseSolution> {
    let candidates = candidates(camera, gear, config, keypoints_px)?;
    let model = gear.keypoints();
    let (selected, rule) = match (config.selection, previous) {
        (Selection::Continuity, Some(prev)) => {
            let prev_pts = model.map(|p| prev.to_nav(p));
            let dist = |c: &Candidate| -> f64 {
                c.points_nav
                    .iter()
                    .zip(&prev_pts)
                    .map(|(p, q)| p.distance(*q))
                    .sum()
            };
            let best = (0..candidates.len())
                .min_by(|&i, &j| dist(&candidates[i]).total_cmp(&dist(&candidates[j])))
                .unwrap_or(0);
            (best, "continuity")
        }
        (sel, _) => {
            let rule = if sel == Selection::Continuity {
                "paper_positive (no previous pose)"
            } else {
                "paper_positive"
            };
            let positive: Vec<usize> = (0..candidates.len())
                .filter(|&i| candidates[i].positive_branch)
                .collect();
            match positive.as_slice() {
                [i] => (*i, rule),
                [] => {
                    return Err(Error::NoAcceptableSolution {
                        rule: "paper_positive",
                        candidates: candidates.len(),
                    });
                }
                many => {
                    return Err(Error::AmbiguousSolution {
                        rule: "paper_positive",
                        count: many.len(),
                    });
                }
            }
        }
    };
    let pose = config.roll_correction.apply(candidates[selected].pose);
    Ok(PoseSolution {
        pose,
        candidates,
        selected,
        rule,
        solver: config.solver.name(),
    })
}
