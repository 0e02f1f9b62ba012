//! Camera frames of the whole testbed (every collider drawn by wgpu) and the datasets
//! written from them: a golden image, ground truth landing on tire pixels, the controller
//! recovering the pose from rendered frames over the target's motion range, occlusion by
//! the chaser, camera effects, and every dataset label checked against the scene.
//!
//! Regenerate the golden image with `DOCKSIM_REGENERATE_GOLDEN=1 cargo test -p sim --test
//! testbed_frames golden`.

use std::path::{Path, PathBuf};

use controller::Locator;
use controller::camera::Distortion;
use controller::frames::NavFromGripper;
use controller::gear::GearPose;
use controller::vision::Frame;
use glam::{DMat3, DVec3};
use image::RgbaImage;
use rand::{RngExt, SeedableRng};
use sim::Scene;
use sim::frames::{FrameSource, ViewKind};
use sim::render::View;
use sim::render::testbed::tire_id_of;
use sim::world::mount::chaser_home_o3;
use sim::world::testbed::Testbed;

// The end-to-end tests' helpers (`docksim_tests`), one file for both packages.
#[allow(dead_code)]
#[path = "../../tests/src/lib.rs"]
mod support;
use support::scene;

fn golden_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/testbed_camera_rest.png")
}

fn source(s: &Scene) -> FrameSource {
    FrameSource::new(s, ViewKind::Camera).unwrap_or_else(|e| panic!("{e}"))
}

fn placed(s: &Scene, gear: &GearPose, chaser: Option<DVec3>) -> Testbed {
    s.testbed_posed(
        Some(gear),
        chaser.map(|o| NavFromGripper::new(DMat3::IDENTITY, o)),
    )
    .unwrap_or_else(|e| panic!("{gear:?}: {e}"))
}

/// Random poses within the scene's motion excursion about its rest pose.
fn motion_poses(s: &Scene, n: usize, seed: u64) -> Vec<GearPose> {
    let t = s.target.as_ref().expect("target");
    let (rest, ex) = (t.rest_pose(), t.motion.max_excursion());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let mut d = [0.0; 6];
            for (k, v) in d.iter_mut().enumerate() {
                if ex[k] > 0.0 {
                    *v = rng.random_range(-ex[k]..=ex[k]);
                }
            }
            GearPose {
                position_mm: rest.position_mm + DVec3::new(d[0], d[1], d[2]),
                roll_deg: rest.roll_deg + d[3],
                pitch_deg: rest.pitch_deg + d[4],
                yaw_deg: rest.yaw_deg + d[5],
            }
        })
        .collect()
}

fn dark(p: &image::Rgba<u8>) -> bool {
    p[0] < 60 && p[1] < 60 && p[2] < 60
}

#[test]
fn golden_camera_frame_at_rest() {
    let s = scene("z-motion.json");
    let tb = s.testbed().expect("testbed");
    let img = source(&s).frame(&tb, 1).expect("frame");
    let path = golden_path();
    if std::env::var_os("DOCKSIM_REGENERATE_GOLDEN").is_some() {
        std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
        img.save(&path).expect("write golden");
        eprintln!("regenerated {}", path.display());
        return;
    }
    let golden = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e} (regenerate with DOCKSIM_REGENERATE_GOLDEN=1)",
                path.display()
            )
        })
        .into_rgba8();
    assert_eq!(golden.dimensions(), img.dimensions());
    // Rasterizers may differ on edge pixels (GL vs Vulkan, driver versions): allow 0.3 % of
    // the pixels to differ by more than 24 levels and a mean difference under 0.3 levels.
    let mut big = 0usize;
    let mut sum = 0u64;
    for (a, b) in golden.pixels().zip(img.pixels()) {
        let d = (0..3).map(|c| a[c].abs_diff(b[c])).max().unwrap_or(0);
        sum += u64::from(d);
        if d > 24 {
            big += 1;
        }
    }
    let n = (img.width() * img.height()) as usize;
    let mean = sum as f64 / n as f64;
    eprintln!("golden: {big} px differ by > 24 levels, mean difference {mean:.4}");
    assert!(big * 1000 < 3 * n, "{big} of {n} px differ by > 24 levels");
    assert!(mean < 0.3, "mean difference {mean}");
}

#[test]
fn true_tire_centres_land_on_tire_pixels() {
    let s = scene("compound.json");
    let mut src = source(&s);
    for pose in motion_poses(&s, 8, 11) {
        let tb = placed(&s, &pose, None);
        let img = src.frame(&tb, 1).expect("frame");
        // The tires drawn are where the physics put them; their centres are the truth.
        let truth = tb.gear_pose();
        for c in s.gear.tire_centres() {
            let px = s.camera.project_nav(truth.to_nav(c)).expect("in front");
            let p = img.get_pixel(px.x as u32, px.y as u32);
            assert!(dark(p), "{pose:?}: tire centre {px:?} shows {p:?}");
        }
    }
}

fn locator(s: &Scene) -> Locator {
    Locator::new(s.camera, s.gear, s.vision, s.pose).expect("locator")
}

fn check_located(s: &Scene, src: &mut FrameSource, poses: &[GearPose]) -> usize {
    let mut loc = locator(s);
    let mut located = 0;
    let (mut worst_p, mut worst_a) = (0.0f64, 0.0f64);
    for pose in poses {
        let tb = placed(s, pose, None);
        let img = src.frame(&tb, 3).expect("frame");
        let truth = tb.gear_pose();
        match loc.locate(&Frame::from_rgba(&img), None) {
            Ok(got) => {
                let (dp, da) = got.pose().error_to(&truth);
                assert!(dp < 1.5 && da < 0.5, "{truth:?}: {dp:.3} mm, {da:.3}°");
                worst_p = worst_p.max(dp);
                worst_a = worst_a.max(da);
                located += 1;
            }
            Err(e) => eprintln!("{truth:?}: refused: {e}"),
        }
    }
    eprintln!("worst error {worst_p:.3} mm, {worst_a:.3}° over {located} frames");
    located
}

#[test]
fn locate_recovers_the_pose_over_the_motion_range() {
    // The paper's experimental errors (Fig. 15): 1.5 mm and 0.5°.
    for (name, n) in [("compound.json", 16), ("z-motion.json", 6)] {
        let s = scene(name);
        let mut src = source(&s);
        let poses = motion_poses(&s, n, 5);
        let located = check_located(&s, &mut src, &poses);
        eprintln!("{name}: {located} of {n} rendered frames located (all within 1.5 mm / 0.5°)");
        assert!(
            located * 10 >= n * 9,
            "{name}: only {located} of {n} located"
        );
    }
}

#[test]
fn locate_works_through_lens_distortion_noise_and_defocus() {
    let mut s = scene("compound.json");
    s.camera.distortion = Distortion {
        k1: -0.12,
        k2: 0.03,
        p1: 0.0008,
        p2: -0.0005,
        k3: 0.0,
    };
    s.noise.pixel_sigma = 3.0;
    s.noise.defocus_sigma_px = 1.0;
    s.noise.exposure = 0.9;
    let mut src = source(&s);
    let poses = motion_poses(&s, 6, 21);
    let located = check_located(&s, &mut src, &poses);
    assert!(located >= 5, "{located} of 6 located");
}

#[test]
fn motion_blur_smears_a_moving_target() {
    let mut s = scene("z-motion.json");
    s.noise.exposure_time_s = 0.1;
    s.noise.motion_samples = 5;
    let sharp_scene = scene("z-motion.json");
    // 1.5 s into the motion: the target moves at ~13 mm/s along Z.
    let tb = sim::frames::testbed_at(&s, 1.5).expect("testbed");
    let blurred = source(&s).frame(&tb, 1).expect("frame");
    let sharp = source(&sharp_scene).frame(&tb, 1).expect("frame");
    let grey = |p: &image::Rgba<u8>| p[0] > 40 && p[0] < 180;
    let mixed_blur = blurred.pixels().filter(|p| grey(p)).count();
    let mixed_sharp = sharp.pixels().filter(|p| grey(p)).count();
    assert!(
        mixed_blur > mixed_sharp + 500,
        "blurred {mixed_blur} vs sharp {mixed_sharp} mid-grey pixels"
    );
    // A still target is not blurred: velocities are zero at a placed pose.
    let still = placed(&s, &s.target.as_ref().expect("t").rest_pose(), None);
    let a = source(&s).frame(&still, 1).expect("frame");
    let b = source(&sharp_scene).frame(&still, 1).expect("frame");
    assert_eq!(a.as_raw(), b.as_raw());
}

/// The most of a tire the gear's own struts and axles hide from the camera when nothing
/// else stands in front (about twice the 1.8 % measured at rest, for the poses of the
/// scenes' motion ranges).
const STRUTS_HIDE_AT_MOST: f64 = 0.04;

#[test]
fn a_raised_level_chaser_hides_the_rear_tires() {
    let s = scene("z-motion.json");
    let c = s.chaser.as_ref().expect("chaser");
    let rest = s.target.as_ref().expect("target").rest_pose();
    let mut src = source(&s);
    let view = View::camera(&s.camera);
    let count = |img: &RgbaImage| {
        let mut n = [0usize; 4];
        for p in img.pixels() {
            if let Some(k) = tire_id_of(p) {
                n[k] += 1;
            }
        }
        n
    };
    let home = placed(&s, &rest, None);
    let seen_home = count(&src.label_pass(&home, &view, true).expect("pass"));
    let all_home = count(&src.label_pass(&home, &view, false).expect("pass"));
    // At the start only the gear's own struts and axles stand in front of a tire (the
    // front strut and axle in the gap between the front tires, each rear stub axle beside
    // its tire): measured 0.6 % of each front tire and 1.8 % of each rear one.
    eprintln!("home: seen {seen_home:?} of {all_home:?}");
    for k in 0..4 {
        let hidden = 1.0 - seen_home[k] as f64 / all_home[k] as f64;
        assert!(
            hidden < STRUTS_HIDE_AT_MOST,
            "at the start only the struts hide tire {k}: {hidden}"
        );
    }
    // Straight up to 10 mm short of the docking height, level: the mechanism's front edge
    // stands in the sight line to the rear tires.
    let up = c.mechanism.h_ct_mm + c.mechanism.h_c_mm - c.mechanism.h_t_mm - 10.0;
    let raised = placed(&s, &rest, Some(chaser_home_o3(c) - DVec3::Z * up));
    let seen = count(&src.label_pass(&raised, &view, true).expect("pass"));
    let all = count(&src.label_pass(&raised, &view, false).expect("pass"));
    eprintln!("raised: seen {seen:?} of {all:?}");
    assert!(
        seen[2] < all[2] && seen[3] < all[3],
        "rear tires not hidden: {seen:?} of {all:?}"
    );
}

fn read_json(p: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().expect("number")
}

#[test]
fn dataset_labels_match_the_scene_and_repeat() {
    let s = scene("compound.json");
    let dir = tempfile::tempdir().expect("tempdir");
    let opts = |out: PathBuf| sim::dataset::DatasetOptions {
        frames: 8,
        seed: 4,
        out,
        randomize_lighting: true,
        randomize_noise: false,
        occluded_fraction: 0.5,
        progress: Default::default(),
        workers: Default::default(),
        split: sim::dataset::DEFAULT_SPLIT.into(),
        domain: Default::default(),
    };
    let a = dir.path().join("a");
    let summary = sim::dataset::generate(&s, &opts(a.clone())).expect("dataset");
    assert_eq!(summary.frames, 8);
    for f in [
        "README.md",
        "coco_keypoints.json",
        "models/obj_000001.ply",
        "models/models_info.json",
        "train_pbr/000000/scene_camera.json",
        "train_pbr/000000/scene_gt.json",
        "train_pbr/000000/scene_gt_info.json",
    ] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    let cams = read_json(&a.join("train_pbr/000000/scene_camera.json"));
    let gts = read_json(&a.join("train_pbr/000000/scene_gt.json"));
    let infos = read_json(&a.join("train_pbr/000000/scene_gt_info.json"));
    let coco = read_json(&a.join("coco_keypoints.json"));
    let anns = coco["annotations"].as_array().expect("annotations");
    assert_eq!(anns.len(), 8);
    let mut raised = 0;
    for ann in anns {
        let k = ann["image_id"].as_u64().expect("id");
        let key = k.to_string();
        let img = image::open(a.join(format!("train_pbr/000000/rgb/{k:06}.png")))
            .expect("frame")
            .into_rgba8();
        assert_eq!(img.dimensions(), (s.camera.width_px, s.camera.height_px));
        // The pose in O1 is within the scene's motion range about its rest pose.
        let p = &ann["gear_pose_o1"];
        let pose = GearPose {
            position_mm: DVec3::new(f(&p["x_mm"]), f(&p["y_mm"]), f(&p["z_mm"])),
            roll_deg: f(&p["roll_deg"]),
            pitch_deg: f(&p["pitch_deg"]),
            yaw_deg: f(&p["yaw_deg"]),
        };
        let t = s.target.as_ref().expect("target");
        let ex = t.motion.max_excursion();
        let rest = t.rest_pose();
        let d = pose.position_mm - rest.position_mm;
        assert!(
            d.x.abs() <= ex[0] + 0.01 && d.y.abs() <= ex[1] + 0.01 && d.z.abs() <= ex[2] + 0.01
        );
        // BOP: p_cam = R p_model + t, projected with cam_K (OpenCV pixel centres), equals
        // our camera model's projection less half a pixel; COCO keypoints are ours.
        let kmat: Vec<f64> = cams[&key]["cam_K"]
            .as_array()
            .expect("K")
            .iter()
            .map(f)
            .collect();
        let gt = &gts[&key][0];
        let r: Vec<f64> = gt["cam_R_m2c"]
            .as_array()
            .expect("R")
            .iter()
            .map(f)
            .collect();
        let tv: Vec<f64> = gt["cam_t_m2c"]
            .as_array()
            .expect("t")
            .iter()
            .map(f)
            .collect();
        let n2c = s.camera.cam_from_nav();
        let t_expect = n2c * pose.position_mm;
        assert!((DVec3::new(tv[0], tv[1], tv[2]) - t_expect).length() < 1e-6);
        let kps: Vec<f64> = ann["keypoints"]
            .as_array()
            .expect("kps")
            .iter()
            .map(f)
            .collect();
        let model_points = {
            let kp = s.gear.keypoints();
            let c = s.gear.tire_centres();
            [kp[0], kp[1], kp[2], c[0], c[1], c[2], c[3]]
        };
        let label_seen = |j: usize| kps[3 * j + 2] as u8;
        for (j, m) in model_points.iter().enumerate() {
            let pc = DVec3::new(
                r[0] * m.x + r[1] * m.y + r[2] * m.z + tv[0],
                r[3] * m.x + r[4] * m.y + r[5] * m.z + tv[1],
                r[6] * m.x + r[7] * m.y + r[8] * m.z + tv[2],
            );
            let (u, v) = (
                kmat[0] * pc.x / pc.z + kmat[2],
                kmat[4] * pc.y / pc.z + kmat[5],
            );
            let vis = label_seen(j);
            if vis == 0 {
                continue;
            }
            assert!(
                (u + 0.5 - kps[3 * j]).abs() < 1e-6 && (v + 0.5 - kps[3 * j + 1]).abs() < 1e-6,
                "frame {k} keypoint {j}: BOP ({u}, {v}) vs COCO ({}, {})",
                kps[3 * j],
                kps[3 * j + 1]
            );
            // A keypoint marked seen at a tire centre shows a dark tire pixel.
            if j >= 3 && vis == 2 {
                let px = img.get_pixel(kps[3 * j] as u32, kps[3 * j + 1] as u32);
                assert!(dark(px), "frame {k} keypoint {j} marked seen shows {px:?}");
            }
        }
        let info = &infos[&key][0];
        let frac = f(&info["visib_fract"]);
        assert!((0.0..=1.0).contains(&frac));
        if info["chaser_raised"].as_bool().expect("bool") {
            raised += 1;
        } else {
            assert!(
                frac > 1.0 - STRUTS_HIDE_AT_MOST,
                "frame {k}: only the struts in front, yet {frac}"
            );
            assert!((3..7).all(|j| label_seen(j) == 2), "frame {k}: {kps:?}");
        }
        let bbox: Vec<i64> = info["bbox_obj"]
            .as_array()
            .expect("bbox")
            .iter()
            .map(|v| v.as_i64().expect("int"))
            .collect();
        for j in 3..7 {
            let (x, y) = (kps[3 * j], kps[3 * j + 1]);
            assert!(
                x >= bbox[0] as f64
                    && y >= bbox[1] as f64
                    && x <= (bbox[0] + bbox[2]) as f64
                    && y <= (bbox[1] + bbox[3]) as f64,
                "frame {k}: keypoint {j} outside bbox_obj {bbox:?}"
            );
        }
    }
    assert!(raised > 0, "no frame had the chaser raised");
    // The same seed gives identical files.
    let b = dir.path().join("b");
    sim::dataset::generate(&s, &opts(b.clone())).expect("dataset");
    for f in [
        "coco_keypoints.json",
        "train_pbr/000000/scene_gt.json",
        "train_pbr/000000/scene_gt_info.json",
        "train_pbr/000000/rgb/000003.png",
        "train_pbr/000000/rgb/000007.png",
    ] {
        let (x, y) = (
            std::fs::read(a.join(f)).expect("a"),
            std::fs::read(b.join(f)).expect("b"),
        );
        assert!(x == y, "{f} differs between two runs with the same seed");
    }
}

#[test]
fn dataset_into_an_unwritable_folder_is_refused() {
    let s = scene("z-motion.json");
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("not-a-folder");
    std::fs::write(&file, b"x").expect("write");
    let err = sim::dataset::generate(
        &s,
        &sim::dataset::DatasetOptions {
            frames: 2,
            seed: 1,
            out: file.join("sub"),
            randomize_lighting: false,
            randomize_noise: false,
            occluded_fraction: 0.0,
            progress: Default::default(),
            workers: Default::default(),
            split: sim::dataset::DEFAULT_SPLIT.into(),
            domain: Default::default(),
        },
    )
    .expect_err("must fail");
    let msg = err.to_string();
    assert!(
        msg.contains("not-a-folder") && msg.contains("cannot create"),
        "{msg}"
    );
}

#[test]
fn a_chaser_partly_over_the_rear_tires_is_masked_from_its_encoders() {
    // The chaser raised until its mechanism hides a quarter to three fifths of each rear
    // tire in the rendered frame. The controller's mask of its own body (from its pose
    // and the mechanism's top edge F) lets the outline fit use the visible part: located
    // within the paper's 1.5 mm and 0.5°, from scratch and tracking. Without the mask: a
    // right pose or a refusal, never a wrong pose.
    use controller::docking::own_body_occluder;
    use controller::guidance::ChaserPose;
    use controller::locate::Hints;
    let s = scene("z-motion.json");
    let c = s.chaser.as_ref().expect("chaser");
    let rest = s.target.as_ref().expect("target").rest_pose();
    let mut src = source(&s);
    let view = View::camera(&s.camera);
    let rear = |img: &RgbaImage| {
        let mut n = [0usize; 2];
        for p in img.pixels() {
            match tire_id_of(p) {
                Some(2) => n[0] += 1,
                Some(3) => n[1] += 1,
                _ => {}
            }
        }
        n
    };
    let full = c.mechanism.h_ct_mm + c.mechanism.h_c_mm - c.mechanism.h_t_mm;
    let mut found = None;
    for k in 0..60 {
        let up = full - 10.0 - k as f64;
        let o3 = chaser_home_o3(c) - DVec3::Z * up;
        let tb = placed(&s, &rest, Some(o3));
        let seen = rear(&src.label_pass(&tb, &view, true).expect("pass"));
        let all = rear(&src.label_pass(&tb, &view, false).expect("pass"));
        let hidden = |i: usize| 1.0 - seen[i] as f64 / all[i].max(1) as f64;
        if (0.25..0.6).contains(&hidden(0)) && (0.25..0.6).contains(&hidden(1)) {
            eprintln!(
                "raised {up:.0} mm: rear tires {:.2} / {:.2} hidden",
                hidden(0),
                hidden(1)
            );
            found = Some((tb, o3));
            break;
        }
    }
    let (tb, o3) = found.expect("a height that hides part of each rear tire");
    let img = src.frame(&tb, 3).expect("frame");
    let frame = Frame::from_rgba(&img);
    let truth = tb.gear_pose();
    let own = ChaserPose {
        position_mm: o3,
        ..ChaserPose::default()
    };
    let mask = own_body_occluder(&s.camera, &c.mechanism.to_guidance(), &own).expect("F in view");
    let mut loc = locator(&s);
    for prior in [None, Some(&truth)] {
        let hints = Hints {
            prior,
            occluders: std::slice::from_ref(&mask),
            ..Hints::default()
        };
        let got = loc
            .locate_with(&frame, &hints)
            .unwrap_or_else(|e| panic!("masked (prior {}): {e}", prior.is_some()));
        let (dp, da) = got.pose().error_to(&truth);
        eprintln!("masked, {:?}: {dp:.3} mm, {da:.3}°", got.method);
        assert!(dp < 1.5 && da < 0.5, "{dp} mm, {da}°");
    }
    match loc.locate(&frame, None) {
        Ok(got) => {
            let (dp, da) = got.pose().error_to(&truth);
            eprintln!("unmasked: {dp:.3} mm, {da:.3}°");
            assert!(
                dp < 1.5 && da < 0.5,
                "a wrong pose without the mask: {dp} mm, {da}°"
            );
        }
        Err(e) => eprintln!("unmasked: refused: {e}"),
    }
}

fn nums(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(f).collect()
}

/// A PLY as `write_models` writes it (ASCII, x y z nx ny nz, triangles).
fn read_ply(path: &Path) -> (Vec<DVec3>, Vec<[usize; 3]>) {
    let text = std::fs::read_to_string(path).expect("ply");
    let mut lines = text.lines();
    let (mut nv, mut nf) = (0, 0);
    for l in lines.by_ref() {
        if let Some(n) = l.strip_prefix("element vertex ") {
            nv = n.parse().expect("n");
        }
        if let Some(n) = l.strip_prefix("element face ") {
            nf = n.parse().expect("n");
        }
        if l == "end_header" {
            break;
        }
    }
    let verts = (0..nv)
        .map(|_| {
            let v: Vec<f64> = lines
                .next()
                .expect("vertex")
                .split_whitespace()
                .map(|x| x.parse().expect("float"))
                .collect();
            DVec3::new(v[0], v[1], v[2])
        })
        .collect();
    let faces = (0..nf)
        .map(|_| {
            let v: Vec<usize> = lines
                .next()
                .expect("face")
                .split_whitespace()
                .map(|x| x.parse().expect("int"))
                .collect();
            assert_eq!(v[0], 3);
            [v[1], v[2], v[3]]
        })
        .collect();
    (verts, faces)
}

/// Möller–Trumbore: the ray parameter where `dir` from the origin meets the triangle.
fn ray_triangle(dir: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<f64> {
    let (e1, e2) = (b - a, c - a);
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return None;
    }
    let s = -a;
    let u = s.dot(p) / det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) / det;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) / det;
    (t > 0.0).then_some(t)
}

fn grey(path: &Path) -> image::DynamicImage {
    image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Issue 13: depth and masks are consistent with the pose, the model and the label pass;
/// the model is watertight with its declared symmetry; COCO's RLE is pycocotools'.
#[test]
fn dataset_depth_masks_and_model_agree_with_the_pose() {
    let mut s = scene("compound.json");
    // A lens with the k1, so that the rays must follow the written cam_dist.
    s.camera.distortion = Distortion {
        k1: -0.25,
        k2: 0.05,
        p1: 0.001,
        p2: -0.0015,
        k3: 0.0,
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("ds");
    let opts = sim::dataset::DatasetOptions {
        frames: 3,
        seed: 11,
        out: out.clone(),
        randomize_lighting: true,
        randomize_noise: true,
        occluded_fraction: 0.7,
        progress: Default::default(),
        workers: Default::default(),
        split: "train_pbr".into(),
        // Distractors, textures and materials: their pixels must follow the labels too.
        domain: sim::dataset::DomainRandomization {
            materials: true,
            backdrop: true,
            distractors: 8,
        },
    };
    sim::dataset::generate(&s, &opts).expect("dataset");
    let sd = out.join("train_pbr/000000");
    // Seeded: the same options elsewhere give the same files, byte for byte, made in
    // worker processes (`docksim dataset-worker`) as in this process's threads.
    let again = dir.path().join("again");
    let summary = sim::dataset::generate(
        &s,
        &sim::dataset::DatasetOptions {
            out: again.clone(),
            workers: sim::batch::Workers::Processes(env!("CARGO_BIN_EXE_docksim").into()),
            ..opts.clone()
        },
    )
    .expect("dataset again, in worker processes");
    if std::thread::available_parallelism().map_or(1, std::num::NonZero::get) > 1 {
        assert_eq!(summary.processes, 2, "three frames, two cores or more");
    }
    let mut files = Vec::new();
    let mut dirs = vec![out.clone()];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).expect("read_dir") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                dirs.push(p);
            } else {
                files.push(p.strip_prefix(&out).expect("inside").to_owned());
            }
        }
    }
    assert!(files.len() > 20, "{files:?}");
    for rel in &files {
        let (a, b) = (
            std::fs::read(out.join(rel)).expect("file"),
            std::fs::read(again.join(rel)).expect("the same file made by workers"),
        );
        let name = rel.to_string_lossy();
        if name == ".docksim.lock" {
            continue;
        }
        if name == "labels.jsonl" {
            // Appended as frames finish: the same lines, in any order.
            let sorted = |t: &[u8]| {
                let mut l: Vec<Vec<u8>> = t.split(|&c| c == b'\n').map(<[u8]>::to_vec).collect();
                l.sort();
                l
            };
            assert_eq!(sorted(&a), sorted(&b), "{name} differs");
        } else {
            assert!(a == b, "{name} differs");
        }
    }
    let cams = read_json(&sd.join("scene_camera.json"));
    let gts = read_json(&sd.join("scene_gt.json"));
    let infos = read_json(&sd.join("scene_gt_info.json"));
    let coco = read_json(&out.join("coco_keypoints.json"));
    let camera = read_json(&out.join("camera.json"));
    let dinfo = read_json(&out.join("dataset_info.json"));
    assert_eq!(dinfo["seed"], 11);
    assert_eq!(dinfo["scene"], s.name.as_str());
    assert_eq!(dinfo["docksim_version"], env!("CARGO_PKG_VERSION"));
    let (verts, faces) = read_ply(&out.join("models/obj_000001.ply"));

    // The model: every edge shared by exactly two faces, once in each direction
    // (closed, consistently oriented); its volume that of four cylinders.
    let mut edges = std::collections::HashMap::new();
    for f in &faces {
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            *edges.entry((a, b)).or_insert(0) += 1;
        }
    }
    for (&(a, b), &n) in &edges {
        assert_eq!(n, 1, "edge {a}-{b} used {n} times in one direction");
        assert_eq!(edges.get(&(b, a)), Some(&1), "edge {a}-{b} is open");
    }
    let volume: f64 = faces
        .iter()
        .map(|f| verts[f[0]].dot(verts[f[1]].cross(verts[f[2]])) / 6.0)
        .sum();
    let (r, w) = (s.gear.tire_radius_mm, s.gear.tire_width_mm);
    let cylinders = 4.0 * std::f64::consts::PI * r * r * w;
    assert!(
        (volume / cylinders - 1.0).abs() < 2e-3,
        "volume {volume} vs {cylinders}"
    );
    // The declared symmetry maps the vertex set onto itself.
    let info = read_json(&out.join("models/models_info.json"));
    let syms = info["1"]["symmetries_discrete"].as_array().expect("syms");
    assert_eq!(syms.len(), 1);
    let m = nums(&syms[0]);
    assert_eq!(m.len(), 16);
    let key = |p: DVec3| {
        (
            (p.x * 100.0).round() as i64,
            (p.y * 100.0).round() as i64,
            (p.z * 100.0).round() as i64,
        )
    };
    let set: std::collections::HashSet<_> = verts.iter().map(|&p| key(p)).collect();
    for p in &verts {
        let q = DVec3::new(
            m[0] * p.x + m[1] * p.y + m[2] * p.z + m[3],
            m[4] * p.x + m[5] * p.y + m[6] * p.z + m[7],
            m[8] * p.x + m[9] * p.y + m[10] * p.z + m[11],
        );
        assert!(
            set.contains(&key(q)),
            "symmetry maps {p} to {q}, off the model"
        );
    }
    assert_eq!(&m[12..], &[0.0, 0.0, 0.0, 1.0]);

    let (wpx, hpx) = (s.camera.width_px as usize, s.camera.height_px as usize);
    let anns = coco["annotations"].as_array().expect("anns");
    let mut occluded_px = 0;
    let mut distractors = 0;
    for k in 0..3u32 {
        let key = k.to_string();
        let cam = &cams[&key];
        let kk = nums(&cam["cam_K"]);
        assert_eq!(kk[0], f(&camera["fx"]));
        assert_eq!(kk[2], f(&camera["cx"]));
        let dist = nums(&cam["cam_dist"]);
        let lens = Distortion {
            k1: dist[0],
            k2: dist[1],
            p1: dist[2],
            p2: dist[3],
            k3: dist[4],
        };
        assert_eq!(lens, s.camera.distortion);
        // What was drawn is in the metadata: every distractor, the materials.
        let render = &cam["docksim_render"];
        let drawn = render["distractors"].as_array().expect("distractors");
        assert!(drawn.len() <= 8);
        distractors += drawn.len();
        assert!(render["materials"]["tire"].is_array() && render["backdrop"].is_object());
        let scale = f(&cam["depth_scale"]);
        let gt = &gts[&key][0];
        let (rm, tv) = (nums(&gt["cam_R_m2c"]), nums(&gt["cam_t_m2c"]));
        let to_cam = |p: DVec3| {
            DVec3::new(
                rm[0] * p.x + rm[1] * p.y + rm[2] * p.z + tv[0],
                rm[3] * p.x + rm[4] * p.y + rm[5] * p.z + tv[1],
                rm[6] * p.x + rm[7] * p.y + rm[8] * p.z + tv[2],
            )
        };
        let tris: Vec<[DVec3; 3]> = faces
            .iter()
            .map(|f| {
                [
                    to_cam(verts[f[0]]),
                    to_cam(verts[f[1]]),
                    to_cam(verts[f[2]]),
                ]
            })
            .collect();
        let depth = grey(&sd.join(format!("depth/{k:06}.png"))).into_luma16();
        let mask = grey(&sd.join(format!("mask/{k:06}_000000.png"))).into_luma8();
        let visib = grey(&sd.join(format!("mask_visib/{k:06}_000000.png"))).into_luma8();
        // mask_visib and mask are the label passes, rendered again here, whole.
        let passes = sim::dataset::frame_label_passes(&s, &opts, k, false).expect("label passes");
        for (m, pass) in [(&visib, &passes.visible), (&mask, &passes.unoccluded)] {
            for (a, b) in m.pixels().zip(pass.pixels()) {
                assert_eq!(a[0] == 255, tire_id_of(b).is_some(), "frame {k}");
                assert!(a[0] == 0 || a[0] == 255);
            }
        }
        let info = &infos[&key][0];
        let count = |img: &image::GrayImage| img.pixels().filter(|p| p[0] > 0).count() as u64;
        assert_eq!(count(&visib), info["px_count_visib"].as_u64().expect("n"));
        assert_eq!(count(&mask), info["px_count_valid"].as_u64().expect("n"));
        // Depth: set exactly on the silhouette; where the tire is seen, the model's depth
        // along the pixel's ray (BOP/OpenCV: integer pixel coordinates at centres); where
        // it is hidden, something nearer.
        let (mut checked, mut missed, mut worst) = (0, 0, 0.0f64);
        for y in 0..hpx {
            for x in 0..wpx {
                let d = depth.get_pixel(x as u32, y as u32)[0];
                let m = mask.get_pixel(x as u32, y as u32)[0] > 0;
                assert_eq!(d > 0, m, "frame {k} pixel ({x}, {y}): depth {d}, mask {m}");
                if !m || (x + 3 * y) % 5 != 0 {
                    continue;
                }
                let pd = glam::DVec2::new((x as f64 - kk[2]) / kk[0], (y as f64 - kk[5]) / kk[4]);
                let pu = lens.undistort(pd).expect("undistort");
                let ray = DVec3::new(pu.x, pu.y, 1.0);
                let model_z = tris
                    .iter()
                    .filter_map(|t| ray_triangle(ray, t[0], t[1], t[2]))
                    .fold(f64::INFINITY, f64::min);
                let z = f64::from(d) * scale;
                if !model_z.is_finite() {
                    missed += 1;
                    continue;
                }
                if visib.get_pixel(x as u32, y as u32)[0] > 0 {
                    checked += 1;
                    worst = worst.max((z - model_z).abs());
                } else {
                    // Hidden (or on the occluder's edge, which mixes the label colour):
                    // never behind the model, mostly a nearer body.
                    assert!(
                        z <= model_z + 1.0,
                        "frame {k} ({x}, {y}): depth {z} behind the model's {model_z}"
                    );
                    if z < model_z - 1.0 {
                        occluded_px += 1;
                    }
                }
            }
        }
        assert!(checked > 5000, "{checked}");
        // Silhouette-edge pixels that MSAA counted covered while their centre's ray
        // passes just outside (the depth then comes from the ideal pixel's centre).
        assert!(
            missed * 100 <= checked,
            "{missed} of {checked} rays miss the model"
        );
        assert!(worst <= 1.0, "frame {k}: depth off the model by {worst} mm");
        eprintln!("frame {k}: {checked} depth pixels within {worst:.3} mm of the PLY");
        // COCO: the RLE (column-major runs from a zero run) decodes to mask_visib.
        let ann = anns
            .iter()
            .find(|a| a["image_id"] == k)
            .expect("annotation");
        let seg = &ann["segmentation"];
        assert_eq!(seg["size"], serde_json::json!([hpx, wpx]));
        let mut flat = vec![false; wpx * hpx];
        let mut at = 0usize;
        for (i, run) in seg["counts"].as_array().expect("counts").iter().enumerate() {
            let run = run.as_u64().expect("run") as usize;
            for p in &mut flat[at..at + run] {
                *p = i % 2 == 1;
            }
            at += run;
        }
        assert_eq!(at, wpx * hpx);
        for x in 0..wpx {
            for y in 0..hpx {
                assert_eq!(
                    flat[x * hpx + y],
                    visib.get_pixel(x as u32, y as u32)[0] > 0
                );
            }
        }
        assert_eq!(ann["area"].as_u64(), info["px_count_visib"].as_u64());
    }
    assert!(occluded_px > 100, "no hidden pixel checked ({occluded_px})");
    assert!(distractors > 0, "no distractor drawn in 3 frames");
    let cat = &coco["categories"][0];
    assert_eq!(cat["kpt_oks_sigmas"].as_array().expect("sigmas").len(), 7);
}

/// Issue 13: a gear crossing the image edge is counted as BOP's `calc_gt_info` counts it,
/// on an enlarged canvas: the same silhouette as in a camera that sees it whole, an
/// unclipped `bbox_obj`, and a visible fraction below 1.
#[test]
fn truncated_gear_follows_bop_gt_info() {
    let mut whole = scene("compound.json");
    whole.camera.distortion = Distortion::default();
    // The principal point moved right: the gear at rest 450 px further right, crossing
    // the image's right edge.
    const SHIFT: f64 = 450.0;
    let mut cut = whole.clone();
    cut.camera.cx_px += SHIFT;
    // The scene check refuses a camera that cuts the gear at rest, so the frame's labels
    // are made here as `docksim dataset` makes them, without it.
    let gen_info = |s: &Scene, _name: &str| {
        let pose = s.target.as_ref().expect("target").rest_pose();
        let mut src = FrameSource::new(s, ViewKind::Camera).expect("renderer");
        let view = View::camera(&s.camera);
        let tb = s.testbed_posed(Some(&pose), None).expect("testbed");
        let vis = sim::dataset::tire_ids(&src.label_pass(&tb, &view, true).expect("pass"));
        let all = sim::dataset::tire_ids(&src.label_pass(&tb, &view, false).expect("pass"));
        let solids = src.solids(&tb, &view).expect("solids");
        let l = sim::dataset::label_frame(
            &s.camera,
            &s.gear,
            &tb.gear_pose(),
            &vis,
            &all,
            None,
            &solids,
            false,
        );
        sim::dataset::frame_labels_json(&s.camera, "test", 0, &l, &vis)["scene_gt_info"][0].clone()
    };
    let (a, b) = (gen_info(&whole, "whole"), gen_info(&cut, "cut"));
    let n = |v: &serde_json::Value, k: &str| v[k].as_f64().expect(k);
    let (box_a, box_b) = (nums(&a["bbox_obj"]), nums(&b["bbox_obj"]));
    eprintln!("whole {a}\ncut {b}");
    // Whole: nothing outside, only the gear's struts in front.
    let frac_a = n(&a, "visib_fract");
    assert!(n(&a, "px_count_outside") == 0.0 && frac_a > 1.0 - STRUTS_HIDE_AT_MOST);
    assert!(
        box_a[0] + box_a[2] < 1279.0,
        "the whole gear is in view: {box_a:?}"
    );
    assert!(
        box_b[0] + box_b[2] > 1280.0,
        "bbox_obj is not clipped: {box_b:?}"
    );
    assert!(
        (box_b[0] - box_a[0] - SHIFT).abs() <= 2.0,
        "{box_a:?} {box_b:?}"
    );
    assert!((box_b[2] - box_a[2]).abs() <= 2.0 && (box_b[3] - box_a[3]).abs() <= 2.0);
    let (all_a, all_b) = (n(&a, "px_count_all"), n(&b, "px_count_all"));
    assert!((all_b / all_a - 1.0).abs() < 0.01, "{all_a} vs {all_b}");
    let frac = n(&b, "visib_fract");
    assert!(
        frac < frac_a - 0.01 && frac > 0.1,
        "visib_fract {frac} ({frac_a} whole)"
    );
    assert!((frac - n(&b, "px_count_visib") / all_b).abs() < 1e-12);
    let vis_b = nums(&b["bbox_visib"]);
    assert!(
        vis_b[0] + vis_b[2] <= 1279.0,
        "bbox_visib stays in the image: {vis_b:?}"
    );
}
