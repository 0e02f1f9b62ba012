//! Perspective-three-point (P3P): the camera-frame positions of the gear keypoints A, B, C
//! from their bearings and the calibrated triangle (paper section III-A1, eq. 1-2, after its ref. \[18\]).
//!
//! Two solvers return the same thing, every real candidate with positive depths:
//!
//! - [`grunert`]: the paper's distance solution. Eq. 1 gives the cosines of the angles between
//!   the rays (cos α = a·b, cos β = a·c, cos γ = b·c for the unit bearings a, b, c); eq. 2
//!   writes l_OB and l_OC as functions of l_OA and leaves one equation,
//!   f(l_OA) = l_OB² + l_OC² − 2 l_OB l_OC cos γ − L_A² = 0, which is solved here as a 1-D root
//!   problem on all four sign branches of the two square roots (the paper keeps only the "++"
//!   branch, its "positive solution").
//! - [`lambda_twist`]: M. Persson and K. Nordberg, "Lambda Twist: An Accurate Fast Robust
//!   Perspective Three Point (P3P) Solver", ECCV 2018: the three depth equations are turned into
//!   a pencil of two homogeneous conics, one degenerate member (a line pair) is found from a
//!   cubic, and intersecting each line with a conic gives up to four depth triplets.
//!
//! Conventions: lengths in millimetres, angles in radians. The bearings are the directions from
//! the camera centre O1 towards A, B, C in the camera frame (any length; the paper's image-plane
//! points (x_F, y_F, f) do). The model is A, B, C in the gear frame O2x2y2z2. A candidate's
//! `depths` are the distances l_O1A, l_O1B, l_O1C (mm) along the unit bearings (the paper's
//! similar-triangle step, the equation after eq. 2), and its `rotation`/`translation` map gear
//! coordinates into the camera frame.

// Checks are written `!(x > limit)` on purpose: a NaN must fail them.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::f64::consts::PI;
use std::sync::LazyLock;

use arrayvec::ArrayVec;
use glam::{DMat3, DVec3};

use crate::frames::CamFromGear;

/// Which P3P algorithm (chosen in the scene file as "grunert" or "lambda_twist").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum P3pMethod {
    /// The paper's eq. 1-2 (Grunert's distance solution), all four sign branches: [`grunert`].
    Grunert,
    /// Persson & Nordberg's Lambda Twist (ECCV 2018): [`lambda_twist`].
    #[default]
    LambdaTwist,
}

/// One candidate solution. `points` are A, B, C in the camera frame (mm), `depths` their distances
/// along the unit bearings (`points[i] = depths[i] * bearings[i]`); `cam_from_model` maps model
/// (gear-frame) points into the camera frame: p_cam = R · p_model + t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct P3pSolution {
    /// A, B, C in the camera frame (mm).
    pub points: [DVec3; 3],
    /// Distances from the camera centre to A, B, C (mm), all > 0.
    pub depths: [f64; 3],
    /// The model's pose seen from the camera: model (gear-frame) points to camera-frame
    /// points (its translation is the model origin in the camera frame, mm).
    pub cam_from_model: CamFromGear,
}

/// Zero to four candidates.
pub type P3pSolutions = ArrayVec<P3pSolution, 4>;

/// Why a P3P problem has no well-defined solution set.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum P3pError {
    /// The model triangle's area is below 1e-10 of its longest side squared (or its coordinates
    /// are not finite, in which case `area_mm2` may be NaN or infinite).
    #[error("the three model points are collinear or coincide (triangle area {area_mm2:.3e} mm^2)")]
    DegenerateModel {
        /// Area of the model triangle (mm²).
        area_mm2: f64,
    },
    /// A bearing is zero or not finite, or two bearings are closer than 1e-10 rad to parallel
    /// (or anti-parallel).
    #[error("two or more bearings are parallel or not finite")]
    DegenerateBearings,
}

impl P3pMethod {
    /// Every real, positive-depth candidate (0 to 4), deduplicated, each refined to full precision.
    /// `bearings` need not be normalized (they are normalized inside); `model` is A, B, C in the
    /// gear frame (mm).
    pub fn solve(
        self,
        bearings: &[DVec3; 3],
        model: &[DVec3; 3],
    ) -> Result<P3pSolutions, P3pError> {
        match self {
            Self::Grunert => grunert(bearings, model),
            Self::LambdaTwist => lambda_twist(bearings, model),
        }
    }

    /// The scene-file name: "grunert" or "lambda_twist".
    pub fn name(self) -> &'static str {
        match self {
            Self::Grunert => "grunert",
            Self::LambdaTwist => "lambda_twist",
        }
    }
}

/// A model triangle is degenerate below this area / (longest side)².
const AREA_REL_MIN: f64 = 1e-10;
/// Bearings are parallel below this squared sine of their angle (1e-10 rad).
const SIN2_PARALLEL: f64 = 1e-20;
/// A refined candidate is kept when every depth equation holds to this (the squared sides
/// normalized so that the longest is 1).
const RESIDUAL_ACCEPT: f64 = 1e-10;
/// Newton refinement stops below this residual (normalized units, as above; the rounding
/// level of the residual itself is ~1e-15).
const RESIDUAL_DONE: f64 = 4e-15;
/// Two candidates are one when their depths differ by less than this times the longest side.
const DEDUP_REL: f64 = 1e-9;
/// A slightly negative discriminant (relative to its terms) is taken as a tangency.
const DISC_CLAMP: f64 = 1e-12;

/// The three bearings, normalized, with their pairwise cosines and squared sines.
struct Rays {
    /// Unit bearings to A, B, C.
    y: [DVec3; 3],
    /// Cosines y_A·y_B (cos α), y_A·y_C (cos β), y_B·y_C (cos γ) (eq. 1).
    cos: [f64; 3],
    /// Squared sines of the same angles, from cross products (exact for small angles).
    sin2: [f64; 3],
    /// y_A·(y_B × y_C).
    triple: f64,
}

impl Rays {
    #[inline(always)]
    fn new(bearings: &[DVec3; 3]) -> Result<Self, P3pError> {
        let y = [unit(bearings[0])?, unit(bearings[1])?, unit(bearings[2])?];
        let x12 = y[0].cross(y[1]);
        let x13 = y[0].cross(y[2]);
        let x23 = y[1].cross(y[2]);
        let sin2 = [
            x12.length_squared(),
            x13.length_squared(),
            x23.length_squared(),
        ];
        if !(sin2[0].min(sin2[1]).min(sin2[2]) > SIN2_PARALLEL) {
            return Err(P3pError::DegenerateBearings);
        }
        Ok(Self {
            y,
            cos: [y[0].dot(y[1]), y[0].dot(y[2]), y[1].dot(y[2])],
            sin2,
            triple: y[0].dot(x23),
        })
    }
}

/// `v / |v|`, or an error for a zero or non-finite vector (over/underflow-safe).
#[inline]
fn unit(v: DVec3) -> Result<DVec3, P3pError> {
    let l2 = v.length_squared();
    if l2.is_normal() {
        return Ok(v * l2.sqrt().recip());
    }
    if !v.is_finite() {
        return Err(P3pError::DegenerateBearings);
    }
    let m = v.abs().max_element();
    if m == 0.0 {
        return Err(P3pError::DegenerateBearings);
    }
    let w = v / m;
    Ok(w / w.length())
}

/// A checked model triangle: squared side lengths |AB|², |AC|², |BC|² (mm²) and the largest.
struct Sides {
    a: [f64; 3],
    s: f64,
}

/// The model's sides, or the degenerate-model error.
#[inline]
fn model_sides(model: &[DVec3; 3]) -> Result<Sides, P3pError> {
    let d12 = model[0] - model[1];
    let d13 = model[0] - model[2];
    let d23 = model[1] - model[2];
    let a = [
        d12.length_squared(),
        d13.length_squared(),
        d23.length_squared(),
    ];
    let n = d12.cross(d13);
    let n2 = n.length_squared();
    let s = a[0].max(a[1]).max(a[2]);
    // area = |n| / 2 > AREA_REL_MIN * s  <=>  n² / s > 4 AREA_REL_MIN² s (no overflow of s²).
    let ok = (a[0] + a[1] + a[2]).is_finite()
        && s > 0.0
        && n2 / s > 4.0 * AREA_REL_MIN * AREA_REL_MIN * s;
    if ok {
        Ok(Sides { a, s })
    } else {
        Err(P3pError::DegenerateModel {
            area_mm2: 0.5 * n2.sqrt(),
        })
    }
}

/// Residuals of the three depth equations
/// λ_i² + λ_j² − 2 cos_ij λ_i λ_j − a_ij (pairs AB, AC, BC), and their largest magnitude.
#[inline(always)]
fn depth_residual(l: [f64; 3], c: [f64; 3], a: [f64; 3]) -> ([f64; 3], f64) {
    let [l1, l2, l3] = l;
    let r = [
        l1 * (l1 - 2.0 * c[0] * l2) + l2 * l2 - a[0],
        l1 * (l1 - 2.0 * c[1] * l3) + l3 * l3 - a[1],
        l2 * (l2 - 2.0 * c[2] * l3) + l3 * l3 - a[2],
    ];
    (r, r[0].abs().max(r[1].abs()).max(r[2].abs()))
}

/// Newton (Gauss-Newton on the square system) refinement of depths `l` on the three depth
/// equations (normalized units): up to five steps while the residual is above 4e-15, its
/// rounding level (the closed forms usually land there already); a step is kept only when it
/// lowers the residual. Returns the depths and their residual.
#[inline(always)]
fn refine_depths(mut l: [f64; 3], c: [f64; 3], a: [f64; 3]) -> ([f64; 3], f64) {
    let (mut r, mut err) = depth_residual(l, c, a);
    for _ in 0..5 {
        if err <= RESIDUAL_DONE {
            break;
        }
        let [l1, l2, l3] = l;
        // Jacobian [[j11, j12, 0], [j21, 0, j23], [0, j32, j33]] (halved; so is the residual).
        let j11 = l1 - c[0] * l2;
        let j12 = l2 - c[0] * l1;
        let j21 = l1 - c[1] * l3;
        let j23 = l3 - c[1] * l1;
        let j32 = l2 - c[2] * l3;
        let j33 = l3 - c[2] * l2;
        let inv = -0.5 / (j11 * j23 * j32 + j12 * j21 * j33);
        if !inv.is_finite() {
            break;
        }
        // δ = adj(J) r / det.
        let d1 = (-j23 * j32 * r[0] - j12 * j33 * r[1] + j12 * j23 * r[2]) * inv;
        let d2 = (-j21 * j33 * r[0] + j11 * j33 * r[1] - j11 * j23 * r[2]) * inv;
        let d3 = (j21 * j32 * r[0] - j11 * j32 * r[1] - j12 * j21 * r[2]) * inv;
        let ln = [l1 - d1, l2 - d2, l3 - d3];
        let (rn, errn) = depth_residual(ln, c, a);
        if !(errn < err) {
            break;
        }
        l = ln;
        r = rn;
        err = errn;
    }
    (l, err)
}

/// Rigid transform aligning the model triangle onto the camera-frame triangle (exact for 3 points when
/// side lengths agree).
///
/// Built from the two triangles' orthonormal frames (first axis along AB, third along the normal
/// AB × AC): `rotation = F_cam F_modelᵀ`, `translation = centroid_cam − rotation · centroid_model`,
/// so that `cam[i] ≈ rotation * model[i] + translation` (mm). The rotation is always proper; the
/// fit is exact (to rounding) when the side lengths agree. `None` when either triangle is
/// degenerate (sine of its angle at A below 1e-12) or the result is not finite.
pub fn align_triangle(model: &[DVec3; 3], cam: &[DVec3; 3]) -> Option<CamFromGear> {
    let fm = triangle_frame(model)?;
    let fc = triangle_frame(cam)?;
    let rotation = fc * fm.transpose();
    let third = 1.0 / 3.0;
    let cm = (model[0] + model[1] + model[2]) * third;
    let cc = (cam[0] + cam[1] + cam[2]) * third;
    let translation = cc - rotation * cm;
    (rotation.is_finite() && translation.is_finite())
        .then_some(CamFromGear::new(rotation, translation))
}

/// Orthonormal frame of a triangle: columns AB/|AB|, n × AB/|AB|, n with n the unit normal.
fn triangle_frame(p: &[DVec3; 3]) -> Option<DMat3> {
    let e1 = p[1] - p[0];
    let e2 = p[2] - p[0];
    let n = e1.cross(e2);
    let (l1, l2, ln) = (e1.length(), e2.length(), n.length());
    if !(ln > 1e-12 * l1 * l2) || !ln.is_finite() {
        return None;
    }
    let u = e1 / l1;
    let w = n / ln;
    Some(DMat3::from_cols(u, w.cross(u), w))
}

/// `true` when both candidates' depths agree within `tol` (mm).
#[inline]
fn same_depths(a: &[f64; 3], b: &[f64; 3], tol: f64) -> bool {
    (a[0] - b[0]).abs() <= tol && (a[1] - b[1]).abs() <= tol && (a[2] - b[2]).abs() <= tol
}

// ---------------------------------------------------------------------------------------------
// Lambda Twist
// ---------------------------------------------------------------------------------------------

/// Lambda Twist (Persson & Nordberg, ECCV 2018) for unit bearings y_i and model points x_i.
///
/// With depths λ = (λ_A, λ_B, λ_C), cosines b_ij = y_i·y_j and squared sides a_ij = |x_i − x_j|²
/// (normalized so the longest is 1), the depth equations are λᵀ M_ij λ = a_ij with
/// M_12 = [[1, −b12, 0], [−b12, 1, 0], [0, 0, 0]] etc. Eliminating the right-hand sides gives the
/// homogeneous conics D1 = a23 M12 − a12 M23 and D2 = a23 M13 − a13 M23 (λᵀ D λ = 0).
/// 1. The pencil member D0 = D1 + γ D2 is a line pair when det(D0) = 0, a cubic in γ
///    (c3 γ³ + c2 γ² + c1 γ + c0, the paper's eq. 10, here with 2 (b12 b13 b23 − 1) taken from
///    the Gram determinant). Any real root gives a real line pair whenever a real solution
///    exists; we take the simple root with the largest |h'(γ)| (the best-separated one) by
///    Cardano's closed form (its trigonometric form for three real roots, no division by the
///    leading coefficient), then polish it with one Newton step. When |c3| < |c0| the reversed
///    cubic in 1/γ is solved instead.
/// 2. D0 = σ1 ê1 ê1ᵀ + σ2 ê2 ê2ᵀ (σ1 σ2 < 0, D0 e3 = 0) is eigen-decomposed with its known
///    zero eigenvalue (the paper's Algorithm 2): e3 and e1 from the best-conditioned adjugate
///    columns of D0 and D0 − σ1 I, e2 = e3 × e1. Its two lines are the planes through e3 and
///    √|σ2| ê1 ± √|σ1| ê2, written without normalizing e1, e3 and with one square root for the
///    eigenvalue ratio and the norms (and without the division of the paper's eq. 15).
/// 3. Each line meets D1 (or D2, whichever is larger on the line) in two points, from a
///    homogeneous quadratic (the paper's eq. 15-16); the scale follows from the sum of the three
///    depth equations, the sign from the positive-depth requirement.
/// 4. Each depth triplet is refined by Newton (Gauss-Newton) steps on the three depth
///    equations while its residual is above rounding level (at most five), and
///    R = Y X⁻¹ with X = [x1 − x2, x1 − x3, (x1 − x2) × (x1 − x3)] and Y the same for the
///    camera-frame points, t = y_A − R x_A.
///
/// No allocation; candidates whose refined residual stays above 1e-10 (normalized) are dropped.
/// The four candidates are processed as structure of arrays (two SIMD lanes at a time).
#[inline]
pub fn lambda_twist(bearings: &[DVec3; 3], model: &[DVec3; 3]) -> Result<P3pSolutions, P3pError> {
    // The result is large (776 bytes): built in place (in the caller's slot once inlined).
    let mut result = Ok(P3pSolutions::new());
    if let Ok(out) = &mut result
        && let Err(e) = lambda_twist_into(bearings, model, out)
    {
        result = Err(e);
    }
    result
}

#[inline(never)]
fn lambda_twist_into(
    bearings: &[DVec3; 3],
    model: &[DVec3; 3],
    out: &mut P3pSolutions,
) -> Result<(), P3pError> {
    let Sides { a: a_mm2, s } = model_sides(model)?;
    let rays = Rays::new(bearings)?;

    let inv_s = 1.0 / s;
    let a12 = a_mm2[0] * inv_s;
    let a13 = a_mm2[1] * inv_s;
    let a23 = a_mm2[2] * inv_s;
    let a = [a12, a13, a23];
    let [b12, b13, b23] = rays.cos;
    let [s12, s13, s23] = rays.sin2;
    // 2 (b12 b13 b23 − 1), from the Gram determinant (y1·(y2×y3))² without cancellation.
    let blob2 = rays.triple * rays.triple - (s12 + s13 + s23);

    // det(D1 + γ D2) / a23.
    let c3 = a13 * (a13 * s23 - a23 * s13);
    let c2 = a13 * (2.0 * a12 + a13) * s23 + a23 * (a23 - a12) * s13 + a13 * a23 * blob2;
    let c1 = a12 * (a12 + 2.0 * a13) * s23 + a23 * (a23 - a13) * s12 + a12 * a23 * blob2;
    let c0 = a12 * (a12 * s23 - a23 * s12);
    // D0 = wa D1 + wb D2: γ = wb / wa from the cubic, or 1/γ from the reversed one.
    let reversed = c3.abs() < c0.abs();
    let (lead, x2, x1, x0) = if reversed {
        (c0, c1, c2, c3)
    } else {
        (c3, c2, c1, c0)
    };
    let g = if lead == 0.0 {
        0.0
    } else {
        cubic_root(lead, x2, x1, x0)
    };
    let (wa, wb) = if reversed { (g, 1.0) } else { (1.0, g) };

    // The two conics as symmetric matrices [m00, m01, m02, m11, m12, m22].
    let dm1 = [a23, -a23 * b12, 0.0, a23 - a12, a12 * b23, -a12];
    let dm2 = [a23, 0.0, -a23 * b13, -a13, a13 * b23, a23 - a13];
    let d00 = wa * dm1[0] + wb * dm2[0];
    let d01 = wa * dm1[1];
    let d02 = wb * dm2[2];
    let d11 = wa * dm1[3] + wb * dm2[3];
    let d12 = wa * dm1[4] + wb * dm2[4];
    let d22 = wa * dm1[5] + wb * dm2[5];

    // Eigen-decomposition of the singular D0.
    let m0 = d11 * d22 - d12 * d12;
    let m1 = d00 * d22 - d02 * d02;
    let m2 = d00 * d11 - d01 * d01;
    let sig12 = m0 + m1 + m2; // σ1 σ2
    if !(sig12 < 0.0) {
        // A point conic (no real line pair): no real solution.
        return Ok(());
    }
    let tr = d00 + d11 + d22;
    // σ1: the eigenvalue of largest magnitude (σ2 = σ1σ2 / σ1 has the other sign).
    let sig1 = 0.5 * (tr + (tr * tr - 4.0 * sig12).sqrt().copysign(tr));
    // e3 ∝ null vector of D0, e1 ∝ eigenvector of σ1 (best-conditioned adjugate columns).
    let e3 = adjugate_column([d00, d01, d02, d11, d12, d22], m0, m1, m2);
    let (f00, f11, f22) = (d00 - sig1, d11 - sig1, d22 - sig1);
    let n0 = f11 * f22 - d12 * d12;
    let n1 = f00 * f22 - d02 * d02;
    let n2 = f00 * f11 - d01 * d01;
    let e1 = adjugate_column([f00, d01, d02, f11, d12, f22], n0, n1, n2);
    // With unit ê1, ê2 = ê3 × ê1 the lines are the planes through e3 and √|σ2| ê1 ± √|σ1| ê2.
    // e2 = e3 × e1 has length |e3| |e1|, so v± ∝ e1 ± w e2 with w = √(|σ1| / |σ2|) / |e3|
    // = |σ1| / √(|σ1σ2| |e3|²) (one square root; e1 and e3 need no normalization).
    let e2 = e3.cross(e1);
    // (The reciprocal does not wait for σ1.)
    let w = sig1.abs() * (sig12.abs() * e3.length_squared()).sqrt().recip();
    if !(w.is_finite() && w > 0.0) {
        return Ok(());
    }

    // Intersect each line with the conic that is larger on it (wa D1 = −wb D2 there).
    let dc = if wa.abs() >= wb.abs() { &dm2 } else { &dm1 };
    let de3 = sym_mul(dc, e3);
    let qa = e3.dot(de3);
    // The four intersection points, homogeneous (NaN where a line misses the conic), as
    // structure of arrays so that the per-candidate arithmetic below runs two lanes at a time.
    let (mut mx, mut my, mut mz) = ([0.0f64; 4], [0.0f64; 4], [0.0f64; 4]);
    for (i, sign) in [1.0, -1.0].into_iter().enumerate() {
        let v = e1 + (sign * w) * e2;
        let qb = v.dot(de3);
        let qc = v.dot(sym_mul(dc, v));
        // qa p² + 2 qb p q + qc q² = 0 on λ = p e3 + q v; a slightly negative discriminant is a
        // tangency, a negative one gives NaN.
        let disc = qb * qb - qa * qc;
        let disc = if disc < 0.0 && disc >= -DISC_CLAMP * (qb * qb + (qa * qc).abs()) {
            0.0
        } else {
            disc
        };
        let k = -(qb + disc.sqrt().copysign(qb));
        let (m0, m1) = (k * e3 + qa * v, qc * e3 + k * v);
        (mx[2 * i], my[2 * i], mz[2 * i]) = (m0.x, m0.y, m0.z);
        (mx[2 * i + 1], my[2 * i + 1], mz[2 * i + 1]) = (m1.x, m1.y, m1.z);
    }
    // Depths: positive scale from the sum of the three depth equations (a positive-definite
    // form), sign so that the first depth is positive; then the residuals.
    let a_half = 0.5 * (a12 + a13 + a23);
    let mut l = [[0.0f64; 4]; 3];
    let mut err = [0.0f64; 4];
    for j in 0..4 {
        let (x, y, z) = (mx[j], my[j], mz[j]);
        let form = x * x + y * y + z * z - (b12 * x * y + b13 * x * z + b23 * y * z);
        let sc = (a_half / form).sqrt().copysign(x);
        let (l1, l2, l3) = (sc * x, sc * y, sc * z);
        let r1 = l1 * (l1 - 2.0 * b12 * l2) + l2 * l2 - a12;
        let r2 = l1 * (l1 - 2.0 * b13 * l3) + l3 * l3 - a13;
        let r3 = l2 * (l2 - 2.0 * b23 * l3) + l3 * l3 - a23;
        (l[0][j], l[1][j], l[2][j]) = (l1, l2, l3);
        err[j] = r1.abs().max(r2.abs()).max(r3.abs());
    }
    let mut depths = [[0.0f64; 3]; 4];
    let mut count = 0;
    for j in 0..4 {
        let mut lj = [l[0][j], l[1][j], l[2][j]];
        // Positive depths (false for NaN).
        if !(lj[0] > 0.0 && lj[1] > 0.0 && lj[2] > 0.0) {
            continue;
        }
        if !(err[j] <= RESIDUAL_DONE) {
            let (lr, e) = refine_depths(lj, rays.cos, a);
            if !(e <= RESIDUAL_ACCEPT && lr[0] > 0.0 && lr[1] > 0.0 && lr[2] > 0.0) {
                continue;
            }
            lj = lr;
        }
        if depths[..count]
            .iter()
            .any(|o| same_depths(o, &lj, DEDUP_REL))
        {
            continue;
        }
        depths[count] = lj;
        count += 1;
    }

    let frame = ModelFrame::new(model);
    let scale = s.sqrt();
    for l in &depths[..count] {
        frame.push_solution(&rays.y, [l[0] * scale, l[1] * scale, l[2] * scale], out);
    }
    Ok(())
}

/// The column of the adjugate of the symmetric matrix `m` = [m00, m01, m02, m11, m12, m22]
/// with the largest diagonal entry (`c0`, `c1`, `c2` are the adjugate's diagonal). For a rank-2
/// matrix this is a multiple of its null vector.
#[inline]
fn adjugate_column(m: [f64; 6], c0: f64, c1: f64, c2: f64) -> DVec3 {
    let [m00, m01, m02, m11, m12, m22] = m;
    let (a0, a1, a2) = (c0.abs(), c1.abs(), c2.abs());
    if a0 >= a1 && a0 >= a2 {
        DVec3::new(c0, m02 * m12 - m01 * m22, m01 * m12 - m02 * m11)
    } else if a1 >= a2 {
        DVec3::new(m02 * m12 - m01 * m22, c1, m01 * m02 - m00 * m12)
    } else {
        DVec3::new(m01 * m12 - m02 * m11, m01 * m02 - m00 * m12, c2)
    }
}

/// `m v` for the symmetric matrix `m` = [m00, m01, m02, m11, m12, m22].
#[inline]
fn sym_mul(m: &[f64; 6], v: DVec3) -> DVec3 {
    DVec3::new(
        m[0] * v.x + m[1] * v.y + m[2] * v.z,
        m[1] * v.x + m[3] * v.y + m[4] * v.z,
        m[2] * v.x + m[4] * v.y + m[5] * v.z,
    )
}

/// A real root of a x³ + b x² + c x + d (a ≠ 0): the only one, or of three the one with the
/// largest |h'(x)| (the largest in magnitude after removing the x² term). Closed form (Cardano,
/// or its trigonometric form) on the cubic scaled by powers of a instead of divided by it, then
/// one Newton step on the original cubic; the division by a and the Newton division are merged
/// into one.
#[inline(always)]
fn cubic_root(a: f64, b: f64, c: f64, d: f64) -> f64 {
    // With x = (n − b/3) / a: n³ + p n + q = 0, p = a c − b²/3, q = 2b³/27 − a b c/3 + a² d
    // (the depressed monic cubic scaled: p = a² p₁, q = a³ q₁, n = a z).
    let b3 = b * (1.0 / 3.0);
    let ac = a * c;
    let p = ac - b * b3;
    let q = b3 * (2.0 * b3 * b3 - ac) + a * a * d;
    let hq = 0.5 * q;
    let tp = p * (1.0 / 3.0);
    let disc = hq * hq + tp * tp * tp;
    let n = if disc > 0.0 {
        // n = u + v, u³ = A, v = −p / (3u) = −(p/3) u² / A (1/A computed alongside the root).
        let big_a = -(hq + disc.sqrt().copysign(hq));
        let inv_a = 1.0 / big_a;
        let u = cbrt(big_a);
        u - tp * u * u * inv_a
    } else {
        let m = (-tp).sqrt();
        if m == 0.0 {
            0.0
        } else {
            let cos3 = (hq.abs() / (m * -tp)).min(1.0);
            -(2.0 * m * (cos3.acos() * (1.0 / 3.0)).cos()).copysign(q)
        }
    };
    // x₀ = k / a with k = n − b/3; one Newton step on h(x) = a x³ + b x² + c x + d gives
    // x₁ = (2k³ + b k² − d a²) / (a (3k² + 2b k + a c)) (the depressed form loses digits of x
    // when |b/3| >> |n|).
    let k = n - b3;
    let num = k * k * (2.0 * k + b) - d * a * a;
    let den = a * (k * (3.0 * k + 2.0 * b) + ac);
    let x1 = num / den;
    if x1.is_finite() { x1 } else { k / a }
}

/// Cube root to a few ulps (tested below 1e-14 relative): a bit-level first guess (exponent / 3,
/// a few % off) and two Halley steps, cheaper than the libm call; `f64::cbrt` outside the normal
/// range.
#[inline]
fn cbrt(x: f64) -> f64 {
    let ax = x.abs();
    if !(ax.is_normal() && ax < 1e300) {
        return x.cbrt();
    }
    let mut y = f64::from_bits(ax.to_bits() / 3 + 0x2A9F_7893_0000_0000);
    for _ in 0..2 {
        let y3 = y * y * y;
        y *= (y3 + 2.0 * ax) / (2.0 * y3 + ax);
    }
    y.copysign(x)
}

/// What Lambda Twist needs of the model for R = Y X⁻¹.
struct ModelFrame {
    /// X⁻¹ for X = [x1 − x2, x1 − x3, (x1 − x2) × (x1 − x3)].
    x_inv: DMat3,
    /// Model point A (mm).
    origin: DVec3,
}

impl ModelFrame {
    #[inline]
    fn new(model: &[DVec3; 3]) -> Self {
        let d12 = model[0] - model[1];
        let d13 = model[0] - model[2];
        let n = d12.cross(d13);
        let inv = 1.0 / n.length_squared();
        // Rows of X⁻¹: (d13 × n, n × d12, n) / |n|².
        let x_inv = DMat3::from_cols(d13.cross(n) * inv, n.cross(d12) * inv, n * inv).transpose();
        Self {
            x_inv,
            origin: model[0],
        }
    }

    /// Pushes the candidate for unit bearings `y` and depths (mm) unless it is not finite.
    #[inline]
    fn push_solution(&self, y: &[DVec3; 3], depths: [f64; 3], out: &mut P3pSolutions) {
        let points = [y[0] * depths[0], y[1] * depths[1], y[2] * depths[2]];
        let e1 = points[0] - points[1];
        let e2 = points[0] - points[2];
        let rotation = DMat3::from_cols(e1, e2, e1.cross(e2)) * self.x_inv;
        let translation = points[0] - rotation * self.origin;
        // All twelve entries are finite iff their sum is (an infinity or NaN propagates).
        let sum = rotation.x_axis + rotation.y_axis + rotation.z_axis + translation;
        if (sum.x + sum.y + sum.z).is_finite() {
            let _ = out.try_push(P3pSolution {
                points,
                depths,
                cam_from_model: CamFromGear::new(rotation, translation),
            });
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Grunert (paper eq. 1-2)
// ---------------------------------------------------------------------------------------------

/// Uniform samples of t over [0, π] per curve.
const GRUNERT_INTERVALS: usize = 128;
/// At most this many extra samples where the second square root nearly vanishes.
const GRUNERT_WINDOW: usize = 96;
const GRUNERT_MAX_SAMPLES: usize = GRUNERT_INTERVALS + 1 + GRUNERT_WINDOW + 1;

/// (sin t, cos t) at t_k = π k / GRUNERT_INTERVALS.
static SAMPLES: LazyLock<[(f64, f64); GRUNERT_INTERVALS + 1]> =
    LazyLock::new(|| std::array::from_fn(|k| (PI * k as f64 / GRUNERT_INTERVALS as f64).sin_cos()));

/// Eq. 2 in the sampling variable t, l_OA = l_max sin t (all lengths normalized by the longest
/// side). One of the two square roots of eq. 2 reaches zero at l_max (the "limiting" one,
/// index 1 below); there √(L1² − l² sin²θ1) = L1 |cos t|, so taking it as L1 cos t joins its
/// "+" (t < π/2) and "−" (t > π/2) branches into one smooth curve over t ∈ [0, π]. The other
/// root keeps an explicit sign σ (its radicand stays positive below l_max).
struct GrunertCurve {
    /// l_max = min(L_C / sin α, L_B / sin β).
    lmax: f64,
    /// cos of the limiting angle and the limiting side.
    c1: f64,
    l1: f64,
    /// cos, sin of the other angle and the other side.
    c2: f64,
    s2: f64,
    l2: f64,
    /// cos γ, sin² γ and L_A².
    cg: f64,
    sg2: f64,
    la2: f64,
}

impl GrunertCurve {
    /// (l_OA, d1, d2, √radicand of d2) at (sin t, cos t): d1 and d2 are the depths behind the
    /// limiting and the other square root.
    #[inline]
    fn depths(&self, s: f64, c: f64, sigma: f64) -> (f64, f64, f64, f64) {
        let l = self.lmax * s;
        let d1 = l * self.c1 + self.l1 * c;
        let r = ((self.l2 - l * self.s2) * (self.l2 + l * self.s2))
            .max(0.0)
            .sqrt();
        (l, d1, l * self.c2 + sigma * r, r)
    }

    /// f = d1² + d2² − 2 d1 d2 cos γ − L_A², written (d1 − d2 cos γ)² + d2² sin² γ − L_A², and
    /// df/dt, at (sin t, cos t). Where the second radicand is zero df is not finite.
    #[inline]
    fn f_df(&self, s: f64, c: f64, sigma: f64) -> (f64, f64) {
        let (l, d1, d2, r) = self.depths(s, c, sigma);
        let dl = self.lmax * c;
        let dd1 = dl * self.c1 - self.l1 * s;
        let dd2 = dl * self.c2 - sigma * l * dl * self.s2 * self.s2 / r;
        let u = d1 - self.cg * d2;
        let f = u * u + self.sg2 * d2 * d2 - self.la2;
        let df = 2.0 * u * (dd1 - self.cg * dd2) + 2.0 * self.sg2 * d2 * dd2;
        (f, df)
    }

    #[inline]
    fn at(&self, t: f64, sigma: f64) -> (f64, f64) {
        let (s, c) = t.sin_cos();
        self.f_df(s, c, sigma)
    }

    /// Root of f in the bracket between `a` and `b` (f of opposite signs there, `fa` = f(a)):
    /// Newton steps kept inside the shrinking bracket, bisection otherwise, to machine precision.
    fn solve(&self, a: f64, b: f64, fa: f64, sigma: f64) -> f64 {
        // Orient so that f(neg) < 0 < f(pos).
        let (mut neg, mut pos) = if fa < 0.0 { (a, b) } else { (b, a) };
        let mut x = 0.5 * (a + b);
        let mut dx_old = (b - a).abs();
        let (mut f, mut df) = self.at(x, sigma);
        for _ in 0..200 {
            if f == 0.0 {
                break;
            }
            if f < 0.0 {
                neg = x;
            } else {
                pos = x;
            }
            let step = f / df;
            let xn = x - step;
            let newton = step.is_finite()
                && (xn - neg) * (xn - pos) < 0.0
                && (2.0 * f).abs() <= (dx_old * df).abs();
            dx_old = if newton { step } else { 0.5 * (pos - neg) };
            x = if newton { xn } else { neg + dx_old };
            if dx_old.abs() <= 2.0 * f64::EPSILON * x.abs().max(1.0) {
                break;
            }
            (f, df) = self.at(x, sigma);
        }
        x
    }

    /// Locates the minimum of `sign · f` between `a` and `b`, where `sign · f'` goes from
    /// negative (`ga` at `a`) to positive (`gb` at `b`), by Illinois steps on f'. Stops early at
    /// a point where `sign · f < 0`. Returns (t, f(t)).
    fn minimum(
        &self,
        mut a: f64,
        mut b: f64,
        mut ga: f64,
        mut gb: f64,
        sign: f64,
        sigma: f64,
    ) -> (f64, f64) {
        let mut side = 0i8;
        let mut x = a;
        let mut fx = f64::INFINITY;
        for _ in 0..100 {
            let xn = (a * gb - b * ga) / (gb - ga);
            let xn = if xn > a.min(b) && xn < a.max(b) {
                xn
            } else {
                0.5 * (a + b)
            };
            let done = (xn - x).abs() <= 1e-14;
            x = xn;
            let (f, df) = self.at(x, sigma);
            fx = f;
            if sign * f < 0.0 || done || !df.is_finite() {
                break;
            }
            let g = sign * df;
            if g < 0.0 {
                a = x;
                ga = g;
                if side == -1 {
                    gb *= 0.5;
                }
                side = -1;
            } else if g > 0.0 {
                b = x;
                gb = g;
                if side == 1 {
                    ga *= 0.5;
                }
                side = 1;
            } else {
                break;
            }
            if (b - a).abs() <= 1e-13 {
                break;
            }
        }
        (x, fx)
    }
}

/// f and df/dt of a Grunert curve at t.
#[derive(Clone, Copy)]
struct Sample {
    t: f64,
    f: f64,
    d: f64,
}

impl GrunertCurve {
    #[inline]
    fn sample(&self, t: f64, sigma: f64) -> Sample {
        let (f, d) = self.at(t, sigma);
        Sample { t, f, d }
    }

    /// Roots of f between the samples `a` and `b` (f nonzero at both), into `roots`. Where the
    /// cubic Hermite interpolant of (f, f') is monotone (Fritsch–Carlson test) the interval holds
    /// one root if f changes sign and none otherwise; where it is not, the interval is split at
    /// the interpolant's extrema (`depth` more times) so that root pairs, triples and tangent
    /// roots hiding between two samples are separated. At the last level an extremum of f toward
    /// zero (f' changing sign) is located: below zero it brackets two roots, within `tol` of
    /// zero it is a tangent (double) root.
    fn scan(
        &self,
        a: Sample,
        b: Sample,
        sigma: f64,
        depth: u32,
        tol: f64,
        roots: &mut ArrayVec<f64, 16>,
    ) {
        let change = (a.f < 0.0) != (b.f < 0.0);
        let h = b.t - a.t;
        let (p0, p1, sec) = (a.d * h, b.d * h, b.f - a.f);
        let monotone = p0 * sec >= 0.0 && p1 * sec >= 0.0 && p0 * p0 + p1 * p1 <= 9.0 * sec * sec;
        if monotone || depth == 0 {
            if change {
                let _ = roots.try_push(self.solve(a.t, b.t, a.f, sigma));
                return;
            }
            let sign = 1.0f64.copysign(a.f);
            let (g0, g1, d0, d1) = (sign * a.f, sign * b.f, sign * a.d, sign * b.d);
            if monotone || !(d0 < 0.0 && d1 > 0.0) {
                return;
            }
            // Cheap rejection: the interpolant stays well above zero.
            if hermite_min(g0, g1, d0 * h, d1 * h) > 0.5 * g0.min(g1) {
                return;
            }
            let (tm, fm) = self.minimum(a.t, b.t, d0, d1, sign, sigma);
            if sign * fm < 0.0 {
                let _ = roots.try_push(self.solve(a.t, tm, a.f, sigma));
                let _ = roots.try_push(self.solve(tm, b.t, fm, sigma));
            } else if sign * fm <= tol {
                let _ = roots.try_push(tm);
            }
            return;
        }
        // Split at the interpolant's extrema in (0, 1) (the midpoint if there are none).
        let mut cuts: ArrayVec<f64, 2> = hermite_critical(a.f, b.f, p0, p1);
        if cuts.is_empty() {
            cuts.push(0.5);
        }
        let mut prev = a;
        for x in cuts {
            let m = self.sample(a.t + x * h, sigma);
            if m.f == 0.0 {
                let _ = roots.try_push(m.t);
                continue;
            }
            self.scan(prev, m, sigma, depth - 1, tol, roots);
            prev = m;
        }
        self.scan(prev, b, sigma, depth - 1, tol, roots);
    }
}

/// The extrema in (0, 1), ascending, of the cubic Hermite interpolant with values `g0`, `g1`
/// and slopes `d0`, `d1` (per unit interval) at 0 and 1.
fn hermite_critical(g0: f64, g1: f64, d0: f64, d1: f64) -> ArrayVec<f64, 2> {
    // p(x) = g0 + d0 x + b x² + c x³, p'(x) = d0 + 2 b x + 3 c x².
    let c = d0 + d1 + 2.0 * (g0 - g1);
    let b = 3.0 * (g1 - g0) - 2.0 * d0 - d1;
    let (qa, qb, qc) = (3.0 * c, 2.0 * b, d0);
    let mut out = ArrayVec::new();
    let disc = qb * qb - 4.0 * qa * qc;
    if disc >= 0.0 {
        let k = -0.5 * (qb + disc.sqrt().copysign(qb));
        let (x1, x2) = (k / qa, qc / k);
        let (x1, x2) = if x1 <= x2 { (x1, x2) } else { (x2, x1) };
        for x in [x1, x2] {
            if x > 0.0 && x < 1.0 {
                out.push(x);
            }
        }
    }
    out
}

/// Minimum over [0, 1] of the cubic Hermite interpolant with values `g0`, `g1` and slopes
/// `d0`, `d1` (per unit interval) at 0 and 1.
fn hermite_min(g0: f64, g1: f64, d0: f64, d1: f64) -> f64 {
    // p(x) = g0 + d0 x + b x² + c x³.
    let c = d0 + d1 + 2.0 * (g0 - g1);
    let b = 3.0 * (g1 - g0) - 2.0 * d0 - d1;
    let p = |x: f64| g0 + x * (d0 + x * (b + x * c));
    let mut best = g0.min(g1);
    // p'(x) = d0 + 2 b x + 3 c x² = 0.
    let (qa, qb, qc) = (3.0 * c, 2.0 * b, d0);
    let disc = qb * qb - 4.0 * qa * qc;
    if disc >= 0.0 {
        let k = -0.5 * (qb + disc.sqrt().copysign(qb));
        for x in [k / qa, qc / k] {
            if x > 0.0 && x < 1.0 {
                best = best.min(p(x));
            }
        }
    }
    best
}

mod grunert;
pub use grunert::grunert;

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests;
