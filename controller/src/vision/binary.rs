//! The paper's first image-processing steps (III-B, Fig. 9), written for speed: RGB to grey
//! on a decimated grid, morphological closing (which removes dark specks smaller than the
//! structuring element), binarization (Otsu or a fixed level) and edge extraction on the
//! binary image. Working on a grid `downsample` times coarser makes the whole-frame steps
//! cost a few hundred microseconds; [`super::tires`] then measures each tire at full
//! resolution inside its own box.

use super::frame::Frame;

/// A grey image on the decimated grid. Pixel (i, j) covers full-resolution pixels
/// `[i·s, (i+1)·s) × [j·s, (j+1)·s)`.
#[derive(Debug, Clone, Default)]
pub struct Grid {
    /// Width, grid cells.
    pub width: usize,
    /// Height, grid cells.
    pub height: usize,
    /// Cell size in full-resolution pixels.
    pub scale: usize,
    /// Row-major values.
    pub data: Vec<u8>,
}

impl Grid {
    /// Value at (x, y).
    #[inline(always)]
    pub fn at(&self, x: usize, y: usize) -> u8 {
        self.data[y * self.width + x]
    }
}

/// Grey levels of `frame` on a grid of cells `scale` pixels wide: each cell's value is the
/// mean of two samples on the cell's middle row, at a quarter and three quarters of its
/// width (one sample when `scale` is 1). Reading one row in `scale` keeps this step within
/// the memory bandwidth budget of a 1280×1024 frame. Reuses `out`'s allocation.
pub fn decimate_gray(frame: &Frame<'_>, scale: usize, out: &mut Grid) {
    let scale = scale.max(1);
    let w = frame.width() as usize / scale;
    let h = frame.height() as usize / scale;
    out.width = w;
    out.height = h;
    out.scale = scale;
    out.data.clear();
    out.data.resize(w * h, 0);
    let stride = frame.width() as usize * frame.format().channels();
    let data = frame.data();
    match frame.format().channels() {
        1 => decimate_cells::<1>(data, stride, scale, w, &mut out.data),
        3 => decimate_cells::<3>(data, stride, scale, w, &mut out.data),
        _ => decimate_cells::<4>(data, stride, scale, w, &mut out.data),
    }
}

/// [`decimate_gray`]'s cells for `C` channels a pixel: one output row per `w` values of
/// `out`, each cell read as two pixels of its middle row (at scale 1 both are the pixel
/// itself, and (2·l + 256) >> 9 is its rounded grey (l + 128) >> 8).
fn decimate_cells<const C: usize>(
    data: &[u8],
    stride: usize,
    scale: usize,
    w: usize,
    out: &mut [u8],
) {
    // The default 4-pixel cells as fixed-size chunks: a loop the compiler vectorises.
    if scale == 4 {
        match C {
            1 => return decimate_fixed::<1, 4>(data, stride, w, out),
            3 => return decimate_fixed::<3, 12>(data, stride, w, out),
            4 => return decimate_rgba4(data, stride, w, out),
            _ => {}
        }
    }
    let (o1, o2, mid) = ((scale / 4) * C, ((3 * scale) / 4) * C, scale / 2);
    for (j, o) in out.chunks_exact_mut(w.max(1)).enumerate() {
        let start = (j * scale + mid) * stride;
        let row = &data[start..start + w * scale * C];
        for (cell, v) in row.chunks_exact(scale * C).zip(o.iter_mut()) {
            let sum = cell_luma::<C>(&cell[o1..o1 + C]) + cell_luma::<C>(&cell[o2..o2 + C]);
            *v = ((sum + 256) >> 9) as u8;
        }
    }
}

/// [`decimate_cells`] for cells of `N` bytes (`N / C` pixels) known at compile time.
fn decimate_fixed<const C: usize, const N: usize>(
    data: &[u8],
    stride: usize,
    w: usize,
    out: &mut [u8],
) {
    let scale = N / C;
    let (o1, o2, mid) = ((scale / 4) * C, ((3 * scale) / 4) * C, scale / 2);
    for (j, o) in out.chunks_exact_mut(w.max(1)).enumerate() {
        let start = (j * scale + mid) * stride;
        let cells = data[start..start + w * N].as_chunks::<N>().0;
        for (cell, v) in cells.iter().zip(o.iter_mut()) {
            let sum = cell_luma::<C>(&cell[o1..o1 + C]) + cell_luma::<C>(&cell[o2..o2 + C]);
            *v = ((sum + 256) >> 9) as u8;
        }
    }
}

/// [`decimate_cells`] for RGBA pixels in cells of 4: each cell's pixels 1 and 3 taken as
/// 32-bit words and their channels by shifts (loads the compiler turns into vector
/// shuffles, where byte gathers stayed a byte at a time).
fn decimate_rgba4(data: &[u8], stride: usize, w: usize, out: &mut [u8]) {
    let word = |p: &[u8]| u32::from_le_bytes([p[0], p[1], p[2], p[3]]);
    let luma = |p: u32| 77 * (p & 0xff) + 150 * ((p >> 8) & 0xff) + 29 * ((p >> 16) & 0xff);
    for (j, o) in out.chunks_exact_mut(w.max(1)).enumerate() {
        let start = (j * 4 + 2) * stride;
        let cells = data[start..start + w * 16].as_chunks::<16>().0;
        for (cell, v) in cells.iter().zip(o.iter_mut()) {
            let sum = luma(word(&cell[4..8])) + luma(word(&cell[12..16]));
            *v = ((sum + 256) >> 9) as u8;
        }
    }
}

/// 256 × the grey of one pixel of `C` channels (BT.601 weights in 8-bit fixed point).
#[inline(always)]
fn cell_luma<const C: usize>(p: &[u8]) -> u32 {
    if C == 1 {
        256 * p[0] as u32
    } else {
        77 * p[0] as u32 + 150 * p[1] as u32 + 29 * p[2] as u32
    }
}

/// Grey-level closing (dilation then erosion) with a square of side `2·radius + 1`, in
/// place. Dark features narrower than the square are filled in; larger ones keep their
/// shape. `tmp` is scratch.
pub fn close(grid: &mut Grid, radius: usize, tmp: &mut Vec<u8>) {
    if radius == 0 || grid.width == 0 || grid.height == 0 {
        return;
    }
    let (w, h) = (grid.width, grid.height);
    for op in [u8::max, u8::min] {
        rows_into(&grid.data, w, h, radius, tmp, op);
        columns_into(tmp, w, h, radius, &mut grid.data, op);
    }
}

/// [`close`] of `src` into `dst` (its allocation reused), `src` kept: the first pass
/// reads `src` and writes every cell of `dst`, so no copy is made first.
pub fn close_into(src: &Grid, dst: &mut Grid, radius: usize, tmp: &mut Vec<u8>) {
    let (w, h) = (src.width, src.height);
    dst.width = w;
    dst.height = h;
    dst.scale = src.scale;
    if radius == 0 || w == 0 || h == 0 {
        dst.data.clone_from(&src.data);
        return;
    }
    dst.data.resize(w * h, 0);
    rows_into(&src.data, w, h, radius, tmp, u8::max);
    columns_into(tmp, w, h, radius, &mut dst.data, u8::max);
    rows_into(&dst.data, w, h, radius, tmp, u8::min);
    columns_into(tmp, w, h, radius, &mut dst.data, u8::min);
}

/// The separable running max or min over a (2r+1)² square, clamped at the borders: its
/// horizontal pass, `src` (`w × h`) into `tmp`.
fn rows_into<F: Fn(u8, u8) -> u8 + Copy>(
    src: &[u8],
    w: usize,
    h: usize,
    r: usize,
    tmp: &mut Vec<u8>,
    op: F,
) {
    tmp.clear();
    tmp.resize(w * h, 0);
    for y in 0..h {
        let row = &src[y * w..(y + 1) * w];
        let out = &mut tmp[y * w..(y + 1) * w];
        out.copy_from_slice(row);
        for d in 1..=r.min(w.saturating_sub(1)) {
            for x in 0..w - d {
                out[x] = op(out[x], row[x + d]);
            }
            for x in d..w {
                out[x] = op(out[x], row[x - d]);
            }
        }
    }
}

/// Its vertical pass, `tmp` into every cell of `dst`.
fn columns_into<F: Fn(u8, u8) -> u8 + Copy>(
    tmp: &[u8],
    w: usize,
    h: usize,
    r: usize,
    dst: &mut [u8],
    op: F,
) {
    for y in 0..h {
        let lo = y.saturating_sub(r);
        let hi = (y + r).min(h - 1);
        let out = &mut dst[y * w..(y + 1) * w];
        out.copy_from_slice(&tmp[y * w..(y + 1) * w]);
        for yy in lo..=hi {
            let src = &tmp[yy * w..(yy + 1) * w];
            for (o, &v) in out.iter_mut().zip(src) {
                *o = op(*o, v);
            }
        }
    }
}

/// Histogram statistics of a grey image: Otsu's threshold and the two classes' means.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Levels {
    /// Otsu's threshold: values `<= threshold` are the dark class.
    pub threshold: u8,
    /// Mean of the dark class.
    pub dark_mean: f64,
    /// Mean of the bright class.
    pub bright_mean: f64,
    /// Smallest value.
    pub min: u8,
    /// Largest value.
    pub max: u8,
}

/// Otsu's threshold of `data` (maximum between-class variance), with the class means.
pub fn otsu(data: &[u8]) -> Levels {
    levels_from_histogram(&histogram(data))
}

/// The grey-level histogram of `data`.
pub fn histogram(data: &[u8]) -> [u64; 256] {
    // Four interleaved histograms break the store-to-load dependency on equal values.
    let mut h4 = [[0u32; 256]; 4];
    let chunks = data.chunks_exact(4);
    let rest = chunks.remainder();
    for q in chunks {
        h4[0][q[0] as usize] += 1;
        h4[1][q[1] as usize] += 1;
        h4[2][q[2] as usize] += 1;
        h4[3][q[3] as usize] += 1;
    }
    for &v in rest {
        h4[0][v as usize] += 1;
    }
    let mut hist = [0u64; 256];
    for (i, n) in hist.iter_mut().enumerate() {
        *n = h4.iter().map(|h| h[i] as u64).sum();
    }
    hist
}

/// Three-class Otsu (two thresholds t1 < t2 maximizing the between-class variance): when
/// the frame holds three distinct populations, tires, something mid-grey (the chaser's
/// own gripper near the tires, a platform in shade) and the bright ceiling, the
/// two-class threshold falls between the grey and the bright and makes the grey part of
/// the tires' class. Returns the levels of the darkest class against the brightest
/// (threshold t1, dark mean below it, bright mean above t2) when the three class means are
/// each at least `min_separation` apart and the middle class holds at least 0.5 % of the
/// pixels; `None` otherwise (two classes describe the frame).
pub fn three_class_levels(hist: &[u64; 256], min_separation: f64) -> Option<Levels> {
    let total: u64 = hist.iter().sum();
    if total == 0 {
        return None;
    }
    let (cn, cs) = cumulative(hist);
    let class = |a: usize, b: usize| -> (u64, f64) { (cn[b + 1] - cn[a], cs[b + 1] - cs[a]) };
    let (t1, t2) = search_pair(hist, &cn, &cs)?;
    let mean = |a: usize, b: usize| {
        let (n, s) = class(a, b);
        (n, s / n.max(1) as f64)
    };
    let (_, m0) = mean(0, t1);
    let (n1, m1) = mean(t1 + 1, t2);
    let (_, m2) = mean(t2 + 1, 255);
    let distinct =
        m1 - m0 >= min_separation && m2 - m1 >= min_separation && n1 as f64 >= 0.005 * total as f64;
    distinct.then(|| Levels {
        threshold: t1 as u8,
        dark_mean: m0,
        bright_mean: m2,
        min: hist.iter().position(|&n| n > 0).unwrap_or(0) as u8,
        max: hist.iter().rposition(|&n| n > 0).unwrap_or(0) as u8,
    })
}

/// Cumulative counts and sums of a histogram: class [a, b] has n = N[b+1] − N[a],
/// s = S[b+1] − S[a].
fn cumulative(hist: &[u64; 256]) -> ([u64; 257], [f64; 257]) {
    let mut cn = [0u64; 257];
    let mut cs = [0f64; 257];
    for i in 0..256 {
        cn[i + 1] = cn[i] + hist[i];
        cs[i + 1] = cs[i] + i as f64 * hist[i] as f64;
    }
    (cn, cs)
}

/// The thresholds (t1, t2) of [`three_class_levels`]: the first pair, t1 major, of the
/// largest Σ n_k m_k² (the between-class variance up to constants), `None` when no pair
/// leaves all three classes occupied.
///
/// A threshold at an empty level gives the classes of the threshold one below it, so the
/// same variance, which never beats the one found first: only occupied levels are tried,
/// and the pair is the one that trying all 254 · 253 / 2 pairs finds. The lower and upper
/// classes' terms are made once a threshold, by the same operations.
fn search_pair(hist: &[u64; 256], cn: &[u64; 257], cs: &[f64; 257]) -> Option<(usize, usize)> {
    let class = |a: usize, b: usize| -> (u64, f64) { (cn[b + 1] - cn[a], cs[b + 1] - cs[a]) };
    let occupied: Vec<usize> = (0..255).filter(|&t| hist[t] > 0).collect();
    let upper: [f64; 255] = std::array::from_fn(|t2| {
        let (n2, s2) = class(t2 + 1, 255);
        s2 * s2 / n2 as f64
    });
    let mut best = (-1.0f64, 0usize, 0usize);
    for (i, &t1) in occupied.iter().enumerate() {
        let (n0, s0) = class(0, t1);
        if t1 >= 254 || n0 == 0 {
            continue;
        }
        let lower = s0 * s0 / n0 as f64;
        for &t2 in &occupied[i + 1..] {
            let (n1, s1) = class(t1 + 1, t2);
            let n2 = cn[256] - cn[t2 + 1];
            if n1 == 0 || n2 == 0 {
                continue;
            }
            let v = lower + s1 * s1 / n1 as f64 + upper[t2];
            if v > best.0 {
                best = (v, t1, t2);
            }
        }
    }
    (best.0 >= 0.0).then_some((best.1, best.2))
}

/// [`otsu`] on a ready histogram.
pub fn levels_from_histogram(hist: &[u64; 256]) -> Levels {
    let total: u64 = hist.iter().sum();
    let sum: f64 = hist
        .iter()
        .enumerate()
        .map(|(i, &n)| i as f64 * n as f64)
        .sum();
    let min = hist.iter().position(|&n| n > 0).unwrap_or(0) as u8;
    let max = hist.iter().rposition(|&n| n > 0).unwrap_or(0) as u8;
    let (mut best, mut best_t) = (-1.0f64, min);
    let (mut w0, mut s0) = (0u64, 0.0f64);
    for (t, &n) in hist.iter().enumerate().take(255) {
        w0 += n;
        s0 += t as f64 * n as f64;
        let w1 = total - w0;
        if w0 == 0 || w1 == 0 {
            continue;
        }
        let m0 = s0 / w0 as f64;
        let m1 = (sum - s0) / w1 as f64;
        let var = w0 as f64 * w1 as f64 * (m0 - m1) * (m0 - m1);
        if var > best {
            best = var;
            best_t = t as u8;
        }
    }
    let (mut n0, mut s0) = (0u64, 0.0);
    for (i, &n) in hist.iter().enumerate().take(best_t as usize + 1) {
        n0 += n;
        s0 += i as f64 * n as f64;
    }
    let n1 = total - n0;
    let dark_mean = if n0 > 0 {
        s0 / n0 as f64
    } else {
        best_t as f64
    };
    let bright_mean = if n1 > 0 {
        (sum - s0) / n1 as f64
    } else {
        best_t as f64
    };
    Levels {
        threshold: best_t,
        dark_mean,
        bright_mean,
        min,
        max,
    }
}

/// Binary mask (1 = dark, the tires' class) of `grid` at `threshold`, into `mask`.
pub fn binarize_dark(grid: &Grid, threshold: u8, mask: &mut Vec<u8>) {
    mask.clear();
    mask.extend(grid.data.iter().map(|&v| u8::from(v <= threshold)));
}

/// Edge pixels of a binary mask: set pixels with a 4-neighbour unset or outside the image.
/// Returns a mask of the same size (1 = edge).
pub fn edges(mask: &[u8], width: usize, height: usize, out: &mut Vec<u8>) {
    out.clear();
    out.resize(width * height, 0);
    cross_filter(
        mask,
        out,
        width,
        height,
        |m| u8::from(m != 0),
        |c, l, r, u, d| {
            let inside = (l != 0) & (r != 0) & (u != 0) & (d != 0);
            u8::from((c != 0) & !inside)
        },
    );
}

/// `out[i]` = `cell(c, l, r, u, d)` of each cell and its four neighbours in a `w × h`
/// image, and `border(c)` on the image's border rows and columns (and everywhere when the
/// image is too narrow for an inside). A row at a time without branches (a loop the
/// compiler vectorises): the edges here and the erosion of [`super::tires`]' split.
pub(crate) fn cross_filter<T: Copy, U>(
    cells: &[T],
    out: &mut [U],
    w: usize,
    h: usize,
    border: impl Fn(T) -> U,
    cell: impl Fn(T, T, T, T, T) -> U,
) {
    for y in 0..h {
        let row = &cells[y * w..(y + 1) * w];
        let o = &mut out[y * w..(y + 1) * w];
        if y == 0 || y + 1 == h || w < 3 {
            for (o, &c) in o.iter_mut().zip(row) {
                *o = border(c);
            }
            continue;
        }
        let (up, down) = (&cells[(y - 1) * w..y * w], &cells[(y + 1) * w..(y + 2) * w]);
        o[0] = border(row[0]);
        o[w - 1] = border(row[w - 1]);
        let inner = row[1..w - 1]
            .iter()
            .zip(&row[..w - 2])
            .zip(&row[2..])
            .zip(up[1..w - 1].iter().zip(&down[1..w - 1]));
        for (o, (((&c, &l), &r), (&u, &d))) in o[1..w - 1].iter_mut().zip(inner) {
            *o = cell(c, l, r, u, d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::frame::PixelFormat;
    use proptest::prelude::*;

    fn naive_close(g: &Grid, r: usize) -> Vec<u8> {
        let (w, h) = (g.width as isize, g.height as isize);
        let at = |d: &Vec<u8>, x: isize, y: isize| {
            d[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize]
        };
        let win = |d: &Vec<u8>, op: fn(u8, u8) -> u8| {
            let mut out = d.clone();
            for y in 0..h {
                for x in 0..w {
                    let mut v = at(d, x, y);
                    for dy in -(r as isize)..=r as isize {
                        for dx in -(r as isize)..=r as isize {
                            // Clamped neighbourhood: only positions inside the image.
                            let (xx, yy) = (x + dx, y + dy);
                            if xx >= 0 && yy >= 0 && xx < w && yy < h {
                                v = op(v, at(d, xx, yy));
                            }
                        }
                    }
                    out[(y * w + x) as usize] = v;
                }
            }
            out
        };
        win(&win(&g.data, u8::max), u8::min)
    }

    proptest! {
        #[test]
        fn closing_matches_naive(w in 1usize..12, h in 1usize..12, r in 0usize..3, seed in any::<u64>()) {
            let mut s = seed;
            let data: Vec<u8> = (0..w * h).map(|_| { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (s >> 56) as u8 }).collect();
            let mut g = Grid { width: w, height: h, scale: 1, data };
            let want = if r == 0 { g.data.clone() } else { naive_close(&g, r) };
            // Into another grid of stale contents and size: the same cells.
            let mut into = Grid { width: 3, height: 2, scale: 7, data: vec![99; 6] };
            close_into(&g, &mut into, r, &mut Vec::new());
            close(&mut g, r, &mut Vec::new());
            prop_assert_eq!(&g.data, &want);
            prop_assert_eq!((into.width, into.height, into.scale), (w, h, 1));
            prop_assert_eq!(into.data, want);
        }

        #[test]
        fn three_class_otsu_keeps_the_darkest_apart(
            a in 0u8..60, b in 110u8..150, c in 200u8..=255,
            na in 50u64..500, nb in 50u64..500, nc in 50u64..500,
        ) {
            let mut hist = [0u64; 256];
            hist[a as usize] += na;
            hist[b as usize] += nb;
            hist[c as usize] += nc;
            let l = three_class_levels(&hist, 40.0).expect("three classes");
            prop_assert!(l.threshold >= a && l.threshold < b);
            prop_assert!((l.dark_mean - a as f64).abs() < 1e-9);
            prop_assert!((l.bright_mean - c as f64).abs() < 1e-9);
            // Two classes only: none.
            let mut two = [0u64; 256];
            two[a as usize] += na;
            two[c as usize] += nc;
            prop_assert!(three_class_levels(&two, 40.0).is_none());
        }

        #[test]
        fn otsu_separates_two_levels(a in 0u8..100, b in 150u8..=255, na in 1usize..500, nb in 1usize..500) {
            let mut data = vec![a; na];
            data.extend(std::iter::repeat_n(b, nb));
            let l = otsu(&data);
            prop_assert!(l.threshold >= a && l.threshold < b);
            prop_assert!((l.dark_mean - a as f64).abs() < 1e-9 && (l.bright_mean - b as f64).abs() < 1e-9);
        }
    }

    #[test]
    fn closing_fills_small_dark_specks_only() {
        let mut data = vec![200u8; 20 * 20];
        data[5 * 20 + 5] = 0; // a one-cell speck
        for y in 10..16 {
            for x in 10..16 {
                data[y * 20 + x] = 0; // a 6×6 blob
            }
        }
        let mut g = Grid {
            width: 20,
            height: 20,
            scale: 1,
            data,
        };
        close(&mut g, 1, &mut Vec::new());
        assert_eq!(g.at(5, 5), 200);
        assert_eq!(g.at(12, 12), 0);
        assert_eq!(g.at(10, 10), 0);
    }

    /// [`decimate_gray`] as first written, pixel by pixel (the reference).
    fn naive_decimate(frame: &Frame<'_>, scale: usize) -> Vec<u8> {
        let c = frame.format().channels();
        let (w, h) = (
            frame.width() as usize / scale,
            frame.height() as usize / scale,
        );
        let stride = frame.width() as usize * c;
        let luma = |p: &[u8]| -> u32 {
            if c == 1 {
                256 * p[0] as u32
            } else {
                77 * p[0] as u32 + 150 * p[1] as u32 + 29 * p[2] as u32
            }
        };
        if scale == 1 {
            return (frame.data().chunks_exact(c))
                .map(|p| ((luma(p) + 128) >> 8) as u8)
                .collect();
        }
        let (o1, o2, mid) = (scale / 4, (3 * scale) / 4, scale / 2);
        let mut out = Vec::new();
        for j in 0..h {
            let row = &frame.data()[(j * scale + mid) * stride..];
            for i in 0..w {
                let (x1, x2) = ((i * scale + o1) * c, (i * scale + o2) * c);
                out.push(((luma(&row[x1..x1 + c]) + luma(&row[x2..x2 + c]) + 256) >> 9) as u8);
            }
        }
        out
    }

    proptest! {
        #[test]
        fn decimation_matches_the_pixel_by_pixel_reference(
            w in 1u32..40, h in 1u32..24, scale in 1usize..7, fmt in 0usize..3, seed in any::<u64>()
        ) {
            let format = [PixelFormat::Gray8, PixelFormat::Rgb8, PixelFormat::Rgba8][fmt];
            let n = (w * h) as usize * format.channels();
            let img: Vec<u8> = (0..n as u64)
                .map(|i| (seed.wrapping_add(i).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 56) as u8)
                .collect();
            let f = Frame::new(w, h, format, &img).unwrap();
            let mut g = Grid::default();
            decimate_gray(&f, scale, &mut g);
            prop_assert_eq!(g.data, naive_decimate(&f, scale));
        }
    }

    #[test]
    fn decimation_averages_samples() {
        let img = vec![100u8; 16 * 8];
        let f = Frame::new(16, 8, PixelFormat::Gray8, &img).unwrap();
        let mut g = Grid::default();
        decimate_gray(&f, 4, &mut g);
        assert_eq!((g.width, g.height), (4, 2));
        assert!(g.data.iter().all(|&v| v == 100));
    }

    /// [`three_class_levels`]' search as first written, over every pair of thresholds
    /// (the reference): the chosen (t1, t2).
    fn all_pairs(hist: &[u64; 256]) -> Option<(usize, usize)> {
        let mut cn = [0u64; 257];
        let mut cs = [0f64; 257];
        for i in 0..256 {
            cn[i + 1] = cn[i] + hist[i];
            cs[i + 1] = cs[i] + i as f64 * hist[i] as f64;
        }
        let class = |a: usize, b: usize| (cn[b + 1] - cn[a], cs[b + 1] - cs[a]);
        let mut best = (-1.0f64, 0usize, 0usize);
        for t1 in 0..254 {
            let (n0, s0) = class(0, t1);
            if n0 == 0 {
                continue;
            }
            for t2 in t1 + 1..255 {
                let (n1, s1) = class(t1 + 1, t2);
                let (n2, s2) = class(t2 + 1, 255);
                if n1 == 0 || n2 == 0 {
                    continue;
                }
                let v = s0 * s0 / n0 as f64 + s1 * s1 / n1 as f64 + s2 * s2 / n2 as f64;
                if v > best.0 {
                    best = (v, t1, t2);
                }
            }
        }
        (best.0 >= 0.0).then_some((best.1, best.2))
    }

    proptest! {
        #[test]
        fn three_class_search_over_occupied_levels_is_the_all_pairs_search(
            seed in any::<u64>(), occupied in 1u64..100, ties in any::<bool>()
        ) {
            // Histograms with `occupied` % of the levels filled (a frame's few grey levels
            // up to noise's all of them), the extremes included, and with equal counts
            // (ties between thresholds) when `ties`.
            let mut hist = [0u64; 256];
            for (i, n) in hist.iter_mut().enumerate() {
                let r = seed.wrapping_add(i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 32;
                if r % 100 < occupied {
                    *n = if ties { 10 } else { 1 + r % 5000 };
                }
            }
            let want = all_pairs(&hist);
            // The levels at the reference's thresholds, through the public function: the
            // threshold it reports is t1 when the classes are distinct.
            if let Some(l) = three_class_levels(&hist, 0.0) {
                let (t1, _) = want.expect("the reference finds a pair where this does");
                prop_assert_eq!(l.threshold as usize, t1);
            }
            let (cn, cs) = cumulative(&hist);
            prop_assert_eq!(search_pair(&hist, &cn, &cs), want);
        }
    }

    /// [`edges`] as first written, a pixel at a time (the reference).
    fn naive_edges(mask: &[u8], width: usize, height: usize) -> Vec<u8> {
        let mut out = vec![0u8; width * height];
        for y in 0..height {
            for x in 0..width {
                let i = y * width + x;
                if mask[i] == 0 {
                    continue;
                }
                let border = x == 0 || y == 0 || x + 1 == width || y + 1 == height;
                out[i] = u8::from(
                    border
                        || mask[i - 1] == 0
                        || mask[i + 1] == 0
                        || mask[i - width] == 0
                        || mask[i + width] == 0,
                );
            }
        }
        out
    }

    proptest! {
        #[test]
        fn edges_match_the_pixel_by_pixel_reference(
            w in 1usize..40, h in 1usize..24, density in 0u64..100, seed in any::<u64>()
        ) {
            let mask: Vec<u8> = (0..(w * h) as u64)
                .map(|i| {
                    let r = seed.wrapping_add(i).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 32;
                    // Set cells of any non-zero value.
                    if r % 100 < density { 1 + (r >> 8) as u8 % 255 } else { 0 }
                })
                .collect();
            let mut e = vec![5; 3];
            edges(&mask, w, h, &mut e);
            prop_assert_eq!(e, naive_edges(&mask, w, h));
        }
    }

    #[test]
    fn edges_of_a_square() {
        let mut mask = vec![0u8; 25];
        for y in 1..4 {
            for x in 1..4 {
                mask[y * 5 + x] = 1;
            }
        }
        let mut e = Vec::new();
        edges(&mask, 5, 5, &mut e);
        assert_eq!(e.iter().map(|&v| v as usize).sum::<usize>(), 8);
        assert_eq!(e[2 * 5 + 2], 0);
    }
}
