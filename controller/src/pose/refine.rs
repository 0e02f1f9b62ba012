//! Model-based keypoint refinement: what the vision measures is the centroid of each
//! tire's silhouette, not the projection of the tire's centre, and the two differ by
//! pixels under perspective (the paper's Fig. 11-12: "the large offset of the recognized
//! tire midpoint", which its linear roll correction compensates). Likewise A, measured as
//! the midpoint of the front pair's image centroids, is not the projection of their 3-D
//! midpoint once the gear yaws or rolls.
//!
//! Given a pose, the tire model (a cylinder of the gear's radius and width, axle along y2)
//! predicts both the silhouette centroids and the true projections, so the offset can be
//! subtracted from the measurement and the pose solved again; two or three passes
//! converge. The silhouette of a convex body is the convex hull of its projection, here
//! of the two rims' projected outlines.

use glam::{DVec2, DVec3};

use crate::camera::Camera;
use crate::error::Result;
use crate::gear::{GearGeometry, GearPose};

/// Points per rim in the silhouette polygon.
const RIM_POINTS: usize = 48;

/// Each tire's silhouette polygon (convex, counter-clockwise in pixel coordinates) and
/// the distance of its centre from the camera, in [`crate::gear::TireId::ALL`] order.
pub fn silhouettes(
    camera: &Camera,
    gear: &GearGeometry,
    pose: &GearPose,
) -> Result<[(Vec<DVec2>, f64); 4]> {
    let r = pose.nav_from_gear();
    let (x2, y2, z2) = (r.x_axis, r.y_axis, r.z_axis);
    let half = 0.5 * gear.tire_width_mm;
    let centres = gear.tire_centres();
    let mut out: [(Vec<DVec2>, f64); 4] = Default::default();
    for (k, centre) in centres.iter().enumerate() {
        let c = pose.to_nav(*centre);
        let mut pts = Vec::with_capacity(2 * RIM_POINTS);
        for sign in [-1.0, 1.0] {
            let rim = c + y2 * (sign * half);
            for i in 0..RIM_POINTS {
                let t = std::f64::consts::TAU * i as f64 / RIM_POINTS as f64;
                let (s, co) = t.sin_cos();
                let p: DVec3 = rim + (x2 * co + z2 * s) * gear.tire_radius_mm;
                pts.push(camera.project_nav(p)?);
            }
        }
        out[k] = (hull(&mut pts), c.length());
    }
    Ok(out)
}

/// True when no two tires' silhouettes come within `margin_px` of each other (each
/// silhouette grown by scaling it about its centroid): the vision then sees four blobs.
pub fn tires_apart(
    camera: &Camera,
    gear: &GearGeometry,
    pose: &GearPose,
    margin_px: f64,
) -> Result<bool> {
    let sil = silhouettes(camera, gear, pose)?;
    let grown: Vec<Vec<DVec2>> = sil
        .iter()
        .map(|(poly, _)| {
            let (area, c) = area_centroid(poly);
            let k = 1.0 + margin_px / area.sqrt().max(1e-9);
            poly.iter().map(|&p| c + (p - c) * k).collect()
        })
        .collect();
    for i in 0..4 {
        for j in i + 1..4 {
            if area_centroid(&clip(&grown[i], &grown[j])).0 > 0.0 {
                return Ok(false);
            }
        }
    }
    Ok(true)
}

/// Predicted area centroid of each tire's whole silhouette, pixels.
pub fn silhouette_centroids(
    camera: &Camera,
    gear: &GearGeometry,
    pose: &GearPose,
) -> Result<[DVec2; 4]> {
    let s = silhouettes(camera, gear, pose)?;
    Ok(std::array::from_fn(|k| area_centroid(&s[k].0).1))
}

/// What the vision should measure at a pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Predicted {
    /// Keypoints A, B, C as measured (blob centroids), pixels.
    pub keypoints_px: [DVec2; 3],
    /// Visible area of each tire's blob in [`crate::gear::TireId::ALL`] order (the
    /// union's, for both front tires, when the pair is one blob), pixels².
    pub areas_px: [f64; 4],
}

/// Keypoints A, B, C as the vision would measure them at `pose`: each tire's visible
/// silhouette (less what nearer tires hide of it), A as the midpoint of the front pair's
/// centroids or, when the vision saw the pair as one blob (`front_merged`), as the
/// centroid of their union. Also the blobs' areas, to check a solution against.
pub fn predict(
    camera: &Camera,
    gear: &GearGeometry,
    pose: &GearPose,
    front_merged: bool,
) -> Result<Predicted> {
    let sil = silhouettes(camera, gear, pose)?;
    let whole: [(f64, DVec2); 4] = std::array::from_fn(|k| area_centroid(&sil[k].0));
    let visible = |i: usize| -> (f64, DVec2) {
        let (mut a, mut m) = (whole[i].0, whole[i].0 * whole[i].1);
        for j in 0..4 {
            if j == i || sil[j].1 >= sil[i].1 || (front_merged && i < 2 && j < 2) {
                continue;
            }
            let (ai, ci) = area_centroid(&clip(&sil[i].0, &sil[j].0));
            a -= ai;
            m -= ai * ci;
        }
        if a > 1e-9 * whole[i].0.max(1e-12) {
            (a, m / a)
        } else {
            (0.0, whole[i].1)
        }
    };
    let (fr, fl, b, c) = (visible(0), visible(1), visible(2), visible(3));
    let (front, front_areas) = if front_merged {
        // The union of the pair: both areas less their overlap.
        let (ai, ci) = area_centroid(&clip(&sil[0].0, &sil[1].0));
        let a = fr.0 + fl.0 - ai;
        let centre = if a > 0.0 {
            (fr.0 * fr.1 + fl.0 * fl.1 - ai * ci) / a
        } else {
            0.5 * (fr.1 + fl.1)
        };
        (centre, [a, a])
    } else {
        (0.5 * (fr.1 + fl.1), [fr.0, fl.0])
    };
    Ok(Predicted {
        keypoints_px: [front, b.1, c.1],
        areas_px: [front_areas[0], front_areas[1], b.0, c.0],
    })
}

/// [`predict`]'s keypoints alone.
pub fn measured_keypoints(
    camera: &Camera,
    gear: &GearGeometry,
    pose: &GearPose,
    front_merged: bool,
) -> Result<[DVec2; 3]> {
    Ok(predict(camera, gear, pose, front_merged)?.keypoints_px)
}

/// True projections of A, B, C at `pose`, pixels.
pub fn projected_keypoints(
    camera: &Camera,
    gear: &GearGeometry,
    pose: &GearPose,
) -> Result<[DVec2; 3]> {
    let k = gear.keypoints();
    Ok([
        camera.project_nav(pose.to_nav(k[0]))?,
        camera.project_nav(pose.to_nav(k[1]))?,
        camera.project_nav(pose.to_nav(k[2]))?,
    ])
}

/// Convex hull of `pts`, counter-clockwise (positive signed area); reorders `pts`.
fn hull(pts: &mut [DVec2]) -> Vec<DVec2> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let mut hull: Vec<DVec2> = Vec::with_capacity(pts.len() + 1);
    for pass in 0..2 {
        let start = hull.len();
        let push = |p: DVec2, hull: &mut Vec<DVec2>| {
            while hull.len() >= start + 2 {
                let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
                if (b - a).perp_dot(p - a) <= 0.0 {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(p);
        };
        if pass == 0 {
            pts.iter().for_each(|&p| push(p, &mut hull));
        } else {
            pts.iter().rev().for_each(|&p| push(p, &mut hull));
        }
        hull.pop();
    }
    hull
}

/// Area and area centroid of a simple polygon (zero area: the vertices' mean).
fn area_centroid(poly: &[DVec2]) -> (f64, DVec2) {
    let (mut area2, mut c) = (0.0, DVec2::ZERO);
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        let cr = p.perp_dot(q);
        area2 += cr;
        c += (p + q) * cr;
    }
    if area2.abs() < 1e-12 {
        let n = poly.len().max(1) as f64;
        return (0.0, poly.iter().copied().sum::<DVec2>() / n);
    }
    (0.5 * area2.abs(), c / (3.0 * area2))
}

/// Intersection of two convex counter-clockwise polygons (Sutherland-Hodgman).
fn clip(subject: &[DVec2], by: &[DVec2]) -> Vec<DVec2> {
    let mut out = subject.to_vec();
    for i in 0..by.len() {
        if out.is_empty() {
            break;
        }
        let (a, b) = (by[i], by[(i + 1) % by.len()]);
        let inside = |p: DVec2| (b - a).perp_dot(p - a) >= 0.0;
        let input = std::mem::take(&mut out);
        for j in 0..input.len() {
            let (p, q) = (input[j], input[(j + 1) % input.len()]);
            let (ip, iq) = (inside(p), inside(q));
            if ip {
                out.push(p);
            }
            if ip != iq {
                let (dp, dq) = ((b - a).perp_dot(p - a), (b - a).perp_dot(q - a));
                out.push(p + (q - p) * (dp / (dp - dq)));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_area_centroid_and_clip() {
        let mut pts = [
            DVec2::new(0.0, 0.0),
            DVec2::new(2.0, 0.0),
            DVec2::new(2.0, 2.0),
            DVec2::new(0.0, 2.0),
            DVec2::new(1.5, 0.5),
            DVec2::new(0.2, 1.9),
        ];
        let h = hull(&mut pts);
        assert_eq!(h.len(), 4);
        let (a, c) = area_centroid(&h);
        assert!((a - 4.0).abs() < 1e-12 && (c - DVec2::new(1.0, 1.0)).length() < 1e-12);
        // A unit square clipped by the same square shifted by half: a 1×0.5 rectangle.
        let sq = |x: f64, y: f64| {
            vec![
                DVec2::new(x, y),
                DVec2::new(x + 1.0, y),
                DVec2::new(x + 1.0, y + 1.0),
                DVec2::new(x, y + 1.0),
            ]
        };
        let (a, c) = area_centroid(&clip(&sq(0.0, 0.0), &sq(0.5, 0.0)));
        assert!((a - 0.5).abs() < 1e-12 && (c - DVec2::new(0.75, 0.5)).length() < 1e-12);
        assert!(clip(&sq(0.0, 0.0), &sq(3.0, 0.0)).is_empty());
    }

    #[test]
    fn silhouette_offset_is_pixels_not_zero() {
        // The offset this module corrects is real: at the rest pose it is above 0.1 px.
        let (cam, gear) = (Camera::default(), GearGeometry::default());
        let pose = GearPose {
            position_mm: DVec3::new(400.0, 0.0, -111.2),
            yaw_deg: 20.0,
            ..GearPose::default()
        };
        let m = measured_keypoints(&cam, &gear, &pose, false).unwrap();
        let t = projected_keypoints(&cam, &gear, &pose).unwrap();
        let worst = m
            .iter()
            .zip(&t)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        assert!(worst > 0.1, "offset {worst}");
    }
}
