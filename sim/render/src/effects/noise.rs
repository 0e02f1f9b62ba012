//! Counter-based Gaussian pixel noise: sample n of a frame's noise field is a pure
//! function of (seed, n), so a frame's noise can be drawn in any order, in parallel, or
//! for any region alone, with the same values.
//!
//! # The field
//!
//! Sample n (pixel i's channel c is n = 3i + c, the order the sequential generator this
//! replaced drew them in) is
//!
//! ```text
//! key = SplitMix64(seed)
//! H   = mix64(key + ⌊n/2⌋·γ)          SplitMix64's output function, γ = 0x9e3779b97f4a7c15
//! h   = the low (n even) or high (n odd) 32 bits of H
//! z   = Φ⁻¹(p),  p = (2h + 1) / 2^33   the midpoint of h's 2^-32 slice of (0, 1)
//! ```
//!
//! that is, SplitMix64 indexed by its counter instead of stepped (a Weyl sequence through
//! a bijective 64-bit mix that passes BigCrush), through the inverse normal CDF. Two
//! seeds' keys differ by a pseudo-random 64-bit offset, so their fields are unrelated
//! (they would overlap only if the offsets of two frames fell within 2^21 counters of
//! each other: probability 2^-42).
//!
//! Φ⁻¹ is Wichura's single-precision PPND7 (Applied Statistics algorithm AS 241, 1988;
//! relative error 1.2e-7), evaluated in f32: for |p − ½| ≤ 0.425 (85 % of samples) its
//! central rational in 0.180625 − (p − ½)², with p taken to h's top 23 bits
//! (p = (2k + 1)/2^24, k = h >> 9, exact in f32); in the tails its rational in
//! √(−ln p) − 1.6, from all 32 bits.
//! The logarithm is Cephes' `logf` polynomial evaluated here, not libm's: every step is an
//! IEEE add, multiply, divide, square root (correctly rounded, IEEE 754) or integer
//! operation, so the field is the same bit for bit on every platform and build. The
//! central values are computed for a whole block in one branch-free loop the compiler
//! vectorises; the tail samples, listed without branches after hashing, are gathered,
//! computed in a second such loop and put back.
//!
//! # Statistics
//!
//! The values agree with the exact Φ⁻¹(p) to 1e-6 (tested against Python's
//! `statistics.NormalDist().inv_cdf`); the distribution is the normal quantised to 2^23
//! equiprobable levels in the middle and 2^-32-probability slices in the tails, and
//! **truncated at |z| = 6.338** (p's extreme midpoints, 2^-33 from 0 and 1): the normal
//! exceeds that with probability 2.3e-10, one sample in a thousand 1280 × 1024 frames,
//! which then lies at 6.34σ instead of beyond. The tests below check the mean, σ, a χ² and
//! a Kolmogorov-Smirnov test against the normal on 2^21 samples, correlations between
//! neighbouring samples, channels, rows and seeds, and the values at reference points.

// The coefficients are written as published (Cephes, Wichura), some with more digits
// than an f32 holds: the compiler rounds each to its nearest f32, as the authors' own
// single-precision code does.
#![allow(clippy::excessive_precision)]

/// SplitMix64's increment (the golden ratio, 2^64/φ).
const GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64's output function (Steele, Lea, Flood 2014; Stafford's Mix13), a bijection.
#[inline(always)]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The natural logarithm of a positive normal f32, from IEEE operations only (Cephes'
/// `logf`: y = m·2^e with m in [√½, √2), a degree-9 polynomial in m − 1; about 1 ulp).
#[inline(always)]
fn ln(y: f32) -> f32 {
    let bits = y.to_bits();
    // y = m · 2^e with m in [0.5, 1).
    let e = ((bits >> 23) & 0xff) as i32 - 126;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f00_0000);
    let small = m < std::f32::consts::FRAC_1_SQRT_2;
    let e = e - i32::from(small);
    let x = if small { m + m - 1.0 } else { m - 1.0 };
    let z = x * x;
    let mut p = 7.037_683_6e-2_f32;
    p = p * x - 1.151_461_0e-1;
    p = p * x + 1.167_699_9e-1;
    p = p * x - 1.242_014_1e-1;
    p = p * x + 1.424_932_3e-1;
    p = p * x - 1.666_805_8e-1;
    p = p * x + 2.000_071_5e-1;
    p = p * x - 2.499_999_4e-1;
    p = p * x + 3.333_333_1e-1;
    let ef = e as f32;
    let mut r = x * z * p;
    r += -2.121_944_4e-4 * ef;
    r += -0.5 * z;
    r += x;
    r + 0.693_359_375 * ef
}

/// A sample is central when |2k + 1 − 2^23| (k = h >> 9) is at most this: |p − ½| ≤ 0.425
/// (0.425 · 2^24 = 7 130 316.8).
const CENTRAL_D: u32 = 7_130_316;

/// The central samples' k = h >> 9 are those of `CENTRAL_K_LO..=CENTRAL_K_HI`: 2k + 1 ≥
/// 2^23 − D and 2k + 1 ≤ 2^23 + D, D = [`CENTRAL_D`] (both sides odd against even D).
const CENTRAL_K_LO: u32 = ((1 << 23) - CENTRAL_D) / 2;
const CENTRAL_K_HI: u32 = ((1 << 23) + CENTRAL_D - 1) / 2;

/// Whether `h` is a tail sample (|p − ½| > 0.425): its k outside the central range, in one
/// wrapping subtraction and one comparison on h itself (the central h are
/// `CENTRAL_K_LO << 9 ..= CENTRAL_K_HI << 9 | 511`).
#[inline(always)]
fn is_tail(h: u32) -> bool {
    h.wrapping_sub(CENTRAL_K_LO << 9) > TAIL_RANGE
}

/// The central h less the lowest of them: `0..=TAIL_RANGE` ([`is_tail`]).
const TAIL_RANGE: u32 = (CENTRAL_K_HI - CENTRAL_K_LO) << 9 | 511;

/// Wichura's central rational at p = (2k + 1)/2^24, k = h >> 9 (meaningful when `h` is
/// not a tail sample): q = p − ½ exactly, r = 0.180625 − q², every coefficient positive
/// (no cancellation in f32).
#[inline(always)]
fn central(h: u32) -> f32 {
    let q = (((h >> 9) * 2 + 1) as i32 - (1 << 23)) as f32 * (1.0 / 16_777_216.0);
    let r = 0.180_625 - q * q;
    let num = ((59.109_375 * r + 159.291_13) * r + 50.434_27) * r + 3.387_132_7;
    let den = ((67.187_564 * r + 78.757_76) * r + 17.895_17) * r + 1.0;
    q * num / den
}

/// Wichura's tail rational at p = (2h + 1)/2^33 (for a tail sample): r = √(−ln p) − 1.6
/// (r stays below Wichura's far-tail switch at 5: p ≥ 2^-33 gives √(−ln p) ≤ 4.79).
#[inline(always)]
fn tail(h: u32) -> f32 {
    // The lower tail's h, or the upper tail's mirror image !h (1 − p = (2·!h + 1)/2^33).
    let upper = h >= 1 << 31;
    let t = if upper { !h } else { h };
    // 2t + 1 < 2^30 for every tail sample (`TAIL_T_MAX`): an i32, converted as exactly
    // as a wider integer would be, and in a vector lane.
    let p = (t * 2 + 1) as i32 as f32 * (1.0 / 8_589_934_592.0);
    let r = (-ln(p)).sqrt() - 1.6;
    let num = ((0.170_238_21 * r + 1.306_728_5) * r + 2.756_815_4) * r + 1.423_437_3;
    let den = (0.120_211_33 * r + 0.737_001_64) * r + 1.0;
    let z = num / den;
    if upper { z } else { -z }
}

/// The largest t = min(h, !h) of a tail sample: the lower tail's h lie below the central
/// range. 2t + 1 is then below 2^30, so [`tail`] converts it as an i32.
const TAIL_T_MAX: u32 = (CENTRAL_K_LO << 9) - 1;
const _: () = assert!(TAIL_T_MAX < 1 << 29);

/// The standard normal value of 32 uniform bits.
#[inline(always)]
fn normal_from_bits(h: u32) -> f32 {
    if is_tail(h) { tail(h) } else { central(h) }
}

/// `tails[..n]` = the indices of `h`'s tail samples ([`is_tail`]), in order, and
/// `th[..n]` their bits; returns n. Both hold 8 more entries than `h` has samples (the
/// vector path stores 8 at a time).
#[inline]
fn tail_indices(h: &[u32], tails: &mut [u32; BLOCK + 8], th: &mut [u32; BLOCK + 8]) -> usize {
    debug_assert!(h.len() <= BLOCK);
    let mut n = 0;
    // Eight samples at a time (AVX2): their tail tests as a mask, and the indices and bits
    // of the tails among them packed to the front by one permutation from a table of the
    // 256 masks, stored whole at `n` (the entries past the tails are overwritten next).
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    let done = {
        use safe_arch::{
            add_i32_m256i, bitxor_m256i, cast_to_m256_from_m256i, cmp_gt_mask_i32_m256i, m256i,
            move_mask_m256, shuffle_av_i32_all_m256i, sub_i32_m256i,
        };
        // is_tail's unsigned comparison as a signed one: both sides' top bit flipped.
        let lo = m256i::from([(CENTRAL_K_LO << 9) as i32; 8]);
        let flip = m256i::from([i32::MIN; 8]);
        let range = m256i::from([(TAIL_RANGE ^ 1 << 31) as i32; 8]);
        let eight = m256i::from([8; 8]);
        let mut index = m256i::from([0, 1, 2, 3, 4, 5, 6, 7]);
        let (groups, _) = h.as_chunks::<8>();
        for g in groups {
            let v = m256i::from(g.map(|x| x as i32));
            let tail = cmp_gt_mask_i32_m256i(bitxor_m256i(sub_i32_m256i(v, lo), flip), range);
            let mask = move_mask_m256(cast_to_m256_from_m256i(tail)) as usize & 0xff;
            let order = m256i::from(PACK[mask]);
            if let Some(dst) = tails[n..].first_chunk_mut::<8>() {
                *dst = <[i32; 8]>::from(shuffle_av_i32_all_m256i(index, order)).map(|x| x as u32);
            }
            if let Some(dst) = th[n..].first_chunk_mut::<8>() {
                *dst = <[i32; 8]>::from(shuffle_av_i32_all_m256i(v, order)).map(|x| x as u32);
            }
            n += mask.count_ones() as usize;
            index = add_i32_m256i(index, eight);
        }
        8 * groups.len()
    };
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    let done = 0;
    // The rest branch-free: always write, count only tails (the count never passes the
    // index written, so the mask changes nothing; it spares the bounds check).
    for (i, &hv) in h.iter().enumerate().skip(done) {
        tails[n & (BLOCK - 1)] = i as u32;
        th[n & (BLOCK - 1)] = hv;
        n += usize::from(is_tail(hv));
    }
    n
}

/// `PACK[m]`: the lanes whose bit is set in `m`, in order, then the others (any order).
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
const PACK: [[i32; 8]; 256] = {
    let mut table = [[0i32; 8]; 256];
    let mut m = 0;
    while m < 256 {
        let mut k = 0;
        let mut lane = 0i32;
        while lane < 8 {
            if m >> lane & 1 == 1 {
                table[m][k] = lane;
                k += 1;
            }
            lane += 1;
        }
        m += 1;
    }
    table
};

/// Samples drawn together by [`NoiseField::fill`].
const BLOCK: usize = 1024;

/// The working memory of [`NoiseField::fill_with`]: a block's pair hashes, its samples'
/// bits and its tail samples. Each call writes every entry it reads, so what a call leaves
/// in it never reaches another call's samples.
#[derive(Debug, Clone)]
pub struct NoiseScratch {
    pairs: [u64; BLOCK / 2],
    h: [u32; BLOCK],
    tails: [u32; BLOCK + 8],
    th: [u32; BLOCK + 8],
    tz: [f32; BLOCK],
}

impl Default for NoiseScratch {
    fn default() -> Self {
        Self {
            pairs: [0; BLOCK / 2],
            h: [0; BLOCK],
            tails: [0; BLOCK + 8],
            th: [0; BLOCK + 8],
            tz: [0.0; BLOCK],
        }
    }
}

/// One frame's noise field: standard normal samples indexed by a counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NoiseField {
    key: u64,
}

/// The largest magnitude a sample takes (p's extreme midpoints): the truncation.
pub const MAX_ABS: f32 = 6.338;

impl NoiseField {
    /// The field of `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            key: mix64(seed.wrapping_add(GAMMA)),
        }
    }

    /// The 64 bits of samples 2j and 2j + 1.
    #[inline(always)]
    fn pair(&self, j: u64) -> u64 {
        mix64(self.key.wrapping_add(j.wrapping_mul(GAMMA)))
    }

    /// The 32 uniform bits of sample `n`.
    #[inline(always)]
    fn bits(&self, n: u32) -> u32 {
        (self.pair(u64::from(n >> 1)) >> (32 * (n & 1))) as u32
    }

    /// Sample `n`: a standard normal value.
    pub fn at(&self, n: u32) -> f32 {
        normal_from_bits(self.bits(n))
    }

    /// `out[j]` = sample `first + j` ([`Self::at`], counters wrapping at 2^32), in blocks:
    /// the hashes and the list of tail samples, the central values of the whole block
    /// (vectorised), then the tails.
    pub fn fill(&self, first: u32, out: &mut [f32]) {
        self.fill_with(first, out, &mut NoiseScratch::default());
    }

    /// [`Self::fill`] with the caller's working memory, kept from call to call: a call
    /// then zeroes none (20 kB, as much memory as 5 100 samples fill).
    pub fn fill_with(&self, first: u32, out: &mut [f32], scratch: &mut NoiseScratch) {
        let mut out = out;
        let mut first = first;
        if first % 2 == 1 && !out.is_empty() {
            out[0] = self.at(first);
            out = &mut out[1..];
            first = first.wrapping_add(1);
        }
        let NoiseScratch {
            pairs,
            h,
            tails,
            th,
            tz,
        } = scratch;
        for (b, block) in out.chunks_mut(BLOCK).enumerate() {
            let start = first.wrapping_add((b * BLOCK) as u32);
            let h = &mut h[..block.len()];
            // The hashes of the block's pairs, then split into samples: two loops the
            // compiler vectorises (no list is written beside them).
            let pairs = &mut pairs[..block.len().div_ceil(2)];
            let j0 = u64::from(start >> 1);
            for (i, v) in pairs.iter_mut().enumerate() {
                *v = self.pair(j0.wrapping_add(i as u64));
            }
            for (s, &v) in h.chunks_exact_mut(2).zip(pairs.iter()) {
                s[0] = v as u32;
                s[1] = (v >> 32) as u32;
            }
            if block.len() % 2 == 1 {
                h[block.len() - 1] = pairs[block.len() / 2] as u32;
            }
            let n_tails = tail_indices(h, tails, th);
            for (z, &hv) in block.iter_mut().zip(h.iter()) {
                *z = central(hv);
            }
            // The tails (15 % of samples), packed, computed in one vectorised loop and
            // put back.
            for (z, &hv) in tz[..n_tails].iter_mut().zip(&th[..n_tails]) {
                *z = tail(hv);
            }
            for (&t, &z) in tails[..n_tails].iter().zip(&tz[..n_tails]) {
                block[t as usize] = z;
            }
        }
    }
}

/// The sample index of pixel `pixel`'s (row-major) channel `channel` (0..3).
#[inline]
pub fn sample_index(pixel: usize, channel: usize) -> u32 {
    (3 * pixel + channel) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FNV-1a of the bit patterns of seed 1's first 4096 samples.
    const CHECKSUM_SEED1: u64 = 0x66ff_a829_44c5_c5fc;

    /// 2^21 samples of seed `seed`.
    fn samples(seed: u64) -> Vec<f32> {
        let mut v = vec![0.0; 1 << 21];
        NoiseField::new(seed).fill(0, &mut v);
        v
    }

    fn mean_sd(v: &[f32]) -> (f64, f64) {
        let n = v.len() as f64;
        let mean = v.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
        let var = v
            .iter()
            .map(|&x| (f64::from(x) - mean).powi(2))
            .sum::<f64>()
            / n;
        (mean, var.sqrt())
    }

    /// Pearson's r of the pairs.
    fn corr(a: &[f32], b: &[f32]) -> f64 {
        let (ma, sa) = mean_sd(a);
        let (mb, sb) = mean_sd(b);
        let c = a
            .iter()
            .zip(b)
            .map(|(&x, &y)| (f64::from(x) - ma) * (f64::from(y) - mb))
            .sum::<f64>()
            / a.len() as f64;
        c / (sa * sb)
    }

    /// Φ(x) to 1.2e-7 (Numerical Recipes' erfc Chebyshev fit), for the tests only.
    fn phi(x: f64) -> f64 {
        let z = x.abs() / std::f64::consts::SQRT_2;
        let t = 1.0 / (1.0 + 0.5 * z);
        let erfc = t
            * (-z * z - 1.265_512_23
                + t * (1.000_023_68
                    + t * (0.374_091_96
                        + t * (0.096_784_18
                            + t * (-0.186_288_06
                                + t * (0.278_868_07
                                    + t * (-1.135_203_98
                                        + t * (1.488_515_87
                                            + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
                .exp();
        if x >= 0.0 {
            1.0 - 0.5 * erfc
        } else {
            0.5 * erfc
        }
    }

    #[test]
    fn the_tail_test_on_h_is_the_test_on_p_for_every_k() {
        // |2k + 1 − 2^23| > D, the definition, against the range test on h, for every k
        // and the lowest and highest h of each.
        for k in 0..1u32 << 23 {
            let d = (k * 2 + 1) as i32 - (1 << 23);
            let tail = d.unsigned_abs() > CENTRAL_D;
            assert_eq!(is_tail(k << 9), tail, "k {k}");
            assert_eq!(is_tail(k << 9 | 511), tail, "k {k}");
        }
    }

    #[test]
    fn the_test_cdf_matches_reference_values() {
        // Python's statistics.NormalDist().cdf.
        for (x, p) in [
            (0.5, 0.691_462_461_274_013_1),
            (1.0, 0.841_344_746_068_542_9),
            (2.0, 0.977_249_868_051_820_8),
            (3.0, 0.998_650_101_968_369_9),
            (4.0, 0.999_968_328_758_166_9),
        ] {
            assert!((phi(x) - p).abs() < 2e-7, "Φ({x}) = {} not {p}", phi(x));
            assert!((phi(-x) - (1.0 - p)).abs() < 2e-7);
        }
    }

    #[test]
    fn ln_is_within_two_ulp_of_the_exact_logarithm() {
        // Every 97th f32 from 2^-24 to 4 (the noise uses 2^-24..1).
        let (lo, hi) = ((2.0f32).powi(-24).to_bits(), 4.0f32.to_bits());
        for b in (lo..=hi).step_by(97) {
            let y = f32::from_bits(b);
            let exact = f64::from(y).ln();
            let err = (f64::from(ln(y)) - exact).abs();
            assert!(
                err <= 2.0 * f64::from(f32::EPSILON) * exact.abs(),
                "ln({y:e}) = {} not {exact}",
                ln(y)
            );
        }
        assert_eq!(ln(1.0), 0.0);
    }

    #[test]
    fn values_match_the_exact_quantiles() {
        // (h, Φ⁻¹(p̃)) with p̃ the central (2k + 1)/2^24 or the tail's (2h + 1)/2^33,
        // from Python's statistics.NormalDist().inv_cdf.
        for (h, z) in [
            (0x0000_0000u32, -6.337_957_754_553_789),
            (0x0000_0001, -6.166_429_517_819_749),
            (0x0000_01ff, -5.166_760_816_683_245_5),
            (0x0000_0200, -5.166_395_595_062_609_5),
            (0x0000_03e8, -5.039_851_125_968_711),
            (0x075b_cd15, -1.899_573_995_506_065),
            (0x0ccc_c000, -1.644_861_023_305_199),
            (0x0ccc_cfff, -1.644_851_778_723_667_4),
            (0x1333_3000, -1.439_532_817_539_169),
            (0x1333_33ff, -1.439_531_134_905_485_6),
            (0x1333_3400, -1.439_530_713_014_101_7),
            (0x4000_0000, -0.674_489_562_628_318_3),
            (0x7fff_ffff, -1.494_066_878_933_316_7e-7),
            (0x8000_0000, 1.494_066_878_933_316_7e-7),
            (0xa000_0000, 0.318_639_521_151_595_94),
            (0xeccc_cbff, 1.439_530_713_014_101_7),
            (0xeccc_cc00, 1.439_531_134_905_485_6),
            (0xeccc_cfff, 1.439_532_817_539_169),
            (0xf333_3fff, 1.644_861_023_305_199),
            (0xffff_fffe, 6.166_429_517_819_749),
            (0xffff_ffff, 6.337_957_754_553_789),
        ] {
            let v = f64::from(normal_from_bits(h));
            assert!(
                (v - z).abs() < 1e-6 * z.abs().max(1.0),
                "h {h:#x}: {v} not {z}"
            );
            // Symmetric bit for bit: !h is the mirror image.
            assert_eq!(normal_from_bits(!h), -normal_from_bits(h), "h {h:#x}");
        }
        assert!(normal_from_bits(0).abs() <= MAX_ABS);
        assert!(normal_from_bits(u32::MAX) <= MAX_ABS);
    }

    #[test]
    fn tails_are_where_the_central_rational_stops() {
        // Just inside: central; just outside: tail; both sides agree to 1e-6 there.
        let k_lo = (((1u32 << 23) - CENTRAL_D) / 2) << 9;
        assert!(!is_tail(k_lo) && is_tail(k_lo - 1), "{k_lo:#x}");
        assert!(!is_tail(!k_lo) && is_tail(!(k_lo - 1)));
        assert!((central(k_lo) - tail(k_lo - 1)).abs() < 1e-6);
        assert!((central(!k_lo) - tail(!(k_lo - 1))).abs() < 1e-6);
        // Every 4099th h: the vectorised block path equals the scalar one.
        let f = NoiseField::new(9);
        let mut v = vec![0.0; 50_001];
        f.fill(3, &mut v);
        for (j, &z) in v.iter().enumerate().step_by(7) {
            assert_eq!(z, f.at(3 + j as u32), "sample {}", 3 + j);
        }
    }

    #[test]
    fn tail_indices_are_the_tail_samples_in_order() {
        // Blocks of every length up to 40 and whole blocks, of the bits at both edges of
        // the central range, the wrap and the extremes, and of hashes.
        let lo = CENTRAL_K_LO << 9;
        let hi = CENTRAL_K_HI << 9 | 511;
        let edges = [
            0,
            1,
            lo - 1,
            lo,
            lo + 1,
            hi - 1,
            hi,
            hi + 1,
            1 << 31,
            u32::MAX,
        ];
        let f = NoiseField::new(5);
        let mut tails = [0; BLOCK + 8];
        let mut th = [0; BLOCK + 8];
        for len in (0..=40).chain([BLOCK - 1, BLOCK]) {
            for round in 0..50u32 {
                let h: Vec<u32> = (0..len as u32)
                    .map(|i| {
                        let b = f.bits(round * 5_000 + i);
                        if b.is_multiple_of(3) {
                            edges[b as usize % edges.len()]
                        } else {
                            b
                        }
                    })
                    .collect();
                let n = tail_indices(&h, &mut tails, &mut th);
                let want: Vec<u32> = (0..len as u32)
                    .filter(|&i| is_tail(h[i as usize]))
                    .collect();
                assert_eq!(&tails[..n], &want[..], "length {len}, round {round}");
                let bits: Vec<u32> = want.iter().map(|&i| h[i as usize]).collect();
                assert_eq!(&th[..n], &bits[..], "length {len}, round {round}");
            }
        }
    }

    #[test]
    fn the_field_is_a_pure_function_of_seed_and_counter() {
        let f = NoiseField::new(42);
        let mut whole = vec![0.0; 10_000];
        f.fill(0, &mut whole);
        // Any sub-range, in any order, gives the same values.
        let mut part = vec![0.0; 1000];
        f.fill(7_000, &mut part);
        assert_eq!(&whole[7_000..8_000], &part[..]);
        assert_eq!(f.at(1234), whole[1234]);
        assert_eq!(NoiseField::new(42), f);
        assert_eq!(sample_index(5, 2), 17);
        // The same bits on every platform and build: a checksum of the first 4096 values
        // of seed 1 (FNV-1a over their bit patterns).
        let mut v = vec![0.0f32; 4096];
        NoiseField::new(1).fill(0, &mut v);
        let fnv = v.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, x| {
            (h ^ u64::from(x.to_bits())).wrapping_mul(0x100_0000_01b3)
        });
        assert_eq!(fnv, CHECKSUM_SEED1, "{fnv:#x}");
    }

    #[test]
    fn mean_and_sigma_are_those_of_a_standard_normal() {
        let v = samples(1);
        let n = v.len() as f64;
        let (mean, sd) = mean_sd(&v);
        // 5 standard errors: 1/√n for the mean, 1/√(2n) for σ.
        assert!(mean.abs() < 5.0 / n.sqrt(), "mean {mean}");
        assert!((sd - 1.0).abs() < 5.0 / (2.0 * n).sqrt(), "σ {sd}");
        let max = v.iter().fold(0.0f32, |m, x| m.max(x.abs()));
        assert!(max <= MAX_ABS && max > 4.5, "max |z| {max}");
    }

    #[test]
    fn chi_square_and_kolmogorov_smirnov_accept_the_normal() {
        let mut v = samples(7);
        let n = v.len() as f64;
        // χ² over 40 equal-width bins on [-5, 5] plus the two tails.
        let edges: Vec<f64> = (0..=40).map(|i| -5.0 + 0.25 * f64::from(i)).collect();
        let mut counts = vec![0u64; edges.len() + 1];
        for &x in &v {
            let k = edges.partition_point(|&e| e <= f64::from(x));
            counts[k] += 1;
        }
        let mut chi2 = 0.0;
        for (k, &c) in counts.iter().enumerate() {
            let lo = if k == 0 { 0.0 } else { phi(edges[k - 1]) };
            let hi = if k == edges.len() { 1.0 } else { phi(edges[k]) };
            let e = n * (hi - lo);
            chi2 += (c as f64 - e).powi(2) / e;
        }
        // 41 degrees of freedom: the 0.1 % critical value is 74.7.
        assert!(chi2 < 74.7, "χ² {chi2} with 41 dof: {counts:?}");
        // Kolmogorov-Smirnov: D below the 0.1 % critical value 1.95/√n.
        v.sort_by(f32::total_cmp);
        let d = v
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let f = phi(f64::from(x));
                (f - i as f64 / n).abs().max(((i + 1) as f64 / n - f).abs())
            })
            .fold(0.0, f64::max);
        assert!(d < 1.95 / n.sqrt(), "KS D {d}");
    }

    #[test]
    fn neighbours_channels_rows_and_seeds_are_uncorrelated() {
        let v = samples(3);
        let n = v.len() - 3 * 1280;
        let bound = 5.0 / (n as f64).sqrt();
        // The next sample (the next channel, or the next pixel's first), the same channel
        // of the next pixel, of the pixel below in a 1280-wide frame, and the squares (a
        // dependence in magnitude).
        for lag in [1usize, 2, 3, 3 * 1280] {
            let r = corr(&v[..n], &v[lag..lag + n]);
            assert!(r.abs() < bound, "lag {lag}: r = {r}");
            let sq = |s: &[f32]| s.iter().map(|x| x * x).collect::<Vec<f32>>();
            let r2 = corr(&sq(&v[..n]), &sq(&v[lag..lag + n]));
            assert!(r2.abs() < bound, "lag {lag}, squares: r = {r2}");
        }
        // Channels of one pixel.
        let ch = |c: usize| v.chunks_exact(3).map(|p| p[c]).collect::<Vec<f32>>();
        for (a, b) in [(0, 1), (1, 2), (0, 2)] {
            let r = corr(&ch(a), &ch(b));
            assert!(
                r.abs() < 5.0 / ((v.len() / 3) as f64).sqrt(),
                "channels {a}, {b}: {r}"
            );
        }
        // Neighbouring seeds (frames are seeded k, k + 1, ...) give unrelated fields.
        for s in [4u64, 1 << 32 | 3, u64::MAX] {
            let w = samples(s);
            let r = corr(&v, &w);
            assert!(
                r.abs() < 5.0 / (v.len() as f64).sqrt(),
                "seeds 3, {s}: r = {r}"
            );
            let same = v.iter().zip(&w).filter(|(a, b)| a == b).count();
            assert!(same < 20, "seeds 3, {s}: {same} equal samples");
        }
    }
}
