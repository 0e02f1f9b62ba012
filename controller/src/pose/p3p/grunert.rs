//! Grunert's distance solution, the paper's P3P (III-A1, eq. 1-2): see [`grunert`].

use super::*;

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
