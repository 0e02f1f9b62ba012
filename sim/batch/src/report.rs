//! The written report of one docking episode: `episode.json`, `trajectory.csv`,
//! `frames.csv`, the paper's figures (Fig. 18 Z/X/pitch, Fig. 19 prediction error, Fig. 20
//! six components, Fig. 21 triangles) and a contact sheet of the kept camera frames.
//!
//! Conventions: poses are O2 and O3 in the navigation frame O1 (mm, degrees; Z1 points
//! down). The Z plots keep the numbers as they are (Z1 down) and say so in the axis label;
//! the Fig. 21 views draw Z1 (and Y1 in the top view) growing downwards so that up is up
//! in the picture. "Predicted + H_T" is the predicted gear Z plus `h_t_mm`, where O3 sits
//! when docked (O3 is `h_t_mm` below O2). Every file is written atomically (a
//! `.partial` temporary, then a rename).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use controller::gear::{GearGeometry, GearPose};
use controller::guidance::plan::ChaserPose;
use glam::DVec3;
use plotters::prelude::*;

use crate::episode::record::{EpisodeRecord, Outcome, Sample};
use crate::output::write_atomic;
use crate::plot::{Curve, DrawError, Panel, Stroke, panels_png, render_png_on};

/// A report file that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot write the episode report")]
pub struct ReportError {
    /// The file or folder.
    pub path: PathBuf,
    /// Why.
    #[source]
    pub source: ReportFailure,
}

/// Why a [`ReportError`]'s file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportFailure {
    /// Creating the folder or writing the file failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The record could not be serialized.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// A figure could not be drawn.
    #[error(transparent)]
    Draw(#[from] DrawError),
}

impl ReportError {
    fn new(path: &Path, source: impl Into<ReportFailure>) -> Self {
        Self {
            path: path.to_owned(),
            source: source.into(),
        }
    }
}

/// Column suffixes of the six components of a pose ([`GearPose::components`]).
const COMPONENTS: [&str; 6] = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg"];

/// Keypoint names in order.
const KEYPOINTS: [&str; 3] = ["A", "B", "C"];

/// Target true (red), measured (orange), predicted (purple), chaser true (black),
/// commanded (grey).
const TRUE_C: RGBColor = RGBColor(214, 39, 40);
const MEAS_C: RGBColor = RGBColor(255, 127, 14);
const PRED_C: RGBColor = RGBColor(148, 103, 189);
const CHASER_C: RGBColor = RGBColor(20, 20, 20);
const BLUE: RGBColor = RGBColor(31, 119, 180);
const GREEN: RGBColor = RGBColor(44, 160, 44);

/// Thumbnail width on the contact sheet, pixels.
pub const THUMB_W: u32 = 320;
/// Contact sheet columns.
pub const SHEET_COLS: usize = 4;
/// Gap between thumbnails, pixels.
pub const SHEET_PAD: u32 = 4;

/// Writes the report of `rec` into `dir` (created if needed) and returns the files
/// written, in order: `episode.json`, `trajectory.csv`, `frames.csv`,
/// `fig18_z_x_pitch.png`, `fig19_prediction_error.png`, `fig20_six_components.png`,
/// `fig21_triangles.png` and, when `rec.kept_frames` is not empty, `contact_sheet.png`.
/// `gear` gives the keypoint triangle of Fig. 21; `h_t_mm` is H_T (O3 below O2 when
/// docked), added to the predicted Z in the "predicted + H_T" curves.
pub fn write_episode(
    dir: &Path,
    rec: &EpisodeRecord,
    gear: &GearGeometry,
    h_t_mm: f64,
) -> Result<Vec<PathBuf>, ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| ReportError::new(dir, e))?;
    let mut written = Vec::new();
    let mut put = |name: &str, bytes: Result<Vec<u8>, ReportFailure>| -> Result<(), ReportError> {
        let path = dir.join(name);
        let bytes = bytes.map_err(|e| ReportError::new(&path, e))?;
        write_atomic(&path, &bytes).map_err(|e| ReportError::new(&path, e))?;
        written.push(path);
        Ok(())
    };
    put(
        "episode.json",
        serde_json::to_vec_pretty(rec).map_err(ReportFailure::from),
    )?;
    put(
        "trajectory.csv",
        Ok(trajectory_csv(&rec.samples).into_bytes()),
    )?;
    put("frames.csv", Ok(frames_csv(rec).into_bytes()))?;
    put(
        "fig18_z_x_pitch.png",
        fig18(rec, h_t_mm).map_err(ReportFailure::from),
    )?;
    put(
        "fig19_prediction_error.png",
        fig19(rec).map_err(ReportFailure::from),
    )?;
    put(
        "fig20_six_components.png",
        fig20(rec, h_t_mm).map_err(ReportFailure::from),
    )?;
    put(
        "fig21_triangles.png",
        fig21(rec, gear, h_t_mm).map_err(ReportFailure::from),
    )?;
    if !rec.kept_frames.is_empty() {
        put(
            "contact_sheet.png",
            contact_sheet(rec).map_err(ReportFailure::from),
        )?;
    }
    Ok(written)
}

/// One line on the episode: outcome and time, docking error, peak acceleration, largest Z
/// prediction error, frames located, collisions and wall time; values that are missing
/// are left out.
pub fn summary_line(rec: &EpisodeRecord) -> String {
    let m = &rec.metrics;
    let mut parts = Vec::new();
    parts.push(match (rec.outcome, m.time_to_dock_s) {
        (Outcome::Docked, Some(t)) => format!("docked in {t:.2} s"),
        (Outcome::Docked, None) => "docked".to_owned(),
        (o, _) if rec.reason.is_empty() => format!("{} at {:.2} s", o.as_str(), rec.end_s),
        (o, _) => format!("{} at {:.2} s ({})", o.as_str(), rec.end_s, rec.reason),
    });
    if let Some(d) = m.docking_error_mm {
        parts.push(format!("docking error {d:.2} mm"));
    }
    if let Some(b) = m.blind_s {
        parts.push(format!("blind {b:.2} s"));
    }
    parts.push(format!("peak accel {:.1} mm/s²", m.peak_accel_mm_s2));
    if let Some(p) = m.max_prediction_error_mm {
        parts.push(format!("max Z prediction error {p:.1} mm"));
    }
    parts.push(format!("{}/{} frames located", m.frames_located, m.frames));
    match m.collisions.len() {
        0 => {}
        1 => parts.push("1 collision".to_owned()),
        n => parts.push(format!("{n} collisions")),
    }
    parts.push(format!("wall {:.2} s", rec.wall_s));
    parts.join(", ")
}

/// `trajectory.csv`: a header, then one row per sample.
fn trajectory_csv(samples: &[Sample]) -> String {
    let mut out = String::from("t_s");
    for prefix in [
        "target_true",
        "target_measured",
        "target_predicted",
        "chaser_true",
        "chaser_commanded",
    ] {
        for c in COMPONENTS {
            let _ = write!(out, ",{prefix}_{c}");
        }
    }
    out.push_str(",phase\n");
    let cells = |out: &mut String, p: Option<[f64; 6]>| {
        for k in 0..6 {
            match p {
                Some(p) => {
                    let _ = write!(out, ",{}", p[k]);
                }
                None => out.push(','),
            }
        }
    };
    for s in samples {
        let _ = write!(out, "{}", s.t_s);
        cells(&mut out, Some(s.target_true.components()));
        cells(&mut out, s.target_measured.map(|p| p.components()));
        cells(&mut out, s.target_predicted.map(|p| p.components()));
        cells(&mut out, Some(s.chaser_true.components()));
        cells(&mut out, Some(s.chaser_commanded.components()));
        let _ = writeln!(out, ",{}", s.phase);
    }
    out
}

/// A CSV cell in double quotes, inner quotes doubled.
fn quoted(s: &str) -> String {
    format!("\"{}\"", s.replace('"', "\"\""))
}

/// `frames.csv`: a header, then one row per frame.
fn frames_csv(rec: &EpisodeRecord) -> String {
    let mut out = String::from("t_s,tires_found,located,error");
    for k in KEYPOINTS {
        let _ = write!(out, ",{k}_x_px,{k}_y_px");
    }
    out.push_str(
        ",method,rms_px,std_x_mm,std_y_mm,std_z_mm,std_roll_deg,std_pitch_deg,std_yaw_deg\n",
    );
    for f in &rec.frames {
        let _ = write!(
            out,
            "{},{},{},{}",
            f.t_s,
            f.tires_found,
            f.located,
            f.error.as_deref().map(quoted).unwrap_or_default()
        );
        match &f.keypoints_px {
            Some(kp) => {
                for p in kp {
                    let _ = write!(out, ",{},{}", p[0], p[1]);
                }
            }
            None => out.push_str(",,,,,,"),
        }
        let method = f.method.map(controller::locate::Method::name);
        let _ = write!(
            out,
            ",{},{}",
            method.unwrap_or_default(),
            f.rms_px.map(|v| v.to_string()).unwrap_or_default()
        );
        match &f.std {
            Some(s) => {
                let [x, y, z] = s.position_mm;
                let _ = write!(
                    out,
                    ",{x},{y},{z},{},{},{}",
                    s.roll_deg, s.pitch_deg, s.yaw_deg
                );
            }
            None => out.push_str(",,,,,,"),
        }
        out.push('\n');
    }
    out
}

/// Vertical lines where the phase changes, labelled with the phase entered.
fn phase_lines(samples: &[Sample]) -> Vec<(f64, String)> {
    samples
        .windows(2)
        .filter(|w| w[0].phase != w[1].phase)
        .map(|w| (w[1].t_s, format!("phase {}", w[1].phase)))
        .collect()
}

/// Points (t, f(sample)); `None` gives a gap.
fn series(samples: &[Sample], f: impl Fn(&Sample) -> Option<f64>) -> Vec<(f64, f64)> {
    samples
        .iter()
        .map(|s| (s.t_s, f(s).unwrap_or(f64::NAN)))
        .collect()
}

/// Axis descriptions of the six components.
const AXES: [&str; 6] = [
    "X1 (mm)",
    "Y1 (mm)",
    "Z1 (down, mm)",
    "roll (deg)",
    "pitch (deg)",
    "yaw (deg)",
];

/// Names of the six components for panel titles.
const NAMES: [&str; 6] = ["X", "Y", "Z", "roll", "pitch", "yaw"];

/// The time panel of component `k`: target true, measured, predicted (+ H_T on Z) and
/// chaser O3 true, with the phase changes.
fn component_panel(rec: &EpisodeRecord, k: usize, h_t_mm: f64, tag: &str) -> Panel {
    let s = &rec.samples;
    let add = if k == 2 { h_t_mm } else { 0.0 };
    let pred_label = if k == 2 {
        "predicted + H_T"
    } else {
        "predicted"
    };
    let mut pred = Curve::new(
        pred_label,
        series(s, |x| x.target_predicted.map(|p| p.components()[k] + add)),
        PRED_C,
        Stroke::Dashed,
    );
    pred.width = 2;
    let mut meas = Curve::new(
        "target measured",
        series(s, |x| x.target_measured.map(|p| p.components()[k])),
        MEAS_C,
        Stroke::Solid,
    );
    meas.width = 1;
    Panel {
        title: format!("{tag}{} of the gear (O2) and the chaser (O3)", NAMES[k]),
        x_label: "t (s)".to_owned(),
        y_label: AXES[k].to_owned(),
        curves: vec![
            Curve::new(
                "target true",
                series(s, |x| Some(x.target_true.components()[k])),
                TRUE_C,
                Stroke::Solid,
            ),
            meas,
            pred,
            Curve::new(
                "chaser O3 true",
                series(s, |x| Some(x.chaser_true.components()[k])),
                CHASER_C,
                Stroke::Solid,
            ),
        ],
        vlines: phase_lines(s),
        invert_y: false,
        equal_aspect: false,
    }
}

/// Fig. 18: Z, X and pitch against time.
fn fig18(rec: &EpisodeRecord, h_t_mm: f64) -> Result<Vec<u8>, DrawError> {
    let panels = [
        component_panel(rec, 2, h_t_mm, "(a) "),
        component_panel(rec, 0, h_t_mm, "(b) "),
        component_panel(rec, 4, h_t_mm, "(c) "),
    ];
    panels_png(
        "Fig. 18: Z, X and pitch (phase changes marked)",
        (1000, 1200),
        (3, 1),
        &panels,
    )
}

/// Fig. 20: the six components against time, 2 rows × 3 columns in the paper's order
/// (Z, X, Y, roll, pitch, yaw).
fn fig20(rec: &EpisodeRecord, h_t_mm: f64) -> Result<Vec<u8>, DrawError> {
    const ORDER: [(usize, &str); 6] = [
        (2, "(a) "),
        (0, "(b) "),
        (1, "(c) "),
        (3, "(d) "),
        (4, "(e) "),
        (5, "(f) "),
    ];
    let panels: Vec<Panel> = ORDER
        .iter()
        .map(|&(k, tag)| component_panel(rec, k, h_t_mm, tag))
        .collect();
    panels_png(
        "Fig. 20: six components of the gear and the chaser",
        (1650, 950),
        (2, 3),
        &panels,
    )
}

/// Fig. 19: predicted − measured and predicted − true Z at each measurement, with the
/// ±4 mm redundancy of the paper.
fn fig19(rec: &EpisodeRecord) -> Result<Vec<u8>, DrawError> {
    let p = &rec.predictions;
    let vs_meas: Vec<(f64, f64)> = p
        .iter()
        .map(|c| (c.t_s, c.predicted_z_mm - c.measured_z_mm))
        .collect();
    let vs_true: Vec<(f64, f64)> = p
        .iter()
        .map(|c| (c.t_s, c.predicted_z_mm - c.true_z_mm))
        .collect();
    let times = p
        .iter()
        .map(|c| c.t_s)
        .chain(rec.samples.iter().map(|s| s.t_s))
        .filter(|t| t.is_finite());
    let (t0, t1) = times.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
        (a.min(t), b.max(t))
    });
    let mut curves = Vec::new();
    for (label, pts, colour) in [
        ("predicted − measured Z", vs_meas, BLUE),
        ("predicted − true Z", vs_true, TRUE_C),
    ] {
        let mut line = Curve::new(label, pts.clone(), colour, Stroke::Solid);
        line.width = 1;
        curves.push(line);
        let mut dots = Curve::new("", pts, colour, Stroke::Markers);
        dots.width = 2;
        curves.push(dots);
    }
    if t0.is_finite() {
        for (label, y) in [("±4 mm", 4.0), ("", -4.0)] {
            curves.push(Curve::new(
                label,
                vec![(t0, y), (t1, y)],
                RGBColor(110, 110, 110),
                Stroke::Dashed,
            ));
        }
    }
    let panel = Panel {
        title: "predicted Z (before the measurement arrived) against measured and true".to_owned(),
        x_label: "t (s)".to_owned(),
        y_label: "error (mm)".to_owned(),
        curves,
        vlines: phase_lines(&rec.samples),
        invert_y: false,
        equal_aspect: false,
    };
    panels_png(
        "Fig. 19: Z prediction error at each measurement",
        (1000, 600),
        (1, 1),
        &[panel],
    )
}

/// The gear's keypoints A, B, C in O1 at the target pose `p`.
fn gear_triangle(gear: &GearGeometry, p: &GearPose) -> [DVec3; 3] {
    gear.keypoints().map(|k| p.to_nav(k))
}

/// The chaser's cradle points in O1 at the O3 pose `p`: where the gear's keypoints sit
/// when docked, `h_t_mm` above O3 (body −z, since O3 is `h_t_mm` below O2).
fn chaser_triangle(gear: &GearGeometry, p: &ChaserPose, h_t_mm: f64) -> [DVec3; 3] {
    gear.keypoints().map(|k| p.to_nav(k - DVec3::Z * h_t_mm))
}

/// A closed polyline A, B, C, A projected with `proj`.
fn closed(tri: &[DVec3; 3], proj: fn(DVec3) -> (f64, f64)) -> Vec<(f64, f64)> {
    let mut v: Vec<(f64, f64)> = tri.iter().map(|p| proj(*p)).collect();
    v.push(proj(tri[0]));
    v
}

/// Indices of the samples every ~0.5 s (the first of each half second).
fn every_half_second(samples: &[Sample]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut last = None;
    for (i, s) in samples.iter().enumerate() {
        let slot = (s.t_s / 0.5).floor();
        if slot.is_finite() && last != Some(slot) {
            out.push(i);
            last = Some(slot);
        }
    }
    out
}

/// A Fig. 21 view: title, y axis description, projection of an O1 point, and the pose
/// component on the y axis.
type View = (&'static str, &'static str, fn(DVec3) -> (f64, f64), usize);

/// Fig. 21: side view X1–Z1 and top view X1–Y1 of the gear's and the chaser's triangles
/// every ~0.5 s, the O2 and O3 paths, the final triangles solid.
fn fig21(rec: &EpisodeRecord, gear: &GearGeometry, h_t_mm: f64) -> Result<Vec<u8>, DrawError> {
    let s = &rec.samples;
    let picks = every_half_second(s);
    let views: [View; 2] = [
        (
            "side view (X1–Z1, up is up)",
            "Z1 (down, mm)",
            |p| (p.x, p.z),
            2,
        ),
        ("top view (X1–Y1, from above)", "Y1 (mm)", |p| (p.x, p.y), 1),
    ];
    let mut panels = Vec::new();
    for (title, y_label, proj, axis) in views {
        let mut curves = Vec::new();
        for (n, &i) in picks.iter().enumerate() {
            let (gl, cl) = if n == 0 {
                ("gear ABC every 0.5 s", "chaser cradles every 0.5 s")
            } else {
                ("", "")
            };
            let mut g = Curve::new(
                gl,
                closed(&gear_triangle(gear, &s[i].target_true), proj),
                TRUE_C,
                Stroke::Dashed,
            );
            g.width = 1;
            let mut c = Curve::new(
                cl,
                closed(&chaser_triangle(gear, &s[i].chaser_true, h_t_mm), proj),
                CHASER_C,
                Stroke::Dashed,
            );
            c.width = 1;
            curves.push(g);
            curves.push(c);
        }
        let path = |f: fn(&Sample) -> DVec3| -> Vec<(f64, f64)> {
            s.iter()
                .map(|x| {
                    let p = f(x);
                    (p.x, p[axis])
                })
                .collect()
        };
        curves.push(Curve::new(
            "O2 path",
            path(|x| x.target_true.position_mm),
            TRUE_C,
            Stroke::Solid,
        ));
        curves.push(Curve::new(
            "O3 path",
            path(|x| x.chaser_true.position_mm),
            CHASER_C,
            Stroke::Solid,
        ));
        if let Some(last) = s.last() {
            curves.push(Curve::new(
                "final gear ABC",
                closed(&gear_triangle(gear, &last.target_true), proj),
                BLUE,
                Stroke::Solid,
            ));
            curves.push(Curve::new(
                "final chaser cradles",
                closed(&chaser_triangle(gear, &last.chaser_true, h_t_mm), proj),
                GREEN,
                Stroke::Solid,
            ));
        }
        panels.push(Panel {
            title: title.to_owned(),
            x_label: "X1 (mm)".to_owned(),
            y_label: y_label.to_owned(),
            curves,
            vlines: Vec::new(),
            invert_y: true,
            equal_aspect: true,
        });
    }
    panels_png(
        "Fig. 21: gear (red) and chaser (black) triangles",
        (1100, 1200),
        (2, 1),
        &panels,
    )
}

/// The contact sheet's size for `n` thumbnails of height `thumb_h`: (width, height).
fn sheet_size(n: usize, thumb_h: u32) -> (u32, u32) {
    let cols = n.clamp(1, SHEET_COLS) as u32;
    let rows = n.div_ceil(SHEET_COLS).max(1) as u32;
    (
        cols * THUMB_W + (cols + 1) * SHEET_PAD,
        rows * thumb_h + (rows + 1) * SHEET_PAD,
    )
}

/// A contact-sheet thumbnail: time, image, scale from the frame, keypoints (frame pixels).
type Thumb = (f64, image::RgbaImage, f64, Option<[[f64; 2]; 3]>);

/// The kept frames as a grid of thumbnails, the keypoints found as crosses (A red, B
/// green, C blue), the time in the top-left corner.
fn contact_sheet(rec: &EpisodeRecord) -> Result<Vec<u8>, DrawError> {
    let thumbs: Vec<Thumb> = rec
        .kept_frames
        .iter()
        .filter(|(_, img, _)| img.width() > 0 && img.height() > 0)
        .map(|(t, img, kp)| {
            let scale = f64::from(THUMB_W) / f64::from(img.width());
            let h = ((f64::from(img.height()) * scale).round() as u32).max(1);
            let small =
                image::imageops::resize(img, THUMB_W, h, image::imageops::FilterType::Triangle);
            (*t, small, scale, *kp)
        })
        .collect();
    let thumb_h = thumbs.iter().map(|t| t.1.height()).max().unwrap_or(1);
    let (w, h) = sheet_size(thumbs.len(), thumb_h);
    let place = |i: usize| -> (u32, u32) {
        let (c, r) = ((i % SHEET_COLS) as u32, (i / SHEET_COLS) as u32);
        (
            SHEET_PAD + c * (THUMB_W + SHEET_PAD),
            SHEET_PAD + r * (thumb_h + SHEET_PAD),
        )
    };
    let mut canvas = image::RgbImage::from_pixel(w, h, image::Rgb([40, 40, 40]));
    for (i, (_, img, _, _)) in thumbs.iter().enumerate() {
        let (x0, y0) = place(i);
        let rgb = image::DynamicImage::ImageRgba8(img.clone()).into_rgb8();
        image::imageops::replace(&mut canvas, &rgb, i64::from(x0), i64::from(y0));
    }
    render_png_on(canvas, |root| {
        for (i, (t, _, scale, kp)) in thumbs.iter().enumerate() {
            let (x0, y0) = place(i);
            let caption = match kp {
                Some(_) => format!("t = {t:.2} s"),
                None => format!("t = {t:.2} s (no keypoints)"),
            };
            root.draw(&Rectangle::new(
                [
                    (x0 as i32, y0 as i32),
                    (
                        (x0 + 10 + 9 * caption.len() as u32) as i32,
                        (y0 + 22) as i32,
                    ),
                ],
                BLACK.mix(0.6).filled(),
            ))?;
            root.draw(&Text::new(
                caption,
                (x0 as i32 + 5, y0 as i32 + 3),
                ("sans-serif", 15).into_font().color(&WHITE),
            ))?;
            if let Some(kp) = kp {
                for (k, p) in kp.iter().enumerate() {
                    if !(p[0].is_finite() && p[1].is_finite()) {
                        continue;
                    }
                    let colour = [TRUE_C, GREEN, BLUE][k];
                    let at = (
                        x0 as i32 + (p[0] * scale).round() as i32,
                        y0 as i32 + (p[1] * scale).round() as i32,
                    );
                    root.draw(&Cross::new(at, 5, colour.stroke_width(2)))?;
                    root.draw(&Text::new(
                        KEYPOINTS[k],
                        (at.0 + 6, at.1 - 16),
                        ("sans-serif", 13).into_font().color(&colour),
                    ))?;
                }
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::record::{FrameRecord, Metrics, PredictionCheck};

    const N: usize = 300;

    fn record() -> EpisodeRecord {
        let samples: Vec<Sample> = (0..N)
            .map(|i| {
                let t = i as f64 * 0.04;
                let z = -300.0 + 40.0 * (t * 0.8).sin();
                let target = [400.0 + 5.0 * t, 2.0 * t.sin(), z, 1.0, 2.0 * t.cos(), 0.5];
                let meas = (i % 7 != 0).then(|| {
                    let mut m = target;
                    m[2] += 1.0;
                    m
                });
                let pred = (i > 20).then(|| {
                    let mut p = target;
                    p[2] -= 0.5;
                    p
                });
                let chase = t / (N as f64 * 0.04);
                let chaser = [
                    400.0 + 5.0 * t * chase,
                    0.0,
                    -100.0 + (z + 55.0 + 100.0) * chase,
                    0.0,
                    2.0 * chase,
                    0.0,
                ];
                let gear = |c: [f64; 6]| GearPose {
                    position_mm: DVec3::new(c[0], c[1], c[2]),
                    roll_deg: c[3],
                    pitch_deg: c[4],
                    yaw_deg: c[5],
                };
                let chaser = ChaserPose {
                    position_mm: DVec3::new(chaser[0], chaser[1], chaser[2]),
                    roll_deg: chaser[3],
                    pitch_deg: chaser[4],
                    yaw_deg: chaser[5],
                };
                Sample {
                    t_s: t,
                    target_true: gear(target),
                    target_measured: meas.map(gear),
                    target_predicted: pred.map(gear),
                    chaser_true: chaser,
                    chaser_commanded: chaser,
                    phase: (1 + i / 80).min(4) as u8,
                }
            })
            .collect();
        let frames = (0..46)
            .map(|i| FrameRecord {
                t_s: i as f64 * 0.26,
                tires_found: 4,
                located: i != 5,
                error: (i == 5).then(|| "only \"2\" tires".to_owned()),
                keypoints_px: (i != 5).then_some([[600.0, 500.0], [700.0, 450.0], [700.0, 550.0]]),
                method: None,
                rms_px: None,
                std: None,
            })
            .collect();
        let predictions = (0..8)
            .map(|i| PredictionCheck {
                t_s: 1.0 + i as f64 * 0.26,
                predicted_z_mm: -300.0 + i as f64,
                measured_z_mm: -301.5,
                true_z_mm: -300.5,
            })
            .collect();
        let grey = image::RgbaImage::from_pixel(1280, 1024, image::Rgba([128, 128, 128, 255]));
        let kept_frames = vec![
            (
                0.0,
                grey.clone(),
                Some([[600.0, 500.0], [700.0, 450.0], [700.0, 550.0]]),
            ),
            (5.2, grey.clone(), None),
            (
                11.7,
                grey,
                Some([[640.0, 512.0], [900.0, 300.0], [900.0, 700.0]]),
            ),
        ];
        EpisodeRecord {
            outcome: Outcome::Docked,
            reason: "all three tires locked".to_owned(),
            end_s: 12.0,
            metrics: Metrics {
                docking_errors_mm: Some([1.0, 1.2, 0.8]),
                docking_error_mm: Some(1.2),
                time_to_dock_s: Some(11.96),
                peak_commanded_accel_mm_s2: 40.0,
                peak_chase_z_accel_mm_s2: 3.0,
                peak_accel_mm_s2: 45.6,
                max_prediction_error_mm: Some(2.1),
                max_prediction_error_true_mm: Some(1.5),
                frames: 46,
                frames_located: 45,
                frames_dropped: 0,
                catches_put_off: 0,
                frames_in_part: 0,
                frames_in_part_retried: 0,
                blind_s: Some(0.41),
                collisions: Vec::new(),
            },
            settings: crate::episode::EpisodeSettings {
                scene: "test".into(),
                seed: 1,
                ..Default::default()
            },
            wall_s: 1.234,
            samples,
            frames,
            predictions,
            kept_frames,
        }
    }

    #[test]
    fn writes_every_file() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("ep");
        let rec = record();
        let files = write_episode(&out, &rec, &GearGeometry::default(), 55.0).unwrap();
        let names: Vec<String> = files
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "episode.json",
                "trajectory.csv",
                "frames.csv",
                "fig18_z_x_pitch.png",
                "fig19_prediction_error.png",
                "fig20_six_components.png",
                "fig21_triangles.png",
                "contact_sheet.png",
            ]
        );
        for f in &files {
            assert!(std::fs::metadata(f).unwrap().len() > 0, "{}", f.display());
        }
        // No temporaries left behind.
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), files.len());

        let sizes = [
            ("fig18_z_x_pitch.png", (1000, 1200)),
            ("fig19_prediction_error.png", (1000, 600)),
            ("fig20_six_components.png", (1650, 950)),
            ("fig21_triangles.png", (1100, 1200)),
            ("contact_sheet.png", (3 * 320 + 4 * 4, 256 + 2 * 4)),
        ];
        for (name, size) in sizes {
            let img = image::open(out.join(name)).unwrap();
            assert_eq!((img.width(), img.height()), size, "{name}");
        }

        let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(rows.len(), 1 + N);
        let header: Vec<&str> = rows[0].split(',').collect();
        assert_eq!(header.len(), 32);
        assert_eq!(header[0], "t_s");
        assert_eq!(header[1], "target_true_x_mm");
        assert!(header.contains(&"chaser_commanded_pitch_deg"));
        assert_eq!(header[31], "phase");
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        for (i, row) in rows[1..].iter().enumerate() {
            let cells: Vec<&str> = row.split(',').collect();
            assert_eq!(cells.len(), 32, "row {i}");
            let measured = &cells[col("target_measured_x_mm")..=col("target_measured_yaw_deg")];
            assert_eq!(measured.iter().all(|c| c.is_empty()), i % 7 == 0, "row {i}");
            assert!(
                measured.iter().all(|c| c.is_empty())
                    || measured.iter().all(|c| c.parse::<f64>().is_ok())
            );
            assert_eq!(cells[col("target_predicted_z_mm")].is_empty(), i <= 20);
            assert!(cells[col("chaser_true_z_mm")].parse::<f64>().is_ok());
        }

        let frames = std::fs::read_to_string(out.join("frames.csv")).unwrap();
        let rows: Vec<&str> = frames.lines().collect();
        assert_eq!(rows.len(), 1 + rec.frames.len());
        // t, tires, located, error, 3 keypoints × 2, method, rms, 6 standard deviations.
        assert_eq!(rows[0].split(',').count(), 18);
        assert!(rows[6].contains("\"only \"\"2\"\" tires\""));
        assert!(rows[6].ends_with(",,,,,,,,,,,,,,"));
        assert_eq!(rows[1].split(',').count(), 18);

        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("episode.json")).unwrap()).unwrap();
        assert_eq!(json["outcome"], "docked");
        assert!(json.get("samples").is_none());
        assert!(json.get("kept_frames").is_none());
    }

    #[test]
    fn no_kept_frames_no_predictions_no_sheet() {
        let dir = tempfile::tempdir().unwrap();
        let mut rec = record();
        rec.kept_frames.clear();
        rec.predictions.clear();
        rec.samples.truncate(1);
        let files = write_episode(dir.path(), &rec, &GearGeometry::default(), 55.0).unwrap();
        assert_eq!(files.len(), 7);
        assert!(!dir.path().join("contact_sheet.png").exists());
        rec.samples.clear();
        assert_eq!(
            write_episode(dir.path(), &rec, &GearGeometry::default(), 55.0)
                .unwrap()
                .len(),
            7
        );
    }

    #[test]
    fn unwritable_dir_names_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("plain");
        std::fs::write(&file, b"x").unwrap();
        let bad = file.join("report");
        let err = write_episode(&bad, &record(), &GearGeometry::default(), 55.0).unwrap_err();
        assert_eq!(err.path, bad);
        assert!(
            err.to_string().contains(&bad.display().to_string()),
            "{err}"
        );
    }

    #[test]
    fn chaser_triangle_meets_the_gear_when_docked() {
        let g = GearGeometry::default();
        let target = GearPose {
            position_mm: DVec3::new(400.0, 10.0, -300.0),
            roll_deg: 2.0,
            pitch_deg: -3.0,
            yaw_deg: 5.0,
        };
        let chaser = ChaserPose {
            position_mm: target.to_nav(DVec3::Z * 55.0),
            roll_deg: 2.0,
            pitch_deg: -3.0,
            yaw_deg: 5.0,
        };
        for (a, b) in gear_triangle(&g, &target)
            .iter()
            .zip(chaser_triangle(&g, &chaser, 55.0))
        {
            assert!(a.distance(b) < 1e-9);
        }
    }

    #[test]
    fn summary_adapts_to_missing_values() {
        let mut rec = record();
        assert_eq!(
            summary_line(&rec),
            "docked in 11.96 s, docking error 1.20 mm, blind 0.41 s, peak accel 45.6 mm/s², \
             max Z prediction error 2.1 mm, 45/46 frames located, wall 1.23 s"
        );
        rec.outcome = Outcome::Timeout;
        rec.reason = "duration ran out".to_owned();
        rec.metrics.docking_error_mm = None;
        rec.metrics.time_to_dock_s = None;
        rec.metrics.max_prediction_error_mm = None;
        rec.metrics.blind_s = None;
        let s = summary_line(&rec);
        assert!(
            s.starts_with("timeout at 12.00 s (duration ran out), peak accel"),
            "{s}"
        );
        assert!(
            !s.contains("docking error") && !s.contains("prediction") && !s.contains("blind"),
            "{s}"
        );
    }
}
