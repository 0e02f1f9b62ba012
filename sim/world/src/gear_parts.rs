//! The landing gear as gear is built around its four tires: an aircraft belly panel under
//! the target's top plate, an oleo strut (outer cylinder and chrome piston) from the belly
//! down to each gear's axle, the front gear's axle through its two tires and each rear
//! tire's stub axle to its strut (paper II-A: the target platform carries a landing gear;
//! Fig. 5's front gear has two tires on one strut, each rear gear one).
//!
//! The parts are solids of the gear (they collide with the chaser like the tires) and are
//! drawn in every frame; the vision's model stays the four tires (struts are not tires, and
//! the label passes draw them as occluders).
//!
//! Proportions (not measured on the paper's testbed, which does not give them): light
//! aircraft fixed gear, e.g. a 5.00-5 nose tire (about 356 mm across) on an oleo strut of
//! about 64 mm (2.5 in) outer diameter, i.e. strut radius ≈ 0.18 tire radius; the chrome
//! piston about two thirds of the strut, the axle about half. Here: strut radius 0.2 r,
//! piston 0.65 of it, axle 0.5 of it; the outer cylinder over the upper 55 % of the strut's
//! length. The belly panel is a 4 mm plate reaching 150 mm beyond the tires on every side
//! (a stand-in for the fuselage's underside, larger than the camera's view of it).
//!
//! Frame: the target's top body frame, mm (axes those of O2 at rest: x2 forward, y2 along
//! the axles, z2 down toward the tires); the top plate's gear-side face is at
//! `plate_face_mm`, the tires' centres at `drop_mm` (the scene's `gear_drop_mm`).

use controller::gear::GearGeometry;
use glam::DVec3;

/// Strut radius as a fraction of the tire radius (see the module's sources).
pub const STRUT_RADIUS_PER_TIRE_RADIUS: f64 = 0.2;
/// Piston radius as a fraction of the strut's.
pub const PISTON_PER_STRUT: f64 = 0.65;
/// Axle radius as a fraction of the strut's.
pub const AXLE_PER_STRUT: f64 = 0.5;
/// Fraction of the strut's length the outer cylinder covers (from the belly down).
pub const OUTER_FRACTION: f64 = 0.55;
/// Gap between a rear tire's inner face and its strut, mm.
pub const STRUT_GAP_MM: f64 = 3.0;
/// Belly panel thickness, mm.
pub const BELLY_THICKNESS_MM: f64 = 4.0;
/// How far the belly panel reaches beyond the tires on every side, mm.
pub const BELLY_MARGIN_MM: f64 = 150.0;

/// What a part is (its material in the renderer).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GearPart {
    /// The aircraft's belly panel.
    Belly,
    /// An oleo strut's outer cylinder (painted).
    Strut,
    /// An oleo strut's piston (chrome).
    Piston,
    /// An axle.
    Axle,
}

/// A part's solid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PartShape {
    /// A cylinder of `radius_mm` whose axis is the top frame's y (`along_y`) or z axis,
    /// `half_length_mm` each side of the centre.
    Cylinder {
        /// Radius, mm.
        radius_mm: f64,
        /// Half its length, mm.
        half_length_mm: f64,
        /// Axis along y (axles) or z (struts).
        along_y: bool,
    },
    /// A box with these half extents along x, y, z, mm.
    Cuboid {
        /// Half extents, mm.
        half_mm: DVec3,
    },
}

/// One part of the gear's structure.
#[derive(Debug, Clone, PartialEq)]
pub struct StructurePart {
    /// Name for logs (`target.gear.<name>`).
    pub name: String,
    /// Its material.
    pub part: GearPart,
    /// Its solid.
    pub shape: PartShape,
    /// Its centre, top frame, mm.
    pub centre_mm: DVec3,
}

fn cylinder_z(
    name: String,
    part: GearPart,
    radius_mm: f64,
    xy: DVec3,
    z0: f64,
    z1: f64,
) -> Option<StructurePart> {
    (z1 > z0 && radius_mm > 0.0).then(|| StructurePart {
        name,
        part,
        shape: PartShape::Cylinder {
            radius_mm,
            half_length_mm: (z1 - z0) / 2.0,
            along_y: false,
        },
        centre_mm: DVec3::new(xy.x, xy.y, (z0 + z1) / 2.0),
    })
}

/// An oleo strut from the belly (`top_z`) down to an axle at `axle`: outer cylinder and
/// piston.
fn strut(name: &str, r: f64, axle: DVec3, top_z: f64) -> Vec<StructurePart> {
    let len = axle.z - top_z;
    let split = top_z + OUTER_FRACTION * len;
    [
        cylinder_z(
            format!("{name}_strut"),
            GearPart::Strut,
            r,
            axle,
            top_z,
            split,
        ),
        cylinder_z(
            format!("{name}_piston"),
            GearPart::Piston,
            r * PISTON_PER_STRUT,
            axle,
            split,
            axle.z,
        ),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// The gear's belly, struts and axles (see the module docs) for `gear` hung `drop_mm`
/// below the top plate's joint plane, whose gear-side face is at `plate_face_mm`. Empty
/// when the tires reach the plate (no room for a strut).
pub fn gear_structure(gear: &GearGeometry, drop_mm: f64, plate_face_mm: f64) -> Vec<StructurePart> {
    let r_tire = gear.tire_radius_mm;
    let half_w = gear.tire_width_mm / 2.0;
    let top_z = plate_face_mm + BELLY_THICKNESS_MM;
    let centres = gear.tire_centres().map(|c| c + DVec3::Z * drop_mm);
    let mut parts = Vec::new();
    if drop_mm - r_tire <= top_z || !drop_mm.is_finite() {
        return parts;
    }
    // The belly: over the tires' footprint and the margin.
    let (lo, hi) = centres.iter().fold(
        (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)),
        |(lo, hi), c| (lo.min(*c), hi.max(*c)),
    );
    let reach = r_tire.max(half_w) + BELLY_MARGIN_MM;
    let mid = (lo + hi) / 2.0;
    parts.push(StructurePart {
        name: "belly".into(),
        part: GearPart::Belly,
        shape: PartShape::Cuboid {
            half_mm: DVec3::new(
                (hi.x - lo.x) / 2.0 + reach,
                (hi.y - lo.y) / 2.0 + reach,
                BELLY_THICKNESS_MM / 2.0,
            ),
        },
        centre_mm: DVec3::new(mid.x, mid.y, plate_face_mm + BELLY_THICKNESS_MM / 2.0),
    });
    let r_strut = STRUT_RADIUS_PER_TIRE_RADIUS * r_tire;
    // Front gear: one strut between its two tires (at A), on the axle through both.
    let a = (centres[0] + centres[1]) / 2.0;
    let gap = gear.front_tire_spacing_mm - gear.tire_width_mm;
    let r_front = r_strut.min(0.45 * gap);
    if r_front >= 0.5 {
        parts.extend(strut("front", r_front, a, top_z));
    }
    let axle_half = gear.front_tire_spacing_mm / 2.0 + half_w - 1.0;
    parts.push(StructurePart {
        name: "front_axle".into(),
        part: GearPart::Axle,
        shape: PartShape::Cylinder {
            radius_mm: (AXLE_PER_STRUT * r_strut).min(0.5 * r_tire),
            half_length_mm: axle_half,
            along_y: true,
        },
        centre_mm: a,
    });
    // Rear gears: each tire on a stub axle from a strut beside its inner face.
    for (name, c) in [("rear_b", centres[2]), ("rear_c", centres[3])] {
        let inboard = if c.y > mid.y { -1.0 } else { 1.0 };
        let offset = half_w + STRUT_GAP_MM + r_strut;
        let foot = c + DVec3::Y * (inboard * offset);
        parts.extend(strut(name, r_strut, foot, top_z));
        parts.push(StructurePart {
            name: format!("{name}_axle"),
            part: GearPart::Axle,
            shape: PartShape::Cylinder {
                radius_mm: AXLE_PER_STRUT * r_strut,
                half_length_mm: offset / 2.0,
                along_y: true,
            },
            centre_mm: (c + foot) / 2.0,
        });
    }
    parts
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether point `p` (top frame) is inside tire k's solid.
    fn in_tire(gear: &GearGeometry, drop: f64, p: DVec3) -> bool {
        gear.tire_centres().iter().any(|c| {
            let d = p - (*c + DVec3::Z * drop);
            d.y.abs() < gear.tire_width_mm / 2.0
                && d.x * d.x + d.z * d.z < gear.tire_radius_mm * gear.tire_radius_mm
        })
    }

    /// Sample points on a part's surface and inside it.
    fn samples(p: &StructurePart) -> Vec<DVec3> {
        let mut out = Vec::new();
        match p.shape {
            PartShape::Cylinder {
                radius_mm,
                half_length_mm,
                along_y,
            } => {
                for i in 0..=10 {
                    let t = -half_length_mm + 2.0 * half_length_mm * f64::from(i) / 10.0;
                    for k in 0..16 {
                        let a = f64::from(k) * std::f64::consts::TAU / 16.0;
                        let (u, v) = (radius_mm * a.cos(), radius_mm * a.sin());
                        out.push(
                            p.centre_mm
                                + if along_y {
                                    DVec3::new(u, t, v)
                                } else {
                                    DVec3::new(u, v, t)
                                },
                        );
                    }
                }
            }
            PartShape::Cuboid { half_mm } => {
                for i in 0..=8 {
                    for j in 0..=8 {
                        for k in 0..=2 {
                            let f = |n: i32, m: f64| -1.0 + 2.0 * f64::from(n) / m;
                            out.push(
                                p.centre_mm + half_mm * DVec3::new(f(i, 8.0), f(j, 8.0), f(k, 2.0)),
                            );
                        }
                    }
                }
            }
        }
        out
    }

    #[test]
    fn struts_reach_from_the_belly_to_the_axles_outside_the_tires() {
        let gear = GearGeometry::default();
        let (drop, face) = (150.0, 10.0);
        let parts = gear_structure(&gear, drop, face);
        let struts: Vec<_> = parts
            .iter()
            .filter(|p| matches!(p.part, GearPart::Strut | GearPart::Piston))
            .collect();
        assert_eq!(struts.len(), 6, "three struts of two pieces each");
        for p in &struts {
            let PartShape::Cylinder { half_length_mm, .. } = p.shape else {
                panic!("{} is not a cylinder", p.name);
            };
            // Each piece lies between the belly's underside and the axle height.
            let (z0, z1) = (
                p.centre_mm.z - half_length_mm,
                p.centre_mm.z + half_length_mm,
            );
            assert!(
                z0 >= face + BELLY_THICKNESS_MM - 1e-9 && z1 <= drop + 1e-9,
                "{}",
                p.name
            );
            // No strut passes through a tire (the tires' images stay the vision's model).
            let inside = samples(p).into_iter().filter(|s| in_tire(&gear, drop, *s));
            assert_eq!(inside.count(), 0, "{} cuts a tire", p.name);
        }
        // Every piston ends at its axle's height.
        for p in struts.iter().filter(|p| p.part == GearPart::Piston) {
            let PartShape::Cylinder { half_length_mm, .. } = p.shape else {
                unreachable!()
            };
            assert!((p.centre_mm.z + half_length_mm - drop).abs() < 1e-9);
        }
    }

    #[test]
    fn axles_join_each_tire_to_its_strut() {
        let gear = GearGeometry::default();
        let parts = gear_structure(&gear, 150.0, 10.0);
        let axles: Vec<_> = parts.iter().filter(|p| p.part == GearPart::Axle).collect();
        assert_eq!(axles.len(), 3);
        for a in &axles {
            let PartShape::Cylinder {
                radius_mm,
                half_length_mm,
                along_y,
            } = a.shape
            else {
                panic!("{} is not a cylinder", a.name)
            };
            assert!(along_y && radius_mm < gear.tire_radius_mm);
            // Both ends are within a tire or on a strut's axis.
            for end in [-1.0, 1.0] {
                let p = a.centre_mm + DVec3::Y * (end * half_length_mm);
                let on_strut = parts.iter().any(|s| {
                    s.part == GearPart::Piston
                        && (s.centre_mm.truncate() - p.truncate()).length() < 1e-9
                });
                let in_a_tire = in_tire(&gear, 150.0, p);
                assert!(on_strut || in_a_tire, "{} end {end} is loose", a.name);
            }
        }
    }

    #[test]
    fn the_belly_covers_the_gear_and_a_narrow_front_gap_drops_the_front_strut() {
        let gear = GearGeometry::default();
        let parts = gear_structure(&gear, 150.0, 10.0);
        let belly = parts
            .iter()
            .find(|p| p.part == GearPart::Belly)
            .expect("belly");
        let PartShape::Cuboid { half_mm } = belly.shape else {
            panic!("the belly is a plate")
        };
        for c in gear.tire_centres() {
            assert!((c.x - belly.centre_mm.x).abs() + 150.0 <= half_mm.x + 1e-9);
            assert!((c.y - belly.centre_mm.y).abs() + 150.0 <= half_mm.y + 1e-9);
        }
        let narrow = GearGeometry {
            front_tire_spacing_mm: gear.tire_width_mm + 0.5,
            ..gear
        };
        let parts = gear_structure(&narrow, 150.0, 10.0);
        assert!(parts.iter().all(|p| !p.name.starts_with("front_strut")));
        assert!(
            gear_structure(&gear, 40.0, 10.0).is_empty(),
            "tires at the plate"
        );
    }
}
