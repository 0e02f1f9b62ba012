//! Frame to pose in one call: vision, P3P, selection and model-based refinement.

use glam::DVec2;
use serde::Serialize;

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::gear::{GearGeometry, GearPose};
use crate::pose::{self, PoseConfig, PoseSolution};
use crate::vision::{Detection, Frame, TireDetector, VisionConfig};

/// Largest relative difference between a blob's measured area and the area the solved
/// pose predicts for it.
pub const AREA_TOLERANCE: f64 = 0.25;

/// The result of [`Locator::locate`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Location {
    /// What the vision measured (raw blob centroids and the keypoints from them).
    pub detection: Detection,
    /// Keypoints A, B, C after refinement (the estimated projections of the tire
    /// midpoints), pixels. Equal to the detection's when refinement is off.
    pub keypoints_px: [DVec2; 3],
    /// The P3P candidates and the selected pose.
    pub solution: PoseSolution,
    /// Refinement passes run.
    pub refine_passes: u32,
}

impl Location {
    /// The selected pose.
    pub fn pose(&self) -> &GearPose {
        &self.solution.pose
    }
}

/// Camera, gear and settings, with a reusable detector.
#[derive(Debug)]
pub struct Locator {
    camera: Camera,
    gear: GearGeometry,
    pose: PoseConfig,
    detector: TireDetector,
}

impl Locator {
    /// Validates every part (errors name the scene field) and builds the locator.
    pub fn new(
        camera: Camera,
        gear: GearGeometry,
        vision: VisionConfig,
        pose: PoseConfig,
    ) -> Result<Self> {
        camera.validate("camera")?;
        gear.validate("gear")?;
        pose.validate("pose")?;
        Ok(Self {
            camera,
            gear,
            pose,
            detector: TireDetector::new(vision, camera, gear)?,
        })
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The gear geometry.
    pub fn gear(&self) -> &GearGeometry {
        &self.gear
    }

    /// Finds the gear in `frame` and solves its pose. `previous` feeds the continuity rule.
    pub fn locate(&mut self, frame: &Frame<'_>, previous: Option<&GearPose>) -> Result<Location> {
        if frame.width() != self.camera.width_px || frame.height() != self.camera.height_px {
            return Err(Error::BadFrame(format!(
                "the frame is {}×{} but the camera is {}×{}",
                frame.width(),
                frame.height(),
                self.camera.width_px,
                self.camera.height_px
            )));
        }
        let detection = self.detector.detect(frame)?;
        self.solve(detection, previous)
    }

    /// The blobs' areas must match what the solved pose predicts (within
    /// [`AREA_TOLERANCE`]): a wrong labelling or a wrong P3P candidate puts tires at depths
    /// whose silhouettes are far larger or smaller than what was seen.
    ///
    /// Also refuses a roll beyond ±90°: the vision labels B and C as the gear looks from
    /// below its plane, so a camera above the plane (the gear pitched or rolled past the
    /// line of sight) reads the gear mirrored, and the pose comes out upside down.
    fn check_areas(&self, detection: &Detection, pose: &GearPose) -> Result<()> {
        if pose.roll_deg.abs() > 90.0 {
            return Err(Error::Inconsistent(format!(
                "roll {:.1}°: the camera sees the gear from above its plane, where B and C \
                 cannot be told apart",
                pose.roll_deg
            )));
        }
        let predicted =
            pose::refine::predict(&self.camera, &self.gear, pose, detection.front_merged)?;
        for (k, (t, want)) in detection.tires.iter().zip(predicted.areas_px).enumerate() {
            let ratio = t.area_px / want.max(1e-9);
            if !(ratio - 1.0).abs().is_finite() || (ratio - 1.0).abs() > AREA_TOLERANCE {
                return Err(Error::Inconsistent(format!(
                    "tire {k}'s blob has {:.0} px² but the solved pose predicts {want:.0} px²",
                    t.area_px
                )));
            }
        }
        Ok(())
    }

    /// Solves the pose from a ready detection (the part of [`Self::locate`] after vision).
    pub fn solve(&self, detection: Detection, previous: Option<&GearPose>) -> Result<Location> {
        let raw = detection.keypoints_px;
        let (cam, gear, cfg) = (&self.camera, &self.gear, &self.pose);
        let mut keypoints = raw;
        let mut solution = pose::solve_pose(cam, gear, cfg, &keypoints, previous)?;
        let mut passes = 0;
        for _ in 0..cfg.refine_iterations {
            let at = solution.candidates[solution.selected].pose;
            let (Ok(measured), Ok(projected)) = (
                pose::refine::measured_keypoints(cam, gear, &at, detection.front_merged),
                pose::refine::projected_keypoints(cam, gear, &at),
            ) else {
                break;
            };
            let next: [DVec2; 3] = std::array::from_fn(|i| raw[i] - (measured[i] - projected[i]));
            let step = next
                .iter()
                .zip(&keypoints)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f64::max);
            keypoints = next;
            passes += 1;
            // Keep the candidate chosen from the raw keypoints: continuity with it.
            let prev = previous.copied().unwrap_or(at);
            match pose::solve_pose(cam, gear, cfg, &keypoints, Some(&prev)) {
                Ok(s) => solution = s,
                Err(_) => break,
            }
            if step < 1e-4 {
                break;
            }
        }
        match self.check_areas(&detection, &solution.candidates[solution.selected].pose) {
            // Three blobs that, read as a merged front pair, do not fit: a tire is missing
            // (hidden, or merged with another in a way the vision does not resolve).
            Err(Error::Inconsistent(_)) if detection.front_merged => {
                return Err(Error::TooFewTires { found: 3 });
            }
            r => r?,
        }
        Ok(Location {
            detection,
            keypoints_px: keypoints,
            solution,
            refine_passes: passes,
        })
    }
}
