//! Frame to pose in one call: vision, P3P, selection, model-based refinement and the
//! outline fit that checks (and tightens) every pose.
//!
//! Three ways to a pose, tried in order:
//! 1. **Tracking** (a prior pose given, e.g. the predictor's for the frame's time): the
//!    tires' outlines are fitted from the prior ([`crate::pose::fit`]); no whole-frame
//!    vision. Overlapping tires are no obstacle: the model knows where each outline is
//!    hidden.
//! 2. **Blobs** (the paper's chain): four tire blobs (or three, the front pair seen as
//!    one), labelled, their centroids refined against the model, P3P; then the outline
//!    fit from that pose.
//! 3. **Hypotheses** (cold start when the blobs do not give four tires or one labelling):
//!    blobs that hold two overlapping tires are split into rough pseudo-tires, every
//!    labelling that roughly fits the gear gives P3P candidates, each is fitted to the
//!    outlines, and the one that explains the frame wins, if no other distinct pose
//!    explains it about as well.
//!
//! A pose is returned only when its outline fit explains the frame
//! ([`PoseFit::rejection`]); the fit's residual and standard deviations go with it.

use glam::{DQuat, DVec2, DVec3};
use serde::Serialize;

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::gear::{GearGeometry, GearPose};
use crate::pose::fit::{self, FitOptions, FitScratch, Occluder, PoseFit};
use crate::pose::{self, PoseConfig, PoseSolution};
use crate::vision::{Detection, Frame, PixelRect, TireDetector, VisionConfig, tires};

/// Search range of the outline fit from a tracking prior, pixels: the front tires sit
/// about 290 mm from the camera, where 1° of yaw moves them 19 px; 24 px covers a
/// prediction about 1° and 2 mm off in one step (farther priors converge over several
/// steps, or fall back to a cold start).
pub const TRACK_SEARCH_PX: f64 = 24.0;

/// Search range of the outline fit from the blobs' P3P pose, pixels.
pub const POLISH_SEARCH_PX: f64 = 6.0;

/// How far a tracking fit's outline may move on the image and still read only inside
/// [`Locator::tracking_region`], pixels: the search range's worth again beyond it (a fit
/// moving further than its own search is a fit that lost its prior).
pub const TRACK_SLACK_PX: f64 = TRACK_SEARCH_PX;

/// Search range of the outline fit from a cold-start hypothesis, pixels (pseudo-tire
/// centroids of overlapping tires can be off by a third of a tire).
pub const HYPOTHESIS_SEARCH_PX: f64 = 24.0;

/// Least angle between the line of sight and the gear's plane for a pose found from
/// scratch, degrees. The tires' outline is symmetric under a half turn about x2, so a
/// cold start reports the twin seen from below the plane ([`fit::seen_from_below`]): right
/// for the testbed, which sees the gear from below at 2-27° over its motion range (15.5°
/// at rest), and ambiguous only near edge-on. A gear tilted until the camera sees it from
/// above (pitch beyond about +16° at rest) is reported as its twin from scratch; tracking
/// keeps the twin nearer its prior.
pub const MIN_VIEW_ELEVATION_DEG: f64 = 1.0;

/// Most labellings tried in a cold start.
pub const MAX_HYPOTHESES: usize = 6;

/// Steps of the rotation about the line through two tires in a cold start's sweep.
const SWEEP_STEPS: usize = 72;

/// Rough poses from two blobs taken as two whole tires: each blob's centroid and size
/// give a rough 3-D point (its long side is the tire's diameter); for every pair of
/// blobs, every pair of tires they could be (with the model's distance between them
/// within 30 % of the points'), and every rotation about the line through them, the
/// pose that puts those tires there is scored by how much of the four tires' predicted
/// interiors is dark in the binarized frame (probes behind `occluders` not counted),
/// weighted by how many blobs lie on a predicted tire. Best first, up to `max`, each at least 5°
/// or 10 mm from the ones before it.
fn sweep_hypotheses(
    camera: &Camera,
    gear: &GearGeometry,
    blobs: &[tires::TireBlob],
    dark: &dyn Fn(DVec2) -> bool,
    occluders: &[Occluder],
    max: usize,
) -> Vec<(f64, GearPose)> {
    let focal = 0.5 * (camera.fx_px + camera.fy_px);
    let diameter = 2.0 * gear.tire_radius_mm;
    let points: Vec<DVec3> = blobs
        .iter()
        .map(|b| {
            let depth = focal * diameter / b.size_px.x.max(1.0);
            camera.nav_from_cam()
                * camera.pixel_to_cam_ray(b.centroid_px).unwrap_or(DVec3::Z)
                * depth
        })
        .collect();
    let centres = gear.tire_centres();
    let keypoints = gear.keypoints();
    let r = gear.tire_radius_mm;
    let half = 0.5 * gear.tire_width_mm;
    // Interior probes of a tire, gear frame offsets from its centre.
    let mut probes = vec![DVec3::ZERO];
    for side in [-0.6 * half, 0.6 * half] {
        for k in 0..6 {
            let (sn, cs) = (k as f64 * std::f64::consts::TAU / 6.0).sin_cos();
            probes.push(DVec3::new(0.6 * r * cs, side, 0.6 * r * sn));
        }
    }
    // The sweep's rotations about the unit x axis: their x and w are the half-angles' sine
    // and cosine, which glam's `from_axis_angle` scales any unit axis by (the same
    // products, so the same rotations as making each one there).
    let half_turns: [DQuat; SWEEP_STEPS] = std::array::from_fn(|k| {
        let phi = k as f64 * std::f64::consts::TAU / SWEEP_STEPS as f64;
        DQuat::from_axis_angle(DVec3::X, phi)
    });
    let mut scored: Vec<(f64, GearPose)> = Vec::new();
    // Blob pairs in one order: the other is the same pose with the tires swapped.
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            let (pi, pj) = (points[i], points[j]);
            let dn = pj - pi;
            for ti in 0..4 {
                for tj in 0..4 {
                    if ti == tj {
                        continue;
                    }
                    let dg = centres[tj] - centres[ti];
                    let ratio = dn.length() / dg.length();
                    if !(0.7..=1.3).contains(&ratio) {
                        continue;
                    }
                    let align = DQuat::from_rotation_arc(dg.normalize(), dn.normalize());
                    let mid_n = 0.5 * (pi + pj);
                    let mid_g = 0.5 * (centres[ti] + centres[tj]);
                    let axis = dn.normalize();
                    for turn in &half_turns {
                        let v = axis * turn.x;
                        let rot = DQuat::from_xyzw(v.x, v.y, v.z, turn.w) * align;
                        let t = mid_n - rot * mid_g;
                        // The tires' centres first: three of four must be dark (or behind
                        // the chaser's body) before the interiors are probed.
                        let mut centres_px = [DVec2::ZERO; 4];
                        let mut centres_ok = 0;
                        for (cp, c) in centres_px.iter_mut().zip(&centres) {
                            *cp = camera.project_nav(rot * *c + t).unwrap_or(DVec2::NAN);
                            centres_ok += usize::from(
                                cp.is_finite()
                                    && (dark(*cp) || occluders.iter().any(|o| o.covers(*cp, 0.0))),
                            );
                        }
                        if centres_ok < 3 {
                            continue;
                        }
                        let mut hits = 0usize;
                        let mut total = 0usize;
                        for c in &centres {
                            for p in &probes {
                                let Ok(px) = camera.project_nav(rot * (*c + *p) + t) else {
                                    total += 1;
                                    continue;
                                };
                                // Behind the chaser's own body: unknown, not counted.
                                if occluders.iter().any(|o| o.covers(px, 0.0)) {
                                    continue;
                                }
                                total += 1;
                                hits += usize::from(dark(px));
                            }
                        }
                        if total < 12 {
                            continue;
                        }
                        // Every blob should lie on one of the tires.
                        let radius_px = focal * r / mid_n.length().max(1.0);
                        let on_tires = blobs
                            .iter()
                            .filter(|b| {
                                centres_px
                                    .iter()
                                    .any(|c| c.distance(b.centroid_px) < 1.2 * radius_px)
                            })
                            .count();
                        let score = hits as f64 / total as f64
                            * (0.5 + 0.5 * on_tires as f64 / blobs.len() as f64);
                        if score < 0.5 {
                            continue;
                        }
                        let kp = keypoints.map(|q| rot * q + t);
                        if let Ok(pose) = pose::pose_from_keypoints(&kp) {
                            scored.push((score, pose));
                        }
                    }
                }
            }
        }
    }
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut out: Vec<(f64, GearPose)> = Vec::new();
    for (score, pose) in scored {
        if out.iter().any(|(_, q)| {
            let (dp, da) = q.error_to(&pose);
            dp < 10.0 && da < 5.0
        }) {
            continue;
        }
        out.push((score, pose));
        if out.len() >= max {
            break;
        }
    }
    out
}

/// True when two poses are one (within 1 mm and 0.3°), or one is the other's half-turn
/// twin.
fn same_pose(a: &GearPose, b: &GearPose) -> bool {
    [*a, fit::twin(a)].iter().any(|q| {
        let (dp, da) = q.error_to(b);
        dp < 1.0 && da < 0.3
    })
}

/// How the pose was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Outline fit from the caller's prior.
    Tracked,
    /// Four (or three) tire blobs, P3P, then the outline fit.
    Blobs,
    /// A cold-start hypothesis (overlapping tires), then the outline fit.
    Hypotheses,
}

impl Method {
    /// The method's name, as serialized.
    pub fn name(self) -> &'static str {
        match self {
            Self::Tracked => "tracked",
            Self::Blobs => "blobs",
            Self::Hypotheses => "hypotheses",
        }
    }
}

/// What the caller knows beyond the frame.
#[derive(Debug, Clone, Copy, Default)]
pub struct Hints<'a> {
    /// A pose near the gear's at the frame's time (tracking); `None`: cold start.
    pub prior: Option<&'a GearPose>,
    /// The previous pose, for the P3P continuity rule.
    pub previous: Option<&'a GearPose>,
    /// Image regions the chaser's own body covers.
    pub occluders: &'a [Occluder],
}

/// Largest relative difference between a blob's measured area and the area the solved
/// pose predicts for it.
pub const AREA_TOLERANCE: f64 = 0.25;

/// The result of [`Locator::locate`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Location {
    /// The pose: the outline fit's.
    pub pose: GearPose,
    /// How it was found.
    pub method: Method,
    /// The outline fit at the pose: residual, explained fraction, standard deviations
    /// (`None` only from [`Locator::solve`], which stops at P3P).
    pub fit: Option<PoseFit>,
    /// What the blob vision measured (raw blob centroids and the keypoints from them);
    /// `None` when tracking.
    pub detection: Option<Detection>,
    /// Keypoints A, B, C: the projections of the tire midpoints at the pose, pixels.
    pub keypoints_px: [DVec2; 3],
    /// The P3P candidates and the selected pose (before the outline fit); `None` when
    /// tracking.
    pub solution: Option<PoseSolution>,
    /// Centroid refinement passes run.
    pub refine_passes: u32,
}

impl Location {
    /// The pose.
    pub fn pose(&self) -> &GearPose {
        &self.pose
    }
}

/// Camera, gear and settings, with a reusable detector.
#[derive(Debug)]
pub struct Locator {
    camera: Camera,
    gear: GearGeometry,
    pose: PoseConfig,
    detector: TireDetector,
    scratch: FitScratch,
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
            scratch: FitScratch::default(),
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

    /// The pixels [`Self::locate_with`] reads when it tracks from `prior` and the fit
    /// moves the outline less than [`TRACK_SLACK_PX`] (see [`fit::read_region`]):
    /// handed a frame that holds only these, it tracks exactly as on the whole frame or
    /// says [`Error::FrameIncomplete`]. `None` when they cannot be computed.
    pub fn tracking_region(&self, prior: &GearPose) -> Option<Vec<PixelRect>> {
        fit::read_region(
            &self.camera,
            &self.gear,
            prior,
            TRACK_SEARCH_PX,
            TRACK_SLACK_PX,
        )
        .ok()
    }

    /// Finds the gear in `frame` from scratch and solves its pose. `previous` feeds the
    /// continuity rule.
    pub fn locate(&mut self, frame: &Frame<'_>, previous: Option<&GearPose>) -> Result<Location> {
        self.locate_with(
            frame,
            &Hints {
                previous,
                ..Hints::default()
            },
        )
    }

    fn fit_options(&self, search_px: f64) -> FitOptions {
        FitOptions {
            search_px,
            min_contrast: f64::from(self.detector.config().min_contrast),
            ..FitOptions::default()
        }
    }

    fn outline_fit(
        &mut self,
        frame: &Frame<'_>,
        start: &GearPose,
        search_px: f64,
        occluders: &[Occluder],
    ) -> Result<PoseFit> {
        let opts = self.fit_options(search_px);
        fit::fit(
            frame,
            &self.camera,
            &self.gear,
            start,
            occluders,
            &opts,
            &mut self.scratch,
        )
    }

    /// A located pose from an accepted fit. The tire-only model cannot tell a pose from
    /// its half-turn twin ([`fit::twin`]): with a prior, the one nearer it is kept (a
    /// tracked gear may tilt until the camera sees it from above); without, the one seen
    /// from below ([`fit::seen_from_below`]).
    fn located(
        &self,
        mut fit: PoseFit,
        prior: Option<&GearPose>,
        method: Method,
        detection: Option<Detection>,
        solution: Option<PoseSolution>,
        refine_passes: u32,
    ) -> Result<Location> {
        fit.pose = match prior {
            Some(p) => {
                let other = fit::twin(&fit.pose);
                let far = |q: &GearPose| {
                    let (dp, da) = q.error_to(p);
                    dp + 10.0 * da
                };
                if far(&other) < far(&fit.pose) {
                    other
                } else {
                    fit.pose
                }
            }
            None => fit::seen_from_below(&fit.pose),
        };
        Ok(Location {
            pose: fit.pose,
            keypoints_px: pose::refine::projected_keypoints(&self.camera, &self.gear, &fit.pose)?,
            method,
            fit: Some(fit),
            detection,
            solution,
            refine_passes,
        })
    }

    /// Why a fitted pose is not returned, or `None`: the fit's own verdict, and, from
    /// scratch (`tracking` false), a gear's plane seen within [`MIN_VIEW_ELEVATION_DEG`]
    /// of edge-on, where the half-turn symmetric outline cannot tell a camera below the
    /// plane from one above it (tracking keeps the twin nearer its prior).
    fn refusal(fit: &PoseFit, tracking: bool) -> Option<String> {
        let seen = fit::view_elevation_deg(&fit.pose).abs();
        if !tracking && seen < MIN_VIEW_ELEVATION_DEG {
            return Some(format!(
                "the gear's plane is seen at {seen:.1}° (need {MIN_VIEW_ELEVATION_DEG}° from \
                 scratch): edge-on, from below or above alike"
            ));
        }
        fit.rejection()
    }

    /// Finds the gear in `frame` with what the caller knows: tracking from `hints.prior`
    /// when it explains the frame, else from scratch; outline samples inside
    /// `hints.occluders` are not used.
    pub fn locate_with(&mut self, frame: &Frame<'_>, hints: &Hints<'_>) -> Result<Location> {
        if frame.width() != self.camera.width_px || frame.height() != self.camera.height_px {
            return Err(Error::BadFrame(format!(
                "the frame is {}×{} but the camera is {}×{}",
                frame.width(),
                frame.height(),
                self.camera.width_px,
                self.camera.height_px
            )));
        }
        if let Some(prior) = hints.prior {
            let f = self.outline_fit(frame, prior, TRACK_SEARCH_PX, hints.occluders)?;
            if Self::refusal(&f, true).is_none() {
                return self.located(f, Some(prior), Method::Tracked, None, None, 0);
            }
        }
        // From scratch the whole frame is read.
        if !frame.is_complete() {
            return Err(Error::FrameIncomplete);
        }
        let (blobs, threshold) = self.detector.candidates_masked(frame, hints.occluders)?;
        let blob_try = tires::label(&blobs, &self.camera, &self.gear).and_then(
            |(order, keypoints_px, front_merged)| {
                let detection = Detection {
                    tires: order.map(|i| blobs[i]),
                    keypoints_px,
                    candidates: blobs.len(),
                    front_merged,
                    threshold,
                };
                self.solve_blobs(detection, hints.previous)
            },
        );
        let first_error = match blob_try {
            Ok((detection, solution, passes)) => {
                let f =
                    self.outline_fit(frame, &solution.pose, POLISH_SEARCH_PX, hints.occluders)?;
                match Self::refusal(&f, hints.prior.or(hints.previous).is_some()) {
                    None => {
                        return self.located(
                            f,
                            hints.prior.or(hints.previous),
                            Method::Blobs,
                            Some(detection),
                            Some(solution),
                            passes,
                        );
                    }
                    Some(why) => Error::Inconsistent(why),
                }
            }
            Err(e) => e,
        };
        self.hypotheses(frame, &blobs, threshold, hints.occluders)
            .map_err(|e| match e {
                // Nothing better to say than the blobs' own reason.
                None => first_error,
                Some(e) => e,
            })
    }

    /// The outline fit from one cold-start hypothesis: the fit when it explains the frame
    /// and is not a pose (or the twin of one) already in `explained`.
    fn try_hypothesis(
        &mut self,
        frame: &Frame<'_>,
        start: &GearPose,
        occluders: &[Occluder],
        explained: &[(PoseFit, Option<Detection>)],
    ) -> Option<PoseFit> {
        let f = self
            .outline_fit(frame, start, HYPOTHESIS_SEARCH_PX, occluders)
            .ok()?;
        let fresh = Self::refusal(&f, false).is_none()
            && !explained.iter().any(|(g, _)| same_pose(&g.pose, &f.pose));
        fresh.then_some(f)
    }

    /// The cold start's hypotheses (see the module docs). `Err(None)`: no hypothesis
    /// explained the frame.
    fn hypotheses(
        &mut self,
        frame: &Frame<'_>,
        blobs: &[tires::TireBlob],
        threshold: u8,
        occluders: &[Occluder],
    ) -> std::result::Result<Location, Option<Error>> {
        let sweeps = {
            let det = &self.detector;
            sweep_hypotheses(
                &self.camera,
                &self.gear,
                blobs,
                &|px| det.is_dark(px),
                occluders,
                MAX_HYPOTHESES,
            )
        };
        // (fit, detection); a hypothesis that explains nearly every sample settles it.
        let mut explained: Vec<(PoseFit, Option<Detection>)> = Vec::new();
        let settled =
            |e: &[(PoseFit, Option<Detection>)]| e.iter().any(|(f, _)| f.inlier_fraction() > 0.97);
        for (_, start) in sweeps {
            if let Some(f) = self.try_hypothesis(frame, &start, occluders, &explained) {
                explained.push((f, None));
            }
            if settled(&explained) {
                break;
            }
        }
        // Then the labellings of the blobs and of the pseudo-tires split off them.
        let mut all: Vec<tires::TireBlob> = blobs.to_vec();
        let labellings = if settled(&explained) {
            Vec::new()
        } else {
            all.extend_from_slice(self.detector.pieces());
            all.truncate(12);
            tires::label_ranked(&all, &self.camera, &self.gear, MAX_HYPOTHESES)
        };
        for (order, keypoints_px, front_merged) in labellings {
            let Ok(cands) = pose::candidates(&self.camera, &self.gear, &self.pose, &keypoints_px)
            else {
                continue;
            };
            for c in cands.iter().filter(|c| c.pose.roll_deg.abs() <= 90.0) {
                if let Some(f) = self.try_hypothesis(frame, &c.pose, occluders, &explained) {
                    let detection = Detection {
                        tires: order.map(|i| all[i]),
                        keypoints_px,
                        candidates: all.len(),
                        front_merged,
                        threshold,
                    };
                    explained.push((f, Some(detection)));
                }
            }
            if settled(&explained) {
                break;
            }
        }
        let score = |f: &PoseFit| f.inlier_fraction() - 0.1 * f.rms_px;
        explained.sort_by(|a, b| score(&b.0).total_cmp(&score(&a.0)));
        let mut it = explained.into_iter();
        let Some((best, detection)) = it.next() else {
            return Err(None);
        };
        // Every other one is a distinct pose (`try_hypothesis` keeps one of each).
        if let Some((second, _)) = it.next()
            && score(&second) > score(&best) - 0.03
        {
            let (dp, da) = best.pose.error_to(&second.pose);
            return Err(Some(Error::AmbiguousLabels(format!(
                "two poses {dp:.1} mm and {da:.1}° apart explain the tires' outlines alike \
                 ({:.0} % and {:.0} %)",
                100.0 * best.inlier_fraction(),
                100.0 * second.inlier_fraction()
            ))));
        }
        self.located(best, None, Method::Hypotheses, detection, None, 0)
            .map_err(Some)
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

    /// Solves the pose from a ready detection: the blob path of [`Self::locate`] after
    /// vision, without the outline fit (the paper's chain).
    pub fn solve(&self, detection: Detection, previous: Option<&GearPose>) -> Result<Location> {
        let (detection, solution, passes) = self.solve_blobs(detection, previous)?;
        Ok(Location {
            pose: solution.pose,
            method: Method::Blobs,
            fit: None,
            keypoints_px: pose::refine::projected_keypoints(
                &self.camera,
                &self.gear,
                &solution.pose,
            )?,
            detection: Some(detection),
            solution: Some(solution),
            refine_passes: passes,
        })
    }

    /// The blob path: keypoint refinement, P3P, selection and the area check.
    fn solve_blobs(
        &self,
        detection: Detection,
        previous: Option<&GearPose>,
    ) -> Result<(Detection, PoseSolution, u32)> {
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
        Ok((detection, solution, passes))
    }
}
