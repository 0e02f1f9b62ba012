use super::*;
use crate::synthetic::SyntheticFrame;

fn rest() -> GearPose {
    GearPose {
        position_mm: DVec3::new(400.0, 0.0, -111.2),
        ..GearPose::default()
    }
}

#[test]
fn converges_from_an_offset_start_and_reports_its_spread() {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let truth = GearPose {
        position_mm: DVec3::new(410.0, -12.0, -100.0),
        roll_deg: 6.0,
        pitch_deg: -4.0,
        yaw_deg: 8.0,
    };
    let img = SyntheticFrame::default().draw(&cam, &gear, &truth).unwrap();
    let frame = Frame::from_rgba(&img);
    let start = GearPose {
        position_mm: truth.position_mm + DVec3::new(3.0, -2.0, 2.0),
        roll_deg: truth.roll_deg + 1.5,
        pitch_deg: truth.pitch_deg - 1.0,
        yaw_deg: truth.yaw_deg + 2.0,
    };
    let mut s = FitScratch::default();
    let f = fit(
        &frame,
        &cam,
        &gear,
        &start,
        &[],
        &FitOptions::default(),
        &mut s,
    )
    .unwrap();
    let (dp, da) = f.pose.error_to(&truth);
    assert!(dp < 0.3 && da < 0.1, "off by {dp} mm {da}°: {f:?}");
    assert!(f.rejection().is_none(), "{f:?}");
    assert!(f.rms_px < 0.3, "{f:?}");
    // The spread is small but not zero, and the pose error lies within a few of it.
    assert!(
        f.std.position_mm.iter().all(|&s| s > 0.0 && s < 0.5),
        "{f:?}"
    );
}

#[test]
fn a_wrong_pose_is_refused() {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let img = SyntheticFrame::default()
        .draw(&cam, &gear, &rest())
        .unwrap();
    let frame = Frame::from_rgba(&img);
    // Far outside the search range: the outline finds nothing to fit.
    let start = GearPose {
        position_mm: rest().position_mm + DVec3::new(0.0, 60.0, 0.0),
        ..rest()
    };
    let mut s = FitScratch::default();
    let f = fit(
        &frame,
        &cam,
        &gear,
        &start,
        &[],
        &FitOptions::default(),
        &mut s,
    )
    .unwrap();
    assert!(f.rejection().is_some(), "{f:?}");
}

#[test]
fn occluded_samples_are_left_out_and_an_unfixed_pose_is_refused() {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let img = SyntheticFrame::default()
        .draw(&cam, &gear, &rest())
        .unwrap();
    let frame = Frame::from_rgba(&img);
    let mut s = FitScratch::default();
    let opts = FitOptions::default();
    let all = fit(&frame, &cam, &gear, &rest(), &[], &opts, &mut s).unwrap();
    assert!(all.rejection().is_none(), "{all:?}");
    let rect = |x0: f64, y0: f64, x1: f64, y1: f64| Occluder {
        polygon_px: vec![
            DVec2::new(x0, y0),
            DVec2::new(x1, y0),
            DVec2::new(x1, y1),
            DVec2::new(x0, y1),
        ],
    };
    // Half of rear tire B covered: fitted from the rest, as well as before.
    let b = crate::pose::refine::silhouette_centroids(&cam, &gear, &rest()).unwrap()[2];
    let half_b = rect(b.x, b.y - 200.0, 1280.0, b.y + 200.0);
    let part = fit(&frame, &cam, &gear, &rest(), &[half_b], &opts, &mut s).unwrap();
    assert!(
        part.samples < all.samples,
        "{} vs {}",
        part.samples,
        all.samples
    );
    assert!(part.tire_samples[2] < all.tire_samples[2], "{part:?}");
    assert!(part.rejection().is_none(), "{part:?}");
    assert!(part.pose.error_to(&rest()).0 < 0.3, "{part:?}");
    // Both rear tires covered: the front pair alone does not fix the pose.
    let rear = rect(0.0, b.y - 150.0, 1280.0, 1024.0);
    let front = fit(&frame, &cam, &gear, &rest(), &[rear], &opts, &mut s).unwrap();
    assert_eq!(
        front.tire_samples[2] + front.tire_samples[3],
        0,
        "{front:?}"
    );
    let why = front.rejection().expect("refused");
    assert!(why.contains("does not fix the pose"), "{why}");
}

/// [`find_edge`] as first written, every profile pixel checked (the reference).
fn find_edge_checked(
    frame: &Frame<'_>,
    px: DVec2,
    normal: DVec2,
    search: f64,
    min_contrast: f64,
    strayed: &mut bool,
) -> Option<f64> {
    let m = search.ceil().max(2.0) as i64;
    let mut profile = Vec::new();
    for k in -m..=m {
        profile.push(grey_nearest(frame, px + normal * k as f64, strayed)?);
    }
    // The rest as `find_edge`: given the same profile, the same edge.
    let mut edge_strayed = false;
    let found = find_edge_from_profile(
        frame,
        px,
        normal,
        m,
        min_contrast,
        &profile,
        &mut edge_strayed,
    );
    *strayed |= edge_strayed;
    found
}

proptest::proptest! {
    /// Profiles read without the per-pixel checks where both ends are held give the
    /// checked reading's edges and the same `strayed` verdicts: on a whole frame and on
    /// partial frames of one or two rectangles, for profiles inside, across the borders
    /// of rectangles and of the frame, in any direction.
    #[test]
    fn unchecked_profiles_find_the_checked_edges(
        x in -10.0f64..90.0, y in -10.0f64..70.0, angle in 0.0f64..std::f64::consts::TAU,
        search in 0.5f64..14.0, rects in 0usize..3, seed in proptest::prelude::any::<u64>()
    ) {
        let (w, h) = (80u32, 60u32);
        // A dark disc on a bright ground, with noise: edges in every direction.
        let mut s = seed;
        let img: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                let (px, py) = (f64::from(i % w) - 40.0, f64::from(i / w) - 30.0);
                let v = if px * px + py * py < 400.0 { 40 } else { 200 };
                let g = (v + (s >> 60) as i32) as u8;
                [g, g, g, 255]
            })
            .collect();
        let full = Frame::new(w, h, crate::vision::PixelFormat::Rgba8, &img).unwrap();
        let all = [
            PixelRect { x0: 10, y0: 5, x1: 50, y1: 40 },
            PixelRect { x0: 45, y0: 20, x1: 80, y1: 60 },
        ];
        let frame = if rects == 0 { full } else { full.with_coverage(&all[..rects]) };
        let (px, normal) = (DVec2::new(x, y), DVec2::new(angle.cos(), angle.sin()));
        let (mut s1, mut s2) = (false, false);
        let got = find_edge(&frame, px, normal, search, 20.0, &mut Vec::new(), &mut s1);
        let want = find_edge_checked(&frame, px, normal, search, 20.0, &mut s2);
        proptest::prop_assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits));
        proptest::prop_assert_eq!(s1, s2);
    }
}

/// [`Occluder::covers`] as first written, every edge tested (the reference).
fn covers_every_edge(oc: &Occluder, p: DVec2, margin: f64) -> bool {
    let v = &oc.polygon_px;
    if v.len() < 3 {
        return false;
    }
    let mut inside = false;
    let mut near = false;
    for i in 0..v.len() {
        let (a, b) = (v[i], v[(i + 1) % v.len()]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
        let ab = b - a;
        let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
        near |= (a + ab * t).distance(p) < margin;
    }
    inside || near
}

proptest::proptest! {
    /// The box test decides as the edge tests do: random polygons (convex or not, any
    /// orientation), points inside, outside, on and just beyond the box and the margin,
    /// margins of 0 (the cold start's) and the fit's.
    #[test]
    fn covers_with_the_box_test_is_covers_by_every_edge(
        n in 3usize..9, seed in proptest::prelude::any::<u64>(),
        px in -50.0f64..250.0, py in -50.0f64..250.0, margin_kind in 0usize..3,
        snap in 0usize..5,
    ) {
        let mut s = seed;
        let mut next = move || {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let oc = Occluder {
            polygon_px: (0..n).map(|_| DVec2::new(200.0 * next(), 200.0 * next())).collect(),
        };
        let margin = [0.0, NEIGHBOUR_MARGIN_PX, 0.5][margin_kind];
        // Points on the box's edges and just beyond the margin, where the test cuts.
        let (lo, hi) = oc.polygon_px.iter().fold(
            (DVec2::INFINITY, DVec2::NEG_INFINITY),
            |(l, h), &q| (l.min(q), h.max(q)),
        );
        let p = match snap {
            0 => DVec2::new(px, py),
            1 => DVec2::new(lo.x - margin, py),
            2 => DVec2::new(hi.x + margin + 1e-7, py),
            3 => DVec2::new(px, lo.y - margin - 2e-6),
            _ => DVec2::new(px, hi.y),
        };
        proptest::prop_assert_eq!(oc.covers(p, margin), covers_every_edge(&oc, p, margin));
    }
}

#[test]
fn covers_is_unchanged_for_points_and_polygons_that_are_not_finite() {
    let square = Occluder {
        polygon_px: vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(10.0, 0.0),
            DVec2::new(10.0, 10.0),
            DVec2::new(0.0, 10.0),
        ],
    };
    let mut nan_vertex = square.clone();
    nan_vertex.polygon_px[2] = DVec2::new(f64::NAN, 10.0);
    for oc in [&square, &nan_vertex] {
        for p in [
            DVec2::new(f64::INFINITY, 5.0),
            DVec2::new(f64::NEG_INFINITY, 5.0),
            DVec2::new(f64::NAN, 5.0),
            DVec2::new(5.0, 5.0),
            DVec2::new(-30.0, 5.0),
            DVec2::new(25.0, 5.0),
        ] {
            for margin in [0.0, 3.0, f64::INFINITY] {
                assert_eq!(
                    oc.covers(p, margin),
                    covers_every_edge(oc, p, margin),
                    "{p} {margin}"
                );
            }
        }
    }
}
