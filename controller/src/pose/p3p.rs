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

/// The paper's P3P (section III-A1, eq. 1-2; Grunert's distance solution as in its ref. \[18\]).
///
/// With unit bearings a, b, c, eq. 1 gives cos α = a·b, cos β = a·c, cos γ = b·c, and with the
/// model sides L_A = |BC|, L_B = |AC|, L_C = |AB|, eq. 2 reads
/// l_OB = l_OA cos α ± √(L_C² − l_OA² sin²α), l_OC = l_OA cos β ± √(L_B² − l_OA² sin²β),
/// f(l_OA) = l_OB² + l_OC² − 2 l_OB l_OC cos γ − L_A² = 0, for l_OA ∈ (0, l_max],
/// l_max = min(L_C / sin α, L_B / sin β). The paper's "positive solution" is the "++" branch;
/// here all four branches (++, +−, −+, −−) are searched and every root with three positive
/// depths is returned:
///
/// - l_OA = l_max sin t, t ∈ [0, π]: the square root that vanishes at l_max becomes L cos t, so
///   its "+" branch (t ≤ π/2) and "−" branch (t ≥ π/2) form one smooth curve and roots near
///   l_max (where they cluster) are simple roots in t; the other sign gives a second curve. The
///   "++" branch is t ≤ π/2 on the "+" curve.
/// - Each curve is sampled at 129 points uniform in t, plus 97 more over π/2 ± 8δ when the
///   other square root also nearly vanishes there (L_C / sin α ≈ L_B / sin β: a narrow
///   feature of width δ = √(1 − k²), k = ratio of the two bounds; used when δ/6 < π/128), with
///   f and f' at every sample.
/// - Between two samples the cubic Hermite interpolant of (f, f') decides: where it is
///   monotone (Fritsch–Carlson test) a sign change holds one root, refined by safeguarded
///   Newton/bisection to machine precision, and no sign change holds none; where it is not,
///   the interval is split at the interpolant's extrema (twice at most), which separates root
///   pairs and triples hiding between samples. A remaining extremum of f toward zero is located
///   (Illinois steps on f'): below zero it brackets two roots, within 1e-12 (relative) of zero it
///   is a tangent (double) root.
/// - Each root's depths (l_OA, l_OB, l_OC) are refined by Newton steps on the three depth
///   equations while their residual is above rounding level (at most five), duplicates (within
///   1e-9 of the longest side) are merged, and the pose comes from [`align_triangle`].
#[inline]
pub fn grunert(bearings: &[DVec3; 3], model: &[DVec3; 3]) -> Result<P3pSolutions, P3pError> {
    let mut result = Ok(P3pSolutions::new());
    if let Ok(out) = &mut result
        && let Err(e) = grunert_into(bearings, model, out)
    {
        result = Err(e);
    }
    result
}

#[inline(never)]
fn grunert_into(
    bearings: &[DVec3; 3],
    model: &[DVec3; 3],
    out: &mut P3pSolutions,
) -> Result<(), P3pError> {
    let Sides { a: a_mm2, s } = model_sides(model)?;
    let rays = Rays::new(bearings)?;
    let inv_s = 1.0 / s;
    let a = [a_mm2[0] * inv_s, a_mm2[1] * inv_s, a_mm2[2] * inv_s];
    let (lc, lb) = (a[0].sqrt(), a[1].sqrt());
    let [ca, cb, cg] = rays.cos;
    let (sa, sb) = (rays.sin2[0].sqrt(), rays.sin2[1].sqrt());
    // The l_OB root is the limiting one when L_C / sin α <= L_B / sin β.
    let b_limits = lc * sb <= lb * sa;
    let (c1, s1, l1, c2, s2, l2) = if b_limits {
        (ca, sa, lc, cb, sb, lb)
    } else {
        (cb, sb, lb, ca, sa, lc)
    };
    let curve = GrunertCurve {
        lmax: l1 / s1,
        c1,
        l1,
        c2,
        s2,
        l2,
        cg,
        sg2: rays.sin2[2],
        la2: a[2],
    };

    // Sample points (t, sin t, cos t): uniform, plus a finer window around π/2 where the second
    // radicand L2² (1 − k² sin² t) has its minimum L2² δ².
    let (p, q) = (l2 * s1, l1 * s2); // k = q / p <= 1
    let delta = ((p - q) * (p + q)).max(0.0).sqrt() / p;
    let step = PI / GRUNERT_INTERVALS as f64;
    let mut ts: ArrayVec<(f64, f64, f64), GRUNERT_MAX_SAMPLES> = ArrayVec::new();
    let uniform = SAMPLES
        .iter()
        .enumerate()
        .map(|(k, &(s, c))| (k as f64 * step, s, c));
    // Finer than the uniform grid when δ / 6 < π / 128; 96 samples over π/2 ± 8δ.
    if delta < 6.0 * step {
        let half = (8.0 * delta).max(1e-9);
        let (lo, hi) = (0.5 * PI - half, 0.5 * PI + half);
        let m = GRUNERT_WINDOW;
        ts.extend(uniform.clone().filter(|x| x.0 < lo));
        ts.extend((0..=m).map(|j| {
            let t = lo + (hi - lo) * j as f64 / m as f64;
            let (s, c) = t.sin_cos();
            (t, s, c)
        }));
        ts.extend(uniform.filter(|x| x.0 > hi));
    } else {
        ts.extend(uniform);
    }
    let n = ts.len();

    // Candidate depths (normalized) and their residuals.
    let mut found: ArrayVec<([f64; 3], f64), 8> = ArrayVec::new();
    let mut add = |t: f64, sigma: f64| {
        let (s, c) = t.sin_cos();
        let (l, d1, d2, _) = curve.depths(s, c, sigma);
        let l0 = if b_limits { [l, d1, d2] } else { [l, d2, d1] };
        if !(l0[0] > 0.0 && l0[1] > 0.0 && l0[2] > 0.0) {
            return;
        }
        let (l, err) = refine_depths(l0, rays.cos, a);
        if err <= RESIDUAL_ACCEPT && l[0] > 0.0 && l[1] > 0.0 && l[2] > 0.0 {
            let _ = found.try_push((l, err));
        }
    };

    let tol = 1e-12 * (1.0 + curve.lmax * curve.lmax);
    let mut f = [0.0; GRUNERT_MAX_SAMPLES];
    let mut df = [0.0; GRUNERT_MAX_SAMPLES];
    for sigma in [1.0, -1.0] {
        for (i, &(_, s, c)) in ts.iter().enumerate() {
            (f[i], df[i]) = curve.f_df(s, c, sigma);
        }
        let mut roots: ArrayVec<f64, 16> = ArrayVec::new();
        for i in 0..n {
            if f[i] == 0.0 {
                let _ = roots.try_push(ts[i].0);
                continue;
            }
            if i + 1 < n && f[i + 1] != 0.0 {
                // Fast path (most intervals): same sign and a monotone interpolant.
                let (h, sec) = (ts[i + 1].0 - ts[i].0, f[i + 1] - f[i]);
                let (p0, p1) = (df[i] * h, df[i + 1] * h);
                if (f[i] < 0.0) == (f[i + 1] < 0.0)
                    && p0 * sec >= 0.0
                    && p1 * sec >= 0.0
                    && p0 * p0 + p1 * p1 <= 9.0 * sec * sec
                {
                    continue;
                }
                let a = Sample {
                    t: ts[i].0,
                    f: f[i],
                    d: df[i],
                };
                let b = Sample {
                    t: ts[i + 1].0,
                    f: f[i + 1],
                    d: df[i + 1],
                };
                curve.scan(a, b, sigma, 2, tol, &mut roots);
            }
        }
        for &t in &roots {
            add(t, sigma);
        }
    }

    // Deduplicate (keeping the smaller residual), best first, at most four.
    let mut uniq: ArrayVec<([f64; 3], f64), 8> = ArrayVec::new();
    for &(l, err) in &found {
        match uniq.iter_mut().find(|(u, _)| same_depths(u, &l, DEDUP_REL)) {
            Some(u) => {
                if err < u.1 {
                    *u = (l, err);
                }
            }
            None => {
                let _ = uniq.try_push((l, err));
            }
        }
    }
    uniq.sort_unstable_by(|x, y| x.1.total_cmp(&y.1));
    let scale = s.sqrt();
    for (l, _) in uniq.iter().take(4) {
        let depths = [l[0] * scale, l[1] * scale, l[2] * scale];
        let points = [
            rays.y[0] * depths[0],
            rays.y[1] * depths[1],
            rays.y[2] * depths[2],
        ];
        if let Some(cam_from_model) = align_triangle(model, &points)
            && points.iter().all(|p| p.is_finite())
        {
            let _ = out.try_push(P3pSolution {
                points,
                depths,
                cam_from_model,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use glam::DQuat;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    /// The gear triangle in its frame O2 (the circumcentre), mm.
    const GEAR: [DVec3; 3] = [
        DVec3::new(-140.83, 0.0, 0.0),
        DVec3::new(99.17, 100.0, 0.0),
        DVec3::new(99.17, -100.0, 0.0),
    ];
    const METHODS: [P3pMethod; 2] = [P3pMethod::Grunert, P3pMethod::LambdaTwist];

    struct Problem {
        model: [DVec3; 3],
        bearings: [DVec3; 3],
        points: [DVec3; 3],
    }

    fn random_rotation(rng: &mut ChaCha8Rng) -> DMat3 {
        let mut n = || rng.sample::<f64, _>(StandardNormal);
        DMat3::from_quat(DQuat::from_xyzw(n(), n(), n(), n()).normalize())
    }

    /// Random triangle in a 300 mm cube: sides >= 50 mm, angles >= 10°, offset up to 200 mm.
    fn random_model(rng: &mut ChaCha8Rng) -> [DVec3; 3] {
        loop {
            let mut p = || {
                DVec3::new(
                    rng.random_range(-150.0..150.0),
                    rng.random_range(-150.0..150.0),
                    rng.random_range(-150.0..150.0),
                )
            };
            let m = [p(), p(), p()];
            let ok = (0..3).all(|i| {
                let (a, b, c) = (m[i], m[(i + 1) % 3], m[(i + 2) % 3]);
                (b - a).length() >= 50.0 && (b - a).angle_between(c - a) >= 10f64.to_radians()
            });
            if ok {
                let off = DVec3::new(
                    rng.random_range(-200.0..200.0),
                    rng.random_range(-200.0..200.0),
                    rng.random_range(-200.0..200.0),
                );
                return [m[0] + off, m[1] + off, m[2] + off];
            }
        }
    }

    /// Random rotation, model centroid 260-520 mm away within 30° of the optical axis, all points
    /// at z > 20 mm; bearings are image-plane points (x/z, y/z, 1) (not normalized).
    fn random_problem(rng: &mut ChaCha8Rng, model: [DVec3; 3]) -> Problem {
        let centroid = (model[0] + model[1] + model[2]) / 3.0;
        loop {
            let r = random_rotation(rng);
            let d = rng.random_range(260.0..520.0);
            let cos_t = 1.0 - rng.random::<f64>() * (1.0 - 30f64.to_radians().cos());
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let sin_t = (1.0 - cos_t * cos_t).sqrt();
            let dir = DVec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t);
            let t = d * dir - r * centroid;
            let points = model.map(|m| r * m + t);
            if points.iter().all(|p| p.z > 20.0) {
                return Problem {
                    model,
                    bearings: points.map(|p| p / p.z),
                    points,
                };
            }
        }
    }

    /// Conditioning of the depth equations at the true depths: |det J| / Π |rows of J|.
    fn conditioning(p: &Problem) -> f64 {
        let y = p.points.map(|q| q.normalize());
        let l = p.points.map(|q| q.length());
        let c = [y[0].dot(y[1]), y[0].dot(y[2]), y[1].dot(y[2])];
        let rows = [
            DVec3::new(l[0] - c[0] * l[1], l[1] - c[0] * l[0], 0.0),
            DVec3::new(l[0] - c[1] * l[2], 0.0, l[2] - c[1] * l[0]),
            DVec3::new(0.0, l[1] - c[2] * l[2], l[2] - c[2] * l[1]),
        ];
        let det = DMat3::from_cols(rows[0], rows[1], rows[2]).determinant();
        det.abs() / (rows[0].length() * rows[1].length() * rows[2].length())
    }

    fn well_posed(rng: &mut ChaCha8Rng, gear: bool) -> Problem {
        loop {
            let model = if gear { GEAR } else { random_model(rng) };
            let p = random_problem(rng, model);
            if conditioning(&p) > 1e-4 {
                return p;
            }
        }
    }

    fn mat_max_abs(m: DMat3) -> f64 {
        m.to_cols_array().iter().fold(0.0, |a, e| a.max(e.abs()))
    }

    fn max_point_error(a: &[DVec3; 3], b: &[DVec3; 3]) -> f64 {
        (0..3).map(|i| (a[i] - b[i]).length()).fold(0.0, f64::max)
    }

    /// Every candidate: positive depths, points on the bearings (< 1e-9 rad), model sides
    /// reproduced (1e-9 relative), proper rotation, and the pose maps the model onto the points.
    fn check_candidates(p: &Problem, sols: &P3pSolutions) {
        for s in sols {
            for i in 0..3 {
                assert!(s.depths[i] > 0.0);
                assert!((s.points[i] - p.bearings[i].normalize() * s.depths[i]).length() < 1e-9);
                let q = s.cam_from_model.point(p.model[i]);
                assert!(
                    (q - s.points[i]).length() < 1e-9,
                    "pose off by {:e}",
                    (q - s.points[i]).length()
                );
                let angle = q.cross(p.bearings[i]).length().atan2(q.dot(p.bearings[i]));
                assert!(angle < 1e-9, "reprojection angle {angle:e}");
                let j = (i + 1) % 3;
                let lm = (p.model[i] - p.model[j]).length();
                let lc = (s.points[i] - s.points[j]).length();
                assert!(((lc - lm) / lm).abs() < 1e-9, "side {lc} vs {lm}");
            }
            let r = s.cam_from_model.rotation;
            assert!(mat_max_abs(r.transpose() * r - DMat3::IDENTITY) < 1e-9);
            assert!((r.determinant() - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn random_problems_contain_the_truth() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for n in 0..20_000 {
            let p = well_posed(&mut rng, n % 2 == 0);
            for m in METHODS {
                let sols = m.solve(&p.bearings, &p.model).unwrap();
                check_candidates(&p, &sols);
                let err = sols
                    .iter()
                    .map(|s| max_point_error(&s.points, &p.points))
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    err < 1e-6,
                    "{}: problem {n}: truth missed by {err:e} mm ({} candidates)",
                    m.name(),
                    sols.len()
                );
            }
        }
    }

    #[test]
    fn solvers_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for n in 0..20_000 {
            let p = well_posed(&mut rng, n % 3 == 0);
            let g = grunert(&p.bearings, &p.model).unwrap();
            let l = lambda_twist(&p.bearings, &p.model).unwrap();
            assert_eq!(
                g.len(),
                l.len(),
                "problem {n}: grunert {g:?}\nlambda twist {l:?}"
            );
            for s in &g {
                assert!(
                    l.iter()
                        .any(|o| max_point_error(&o.points, &s.points) < 1e-6),
                    "problem {n}: grunert candidate {s:?} not in lambda twist's {l:?}"
                );
            }
        }
    }

    #[test]
    fn gear_in_front_of_the_camera() {
        // Gear 400 mm ahead, facing the camera, and tilted 20° about its y axis.
        for (r, t) in [
            (DMat3::IDENTITY, DVec3::new(0.0, 0.0, 400.0)),
            (DMat3::from_rotation_y(0.35), DVec3::new(30.0, -50.0, 300.0)),
        ] {
            let points = GEAR.map(|m| r * m + t);
            let p = Problem {
                model: GEAR,
                bearings: points.map(|q| q * 3.0),
                points,
            };
            for m in METHODS {
                let sols = m.solve(&p.bearings, &p.model).unwrap();
                check_candidates(&p, &sols);
                let best = sols
                    .iter()
                    .min_by(|a, b| {
                        max_point_error(&a.points, &points)
                            .total_cmp(&max_point_error(&b.points, &points))
                    })
                    .unwrap();
                assert!(max_point_error(&best.points, &points) < 1e-9);
                assert!(mat_max_abs(best.cam_from_model.rotation - r) < 1e-12);
                assert!((best.cam_from_model.translation_mm - t).length() < 1e-9);
            }
        }
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let b = [
            DVec3::new(0.1, 0.0, 1.0),
            DVec3::new(0.0, 0.2, 1.0),
            DVec3::new(-0.1, -0.1, 1.0),
        ];
        let collinear = [
            DVec3::ZERO,
            DVec3::new(100.0, 0.0, 0.0),
            DVec3::new(250.0, 0.0, 0.0),
        ];
        let coincident = [DVec3::ONE, DVec3::ONE, DVec3::new(0.0, 50.0, 0.0)];
        let parallel = [b[0], b[0] * 7.0, b[2]];
        let anti = [b[0], b[1], -b[1]];
        let nan = [b[0], DVec3::new(f64::NAN, 0.0, 1.0), b[2]];
        let inf = [b[0], b[1], DVec3::new(0.0, f64::INFINITY, 1.0)];
        let zero = [DVec3::ZERO, b[1], b[2]];
        for m in METHODS {
            for model in [collinear, coincident] {
                match m.solve(&b, &model) {
                    Err(P3pError::DegenerateModel { area_mm2 }) => assert!(area_mm2 < 1e-6),
                    other => panic!("{other:?}"),
                }
            }
            let nan_model = [GEAR[0], DVec3::NAN, GEAR[2]];
            assert!(matches!(
                m.solve(&b, &nan_model),
                Err(P3pError::DegenerateModel { .. })
            ));
            for bearings in [parallel, anti, nan, inf, zero] {
                assert_eq!(m.solve(&bearings, &GEAR), Err(P3pError::DegenerateBearings));
            }
        }
        let e = P3pError::DegenerateModel { area_mm2: 0.0 };
        assert!(e.to_string().contains("collinear"));
    }

    #[test]
    fn bearing_scale_is_irrelevant() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let p = well_posed(&mut rng, true);
        for m in METHODS {
            let a = m.solve(&p.bearings, &p.model).unwrap();
            for k in [1e-150, 1e-3, 1e3, 1e150] {
                let b = m.solve(&p.bearings.map(|v| v * k), &p.model).unwrap();
                assert_eq!(a.len(), b.len());
                for x in &a {
                    assert!(
                        b.iter()
                            .any(|y| max_point_error(&x.points, &y.points) < 1e-9)
                    );
                }
            }
        }
    }

    #[test]
    fn align_triangle_is_exact() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..100 {
            let model = random_model(&mut rng);
            let r = random_rotation(&mut rng);
            let t = DVec3::new(rng.random_range(-1e3..1e3), 0.0, rng.random_range(0.0..1e3));
            let cam = model.map(|m| r * m + t);
            let a = align_triangle(&model, &cam).unwrap();
            assert!(mat_max_abs(a.rotation - r) < 1e-12);
            assert!((a.translation_mm - t).length() < 1e-9);
        }
        assert!(align_triangle(&[DVec3::ZERO; 3], &GEAR).is_none());
    }

    #[test]
    fn cubic_root_picks_the_best_separated_root() {
        for a in [1.0, -2.5, 1e-6, 3e5] {
            // (x - 1)(x - 2)(x - 10): largest |h'| at 10.
            assert!((cubic_root(a, -13.0 * a, 32.0 * a, -20.0 * a) - 10.0).abs() < 1e-12);
            // (x + 7)(x - 1)(x - 1.5): at -7.
            assert!((cubic_root(a, 4.5 * a, -16.0 * a, 10.5 * a) + 7.0).abs() < 1e-12);
            // One real root: (x - 3)(x² + 1).
            assert!((cubic_root(a, -3.0 * a, a, -3.0 * a) - 3.0).abs() < 1e-12);
            assert_eq!(cubic_root(a, 0.0, 0.0, 0.0), 0.0);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..100_000 {
            let x = rng.random_range(-1.0..1.0) * 10f64.powf(rng.random_range(-300.0..300.0));
            let rel = ((cbrt(x) - x.cbrt()) / x.cbrt()).abs();
            assert!(rel < 1e-14 || x == 0.0, "cbrt({x:e}) off by {rel:e}");
        }
    }

    #[test]
    fn method_names_and_serde() {
        assert_eq!(P3pMethod::default(), P3pMethod::LambdaTwist);
        for m in METHODS {
            let json = serde_json::to_string(&m).unwrap();
            assert_eq!(json, format!("\"{}\"", m.name()));
            assert_eq!(serde_json::from_str::<P3pMethod>(&json).unwrap(), m);
        }
    }

    fn finite_f64() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -1e3..1e3f64,
            1 => proptest::num::f64::NORMAL | proptest::num::f64::ZERO | proptest::num::f64::SUBNORMAL,
            1 => Just(0.0),
        ]
    }

    fn vec3() -> impl Strategy<Value = DVec3> {
        (finite_f64(), finite_f64(), finite_f64()).prop_map(|(x, y, z)| DVec3::new(x, y, z))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2048))]
        #[test]
        fn finite_inputs_never_panic_or_nan(
            b in proptest::array::uniform3(vec3()),
            m in proptest::array::uniform3(vec3()),
        ) {
            for method in METHODS {
                match method.solve(&b, &m) {
                    Ok(sols) => {
                        prop_assert!(sols.len() <= 4);
                        for s in &sols {
                            prop_assert!(s.points.iter().all(|p| p.is_finite()));
                            prop_assert!(s.depths.iter().all(|d| d.is_finite() && *d > 0.0));
                            prop_assert!(s.cam_from_model.is_finite());
                        }
                    }
                    Err(P3pError::DegenerateBearings | P3pError::DegenerateModel { .. }) => {}
                }
            }
        }
    }
}
