//! Tire candidates and the keypoints A, B, C (paper III-B, Fig. 9): connected dark blobs of
//! the closed, binarized frame are compared with a tire's expected outline (a filled
//! rounded rectangle or oval within a size range), the survivors are measured at full
//! resolution (a coverage-weighted centroid, sub-pixel), and four of them are labelled by
//! geometry: the front pair is the pair closest together relative to their size, A is their
//! midpoint, and B, C are the rear tires in the order that makes the image triangle
//! A→B→C turn the way the gear's does seen from below (B on the gear's +y2 side). Pixel
//! order plays no part, so a yawed or rolled gear keeps its labels.

use glam::{DVec2, DVec3};

use super::binary::{Grid, Levels};
use super::config::VisionConfig;
use super::frame::Frame;
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::gear::GearGeometry;

/// One connected blob of the binary grid, with its moments (grid units).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Component {
    area: u32,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
    edge: u32,
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

/// A tire as measured in the frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TireBlob {
    /// Coverage-weighted centroid, full-resolution pixels (pixel centres at +0.5).
    pub centroid_px: DVec2,
    /// Coverage-weighted area, pixels².
    pub area_px: f64,
    /// Long and short side of the rectangle with the blob's second moments, pixels.
    pub size_px: DVec2,
    /// Bounding box on the full-resolution grid: x0, y0, x1, y1 (exclusive).
    pub bbox_px: [u32; 4],
    /// How well the outline matches a filled rectangle or oval: area over the area of the
    /// rectangle with the same second moments (1.00 rectangle, 1.05 ellipse).
    pub fill: f64,
    /// True when the blob was split off a larger one (touching tires).
    pub split: bool,
}

/// Union-find labelling of the set cells of `mask` (8-connectivity) and their statistics.
///
/// The cells are taken a run at a time (a row's consecutive set cells): each run is one
/// provisional label, joined to the runs of the row above that touch it, diagonally
/// included. The statistics are then summed a cell at a time in raster order, as a
/// cell-by-cell labelling sums them, and the components come in the raster order of their
/// first cells: the result is the cell-by-cell labelling's (`tests::cell_by_cell`).
pub(crate) fn components(
    mask: &[u8],
    edge: &[u8],
    w: usize,
    h: usize,
    labels: &mut Vec<u32>,
    parent: &mut Vec<u32>,
) -> Vec<Component> {
    labels.clear();
    labels.resize(w * h, 0);
    parent.clear();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    // (row, first cell, end (exclusive)); run i's provisional label is i.
    let mut runs: Vec<(usize, usize, usize)> = Vec::new();
    let mut above = 0..0;
    for y in 0..h {
        let row = &mask[y * w..(y + 1) * w];
        let first = runs.len();
        let mut x = 0;
        while let Some(a) = next_set(row, x) {
            let b = next_unset(row, a);
            let id = runs.len() as u32;
            runs.push((y, a, b));
            parent.push(id);
            // Runs of the row above covering any of a − 1 ..= b (cells a..b and their
            // diagonal neighbours); `above` is in x order, so skip those ending before.
            while above.start < above.end && runs[above.start].2 < a {
                above.start += 1;
            }
            let mut k = above.start;
            while k < above.end && runs[k].1 <= b {
                let (ra, rb) = (find(parent, id), find(parent, k as u32));
                if ra != rb {
                    let (lo, hi) = (ra.min(rb), ra.max(rb));
                    parent[hi as usize] = lo;
                }
                k += 1;
            }
            x = b;
        }
        above = first..runs.len();
    }
    // Flatten and accumulate, in raster order.
    let mut root_to_comp = vec![u32::MAX; runs.len()];
    let mut comps: Vec<Component> = Vec::new();
    for (id, &(y, a, b)) in runs.iter().enumerate() {
        let r = find(parent, id as u32) as usize;
        if root_to_comp[r] == u32::MAX {
            root_to_comp[r] = comps.len() as u32;
            comps.push(Component {
                x0: a,
                y0: y,
                x1: a,
                y1: y,
                ..Component::default()
            });
        }
        let k = root_to_comp[r];
        labels[y * w + a..y * w + b].fill(k + 1);
        let c = &mut comps[k as usize];
        let fy = y as f64 + 0.5;
        for x in a..b {
            let fx = x as f64 + 0.5;
            c.area += 1;
            c.sx += fx;
            c.sy += fy;
            c.sxx += fx * fx;
            c.syy += fy * fy;
            c.sxy += fx * fy;
            c.edge += edge[y * w + x] as u32;
        }
        c.x0 = c.x0.min(a);
        c.x1 = c.x1.max(b - 1);
        c.y1 = y;
    }
    comps
}

/// The first set cell of `row` at or after `x`, skipping unset cells eight at a time.
#[inline]
fn next_set(row: &[u8], mut x: usize) -> Option<usize> {
    while let Some(chunk) = row.get(x..x + 8) {
        let v = u64::from_le_bytes(chunk.try_into().unwrap_or([0; 8]));
        if v != 0 {
            return Some(x + (v.trailing_zeros() / 8) as usize);
        }
        x += 8;
    }
    (x..row.len()).find(|&i| row[i] != 0)
}

/// The first unset cell of `row` at or after `x` (or its length).
#[inline]
fn next_unset(row: &[u8], mut x: usize) -> usize {
    while let Some(chunk) = row.get(x..x + 8) {
        // The lowest zero byte's high bit (the bits above it may be false alarms).
        let v = u64::from_le_bytes(chunk.try_into().unwrap_or([0; 8]));
        let z = v.wrapping_sub(0x0101_0101_0101_0101) & !v & 0x8080_8080_8080_8080;
        if z != 0 {
            return x + (z.trailing_zeros() / 8) as usize;
        }
        x += 8;
    }
    (x..row.len()).find(|&i| row[i] == 0).unwrap_or(row.len())
}

impl Component {
    /// Cells.
    pub(crate) fn area(&self) -> u32 {
        self.area
    }

    /// Bounding box on the grid, inclusive.
    pub(crate) fn x0(&self) -> usize {
        self.x0
    }

    /// See [`Self::x0`].
    pub(crate) fn x1(&self) -> usize {
        self.x1
    }

    /// See [`Self::x0`].
    pub(crate) fn y0(&self) -> usize {
        self.y0
    }

    /// See [`Self::x0`].
    pub(crate) fn y1(&self) -> usize {
        self.y1
    }

    /// True when the blob reaches the grid's border (a tire cut by the frame's edge).
    pub(crate) fn touches_border(&self, w: usize, h: usize) -> bool {
        self.x0 == 0 || self.y0 == 0 || self.x1 + 1 >= w || self.y1 + 1 >= h
    }
}

/// Second-moment shape of a set of points: (long side, short side, fill) of the
/// equivalent rectangle, from area and raw sums.
fn moment_shape(area: f64, sx: f64, sy: f64, sxx: f64, syy: f64, sxy: f64) -> (f64, f64, f64) {
    let (mx, my) = (sx / area, sy / area);
    let cxx = sxx / area - mx * mx;
    let cyy = syy / area - my * my;
    let cxy = sxy / area - mx * my;
    let tr = 0.5 * (cxx + cyy);
    let disc = (0.25 * (cxx - cyy) * (cxx - cyy) + cxy * cxy).sqrt();
    let l1 = (tr + disc).max(0.0);
    let l2 = (tr - disc).max(0.0);
    let (long, short) = ((12.0 * l1).sqrt(), (12.0 * l2).sqrt());
    let fill = if long * short > 0.0 {
        area / (long * short)
    } else {
        0.0
    };
    (long, short, fill)
}

/// Why a blob is not a tire, or `None` when it passes the outline test.
/// With `whole` false (a piece split off a merged blob, whose outline is cut), only the
/// size and elongation are checked.
pub(crate) fn outline_reject(
    c: &Component,
    grid: &Grid,
    cfg: &VisionConfig,
    whole: bool,
) -> Option<&'static str> {
    let s = grid.scale as f64;
    if c.touches_border(grid.width, grid.height) {
        return Some("touches the image border");
    }
    if c.area < 4 {
        return Some("too small");
    }
    // Cells carry the moments of a cell-sized square each: add s²/12 per axis.
    let a = c.area as f64;
    let (long, short, fill) =
        moment_shape(a, c.sx, c.sy, c.sxx + a / 12.0, c.syy + a / 12.0, c.sxy);
    let (long, short) = (long * s, short * s);
    if long < cfg.min_tire_size_px || short < 0.5 * cfg.min_tire_size_px / cfg.max_aspect {
        return Some("smaller than a tire");
    }
    if long > cfg.max_tire_size_px {
        return Some("larger than a tire");
    }
    if long > cfg.max_aspect * short {
        return Some("too elongated for a tire");
    }
    if !whole {
        return None;
    }
    if fill < cfg.min_fill || fill > cfg.max_fill {
        return Some("not a filled rectangle or oval");
    }
    // Edge length against the equivalent rectangle's perimeter (grid cells).
    let perim = 2.0 * (long + short) / s;
    let ratio = c.edge as f64 / perim.max(1.0);
    if ratio > cfg.max_edge_ratio {
        return Some("outline too ragged for a tire");
    }
    None
}

/// Measures one accepted blob at full resolution: the coverage-weighted centroid of the
/// pixels of its cells and their neighbours. Coverage ramps linearly from the bright
/// level to the dark level (so anti-aliased edges give sub-pixel positions) and is clamped
/// to [0, 1] (so shading inside the tire and texture in the background do not bias it).
pub(crate) fn measure(
    frame: &Frame<'_>,
    grid: &Grid,
    labels: &[u32],
    label: u32,
    c: &Component,
    levels: &Levels,
    row: &mut Vec<u8>,
) -> Option<TireBlob> {
    let s = grid.scale;
    let (gw, gh) = (grid.width, grid.height);
    let gx0 = c.x0.saturating_sub(1);
    let gy0 = c.y0.saturating_sub(1);
    let gx1 = (c.x1 + 2).min(gw);
    let gy1 = (c.y1 + 2).min(gh);
    // Cells of the blob dilated by one cell.
    let bw = gx1 - gx0;
    let mut inside = vec![false; bw * (gy1 - gy0)];
    for gy in gy0..gy1 {
        for gx in gx0..gx1 {
            // The blob's own cells, and background cells next to them (not a sibling's).
            let own = labels[gy * gw + gx];
            let hit = own == label
                || (own == 0
                    && (gy.saturating_sub(1)..(gy + 2).min(gh)).any(|yy| {
                        (gx.saturating_sub(1)..(gx + 2).min(gw))
                            .any(|xx| labels[yy * gw + xx] == label)
                    }));
            inside[(gy - gy0) * bw + gx - gx0] = hit;
        }
    }
    let span = (levels.bright_mean - levels.dark_mean).max(1.0);
    let hi = levels.bright_mean - 0.05 * span;
    let lo = levels.dark_mean + 0.05 * span;
    let inv = 1.0 / (hi - lo).max(1.0);
    // Coverage per grey level, once, in fixed point (1.0 = ONE).
    const ONE: f64 = 4096.0;
    let mut lut = [0u32; 256];
    for (v, l) in lut.iter_mut().enumerate() {
        *l = (((hi - v as f64) * inv).clamp(0.0, 1.0) * ONE).round() as u32;
    }
    let (x0, x1) = (gx0 * s, (gx1 * s).min(frame.width() as usize));
    let (y0, y1) = (gy0 * s, (gy1 * s).min(frame.height() as usize));
    // Integer sums over pixel indices; the +0.5 of pixel centres is added at the end.
    let (mut m, mut mx, mut my, mut mxx, mut myy, mut mxy) = (0u64, 0u64, 0u64, 0u64, 0u64, 0u64);
    let (mut bx0, mut by0, mut bx1, mut by1) = (usize::MAX, usize::MAX, 0, 0);
    for y in y0..y1 {
        let gy = y / s;
        if gy >= gy1 {
            break;
        }
        frame.gray_row(y, x0, x1, row);
        let (mut rm, mut rmx, mut rmxx) = (0u64, 0u64, 0u64);
        let cells = &inside[(gy - gy0) * bw..(gy - gy0 + 1) * bw];
        let mut gx = 0;
        while gx < bw {
            if !cells[gx] {
                gx += 1;
                continue;
            }
            let start = gx;
            while gx < bw && cells[gx] {
                gx += 1;
            }
            let (px0, px1) = ((gx0 + start) * s, ((gx0 + gx) * s).min(x1));
            let greys = &row[px0 - x0..px1 - x0];
            // Exact integer sums: a pixel of no coverage adds zeros, without a branch.
            for (x, &g) in (px0..px1).zip(greys) {
                let w = lut[g as usize] as u64;
                let xi = x as u64;
                rm += w;
                rmx += w * xi;
                rmxx += w * xi * xi;
            }
            let covered = |g: &u8| lut[*g as usize] > 0;
            if let Some(first) = greys.iter().position(covered) {
                let last = greys.iter().rposition(covered).unwrap_or(first);
                bx0 = bx0.min(px0 + first);
                bx1 = bx1.max(px0 + last + 1);
            }
        }
        if rm > 0 {
            let yi = y as u64;
            by0 = by0.min(y);
            by1 = by1.max(y + 1);
            m += rm;
            mx += rmx;
            mxx += rmxx;
            my += rm * yi;
            myy += rm * yi * yi;
            mxy += rmx * yi;
        }
    }
    // Back to pixel units, with centres at +0.5.
    let (m, sx, sy) = (m as f64 / ONE, mx as f64 / ONE, my as f64 / ONE);
    let (sxx, syy, sxy) = (mxx as f64 / ONE, myy as f64 / ONE, mxy as f64 / ONE);
    let (mx, my) = (sx + 0.5 * m, sy + 0.5 * m);
    let mxx = sxx + sx + 0.25 * m;
    let myy = syy + sy + 0.25 * m;
    let mxy = sxy + 0.5 * (sx + sy) + 0.25 * m;
    if m < 4.0 {
        return None;
    }
    let (long, short, fill) = moment_shape(m, mx, my, mxx + m / 12.0, myy + m / 12.0, mxy);
    let centroid = DVec2::new(mx / m, my / m);
    centroid.is_finite().then_some(TireBlob {
        centroid_px: centroid,
        area_px: m,
        size_px: DVec2::new(long, short),
        bbox_px: [bx0 as u32, by0 as u32, bx1 as u32, by1 as u32],
        fill,
        split: false,
    })
}

/// `out` = `cells` (a `w × h` box) eroded by the 4-neighbourhood: a cell stays set when it
/// and its four neighbours are set, and no cell on the box's border stays.
fn erode(cells: &[bool], out: &mut [bool], w: usize, h: usize) {
    super::binary::cross_filter(
        cells,
        out,
        w,
        h,
        |_| false,
        |c, l, r, u, d| c & l & r & u & d,
    );
}

/// Settings of [`split`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct SplitOptions {
    /// Label of the first piece; the others follow.
    pub first_label: u32,
    /// Most erosions to try.
    pub max_erosions: usize,
    /// Least cells of a piece.
    pub min_cells: u32,
}

/// Splits a blob that is two touching tires (a front tire's image over a rear one's, or
/// the front pair seen at a slant): erodes its cells that are `dark` before closing until
/// they fall apart into two or more pieces of at least `min_cells`, then gives every cell of the blob to the nearest
/// piece (breadth-first from all pieces at once). Relabels the cells in `labels` with
/// `first_label`, `first_label + 1`, ... and returns the pieces' statistics; `None` when no
/// erosion up to `max_erosions` splits it.
pub(crate) fn split(
    c: &Component,
    label: u32,
    dark: &[bool],
    labels: &mut [u32],
    w: usize,
    opts: SplitOptions,
) -> Option<Vec<Component>> {
    let SplitOptions {
        first_label,
        max_erosions,
        min_cells,
    } = opts;
    let (x0, y0) = (c.x0, c.y0);
    let (bw, bh) = (c.x1 - c.x0 + 1, c.y1 - c.y0 + 1);
    // The box's rows of the grid, a row at a time.
    let rows = |grid_row: usize| (y0 + grid_row) * w + x0..(y0 + grid_row) * w + x0 + bw;
    let blob: Vec<bool> = (0..bh)
        .flat_map(|y| labels[rows(y)].iter().map(|&l| l == label))
        .collect();
    // Erode the unclosed dark cells of the blob; regrow over the whole blob.
    let mut cur: Vec<bool> = (0..bh)
        .flat_map(|y| dark[rows(y)].iter().copied())
        .zip(&blob)
        .map(|(d, &b)| b && d)
        .collect();
    let mut prev = vec![false; bw * bh];
    for _ in 0..max_erosions {
        prev.copy_from_slice(&cur);
        erode(&prev, &mut cur, bw, bh);
        // Pieces of the eroded blob (4-connectivity).
        let mut piece = vec![u32::MAX; bw * bh];
        let mut sizes: Vec<u32> = Vec::new();
        let mut stack = Vec::new();
        for start in 0..bw * bh {
            if !cur[start] || piece[start] != u32::MAX {
                continue;
            }
            let id = sizes.len() as u32;
            sizes.push(0);
            piece[start] = id;
            // Cells as (x, y): no division a cell.
            stack.push((start % bw, start / bw));
            while let Some((x, y)) = stack.pop() {
                sizes[id as usize] += 1;
                let mut visit = |x: usize, y: usize| {
                    let j = y * bw + x;
                    if cur[j] && piece[j] == u32::MAX {
                        piece[j] = id;
                        stack.push((x, y));
                    }
                };
                if x > 0 {
                    visit(x - 1, y);
                }
                if x + 1 < bw {
                    visit(x + 1, y);
                }
                if y > 0 {
                    visit(x, y - 1);
                }
                if y + 1 < bh {
                    visit(x, y + 1);
                }
            }
        }
        let big: Vec<u32> = (0..sizes.len() as u32)
            .filter(|&k| sizes[k as usize] >= min_cells)
            .collect();
        if big.len() < 2 {
            if cur.iter().all(|&v| !v) {
                return None;
            }
            continue;
        }
        // Regrow: breadth-first from the big pieces over the original blob.
        let mut owner = vec![u32::MAX; bw * bh];
        let mut queue = std::collections::VecDeque::new();
        for i in 0..bw * bh {
            if piece[i] == u32::MAX {
                continue;
            }
            if let Some(k) = big.iter().position(|&b| b == piece[i]) {
                owner[i] = k as u32;
                queue.push_back(i);
            }
        }
        while let Some(i) = queue.pop_front() {
            let (x, y) = (i % bw, i / bw);
            for (dx, dy) in [
                (-1isize, 0isize),
                (1, 0),
                (0, -1),
                (0, 1),
                (-1, -1),
                (1, -1),
                (-1, 1),
                (1, 1),
            ] {
                let (xx, yy) = (x as isize + dx, y as isize + dy);
                if xx < 0 || yy < 0 || xx >= bw as isize || yy >= bh as isize {
                    continue;
                }
                let j = yy as usize * bw + xx as usize;
                if blob[j] && owner[j] == u32::MAX {
                    owner[j] = owner[i];
                    queue.push_back(j);
                }
            }
        }
        let mut out = vec![
            Component {
                x0: usize::MAX,
                y0: usize::MAX,
                ..Component::default()
            };
            big.len()
        ];
        for i in 0..bw * bh {
            if !blob[i] || owner[i] == u32::MAX {
                continue;
            }
            let k = owner[i] as usize;
            let (x, y) = (x0 + i % bw, y0 + i / bw);
            labels[y * w + x] = first_label + k as u32;
            let p = &mut out[k];
            let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
            p.area += 1;
            p.sx += fx;
            p.sy += fy;
            p.sxx += fx * fx;
            p.syy += fy * fy;
            p.sxy += fx * fy;
            p.x0 = p.x0.min(x);
            p.x1 = p.x1.max(x);
            p.y0 = p.y0.min(y);
            p.y1 = p.y1.max(y);
        }
        // Edges of each piece: its cells with a 4-neighbour outside it.
        for (k, p) in out.iter_mut().enumerate() {
            let mine = first_label + k as u32;
            for y in p.y0..=p.y1 {
                for x in p.x0..=p.x1 {
                    if labels[y * w + x] != mine {
                        continue;
                    }
                    let out_of = |xx: usize, yy: usize| labels[yy * w + xx] != mine;
                    if x == 0
                        || y == 0
                        || out_of(x - 1, y)
                        || out_of(x + 1, y)
                        || out_of(x, y - 1)
                        || out_of(x, y + 1)
                    {
                        p.edge += 1;
                    }
                }
            }
        }
        return Some(out);
    }
    None
}

/// Labels four tire blobs by the gear's geometry: returns indices (front right, front left,
/// B, C) into `blobs` and the keypoints A, B, C.
///
/// Each blob's apparent size gives a rough depth (a tire's long side is its diameter), so
/// each centroid becomes a rough 3-D point. Among every set of four blobs and every way to
/// split it into a front pair and a rear pair, the one whose distances best match the
/// gear's (front spacing, rear track, and |AB| = |AC|) wins; it must fit the gear
/// (score below 1) and beat the runner-up clearly (by 1, or, fitting within 0.1, by ten
/// times and 0.5), or the labels are ambiguous.
/// B and C are then told apart by the turn of the image triangle A→B→C, which seen from
/// below is the gear's own; pixel order plays no part.
pub(crate) fn label(
    blobs: &[TireBlob],
    camera: &Camera,
    gear: &GearGeometry,
) -> Result<([usize; 4], [DVec2; 3], bool)> {
    if blobs.len() < 3 {
        return Err(Error::TooFewTires { found: blobs.len() });
    }
    let n = blobs.len().min(8);
    let diameter = 2.0 * gear.tire_radius_mm;
    let focal = 0.5 * (camera.fx_px + camera.fy_px);
    let mut points = [DVec3::ZERO; 8];
    for (p, b) in points.iter_mut().zip(blobs) {
        let depth = focal * diameter / b.size_px.x.max(1.0);
        *p = camera.pixel_to_cam_ray(b.centroid_px).unwrap_or(DVec3::Z) * depth;
    }
    if blobs.len() == 3 {
        return label_merged_front(blobs, &points, gear);
    }
    let [bc, ac, ab] = gear.side_lengths();
    let spacing = gear.front_tire_spacing_mm;
    let rel = |d: f64, want: f64| ((d - want) / want).powi(2);
    // (score, [front, front, rear, rear])
    let mut ranked: Vec<(f64, [usize; 4])> = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                for d in c + 1..n {
                    for [f1, f2, r1, r2] in [
                        [a, b, c, d],
                        [a, c, b, d],
                        [a, d, b, c],
                        [b, c, a, d],
                        [b, d, a, c],
                        [c, d, a, b],
                    ] {
                        let mid = 0.5 * (points[f1] + points[f2]);
                        let (m1, m2) = (mid.distance(points[r1]), mid.distance(points[r2]));
                        // |AB| and |AC| are equal for the isosceles gear; either rear may be B.
                        let sides = rel(m1, ab).min(rel(m1, ac)) + rel(m2, ab).min(rel(m2, ac));
                        let score = rel(points[f1].distance(points[f2]), spacing)
                            + rel(points[r1].distance(points[r2]), bc)
                            + sides;
                        ranked.push((score, [f1, f2, r1, r2]));
                    }
                }
            }
        }
    }
    ranked.sort_by(|x, y| x.0.total_cmp(&y.0));
    let (best, [f1, f2, r1, r2]) = ranked[0];
    if best > 1.0 {
        return Err(Error::AmbiguousLabels(format!(
            "no four blobs are spaced like the gear (best misfit {best:.2}, need < 1)"
        )));
    }
    // Clear when the runner-up is worse by 1, or when the winner fits closely (misfit
    // below 0.1: every distance within about 15 %) and the runner-up is ten times worse
    // and plainly off (misfit over 0.5).
    if let Some(&(second, _)) = ranked.get(1)
        && second < best + 1.0
        && !(best < 0.1 && second > 10.0 * best + 0.5)
    {
        return Err(Error::AmbiguousLabels(format!(
            "two labellings fit the gear almost equally (misfits {best:.2} and {second:.2})"
        )));
    }
    let (order, keypoints) = orient(blobs, [f1, f2, r1, r2])
        .ok_or_else(|| Error::DegenerateTriangle("A, B and C lie on one image line".into()))?;
    Ok((order, keypoints, false))
}

/// Front pair `f1, f2` and rear pair `r1, r2` (indices into `blobs`; `f1 == f2` for a
/// front pair seen as one blob) in [`crate::gear::TireId::ALL`] order with the keypoints
/// A, B, C: seen from below, the gear's A→B→C turns with positive image cross product,
/// and the front tire on B's side is the right one. `None` when A, B and C lie on one
/// image line.
fn orient(blobs: &[TireBlob], [f1, f2, r1, r2]: [usize; 4]) -> Option<([usize; 4], [DVec2; 3])> {
    let c = |i: usize| blobs[i].centroid_px;
    let a = 0.5 * (c(f1) + c(f2));
    let cross = (c(r1) - a).perp_dot(c(r2) - a);
    if cross.abs() < 1e-9 {
        return None;
    }
    let (b, cc) = if cross > 0.0 { (r1, r2) } else { (r2, r1) };
    let side = |i: usize| (c(i) - a).perp_dot(c(b) - a);
    let (fr, fl) = if side(f1) > side(f2) {
        (f1, f2)
    } else {
        (f2, f1)
    };
    Some(([fr, fl, b, cc], [a, c(b), c(cc)]))
}

/// Every labelling of `blobs` that roughly fits the gear, best first: up to `max`
/// (indices front right, front left, B, C; keypoints A, B, C; front pair merged). The
/// hypotheses of a cold start when [`label`] cannot decide (tires overlapping, pieces of
/// a merged blob): each is then tried against the frame's outlines. Four-blob labellings
/// with a misfit under 2 come first, then, for every blob that could be the front pair
/// seen as one, the three-blob labellings.
pub(crate) fn label_ranked(
    blobs: &[TireBlob],
    camera: &Camera,
    gear: &GearGeometry,
    max: usize,
) -> Vec<([usize; 4], [DVec2; 3], bool)> {
    let n = blobs.len().min(12);
    if n < 3 {
        return Vec::new();
    }
    let diameter = 2.0 * gear.tire_radius_mm;
    let focal = 0.5 * (camera.fx_px + camera.fy_px);
    let mut points = vec![DVec3::ZERO; n];
    for (p, b) in points.iter_mut().zip(blobs) {
        let depth = focal * diameter / b.size_px.x.max(1.0);
        *p = camera.pixel_to_cam_ray(b.centroid_px).unwrap_or(DVec3::Z) * depth;
    }
    let [bc, ac, ab] = gear.side_lengths();
    let spacing = gear.front_tire_spacing_mm;
    let rel = |d: f64, want: f64| ((d - want) / want).powi(2);
    let mut ranked: Vec<(f64, [usize; 4], bool)> = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                let mut quads: Vec<[usize; 4]> = Vec::new();
                for d in c + 1..n {
                    quads.extend([
                        [a, b, c, d],
                        [a, c, b, d],
                        [a, d, b, c],
                        [b, c, a, d],
                        [b, d, a, c],
                        [c, d, a, b],
                    ]);
                }
                // The front pair as one blob: each of the three as A.
                quads.extend([[a, a, b, c], [b, b, a, c], [c, c, a, b]]);
                for [f1, f2, r1, r2] in quads {
                    let merged = f1 == f2;
                    let mid = 0.5 * (points[f1] + points[f2]);
                    let (m1, m2) = (mid.distance(points[r1]), mid.distance(points[r2]));
                    let sides = rel(m1, ab).min(rel(m1, ac)) + rel(m2, ab).min(rel(m2, ac));
                    let front = if merged {
                        0.0
                    } else {
                        rel(points[f1].distance(points[f2]), spacing)
                    };
                    let score = front + rel(points[r1].distance(points[r2]), bc) + sides;
                    if score < 2.0 {
                        ranked.push((score, [f1, f2, r1, r2], merged));
                    }
                }
            }
        }
    }
    ranked.sort_by(|x, y| x.0.total_cmp(&y.0));
    ranked
        .into_iter()
        .filter_map(|(_, quad, merged)| {
            orient(blobs, quad).map(|(order, keypoints)| (order, keypoints, merged))
        })
        .take(max)
        .collect()
}

/// Splits a blob that holds two overlapping tires into two pseudo-tires by 2-means on
/// its cells (started at the ends of its long axis): rough centroids and sizes, good
/// enough to start a hypothesis that the outline fit then settles. `None` for a blob too
/// small to hold two tires.
pub(crate) fn two_means(
    c: &Component,
    label: u32,
    labels: &[u32],
    w: usize,
    scale: usize,
) -> Option<[TireBlob; 2]> {
    let mut cells: Vec<DVec2> = Vec::with_capacity(c.area as usize);
    for y in c.y0..=c.y1 {
        for x in c.x0..=c.x1 {
            if labels[y * w + x] == label {
                cells.push(DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
            }
        }
    }
    if cells.len() < 8 {
        return None;
    }
    let a = c.area as f64;
    let mean = DVec2::new(c.sx / a, c.sy / a);
    let cxx = c.sxx / a - mean.x * mean.x;
    let cyy = c.syy / a - mean.y * mean.y;
    let cxy = c.sxy / a - mean.x * mean.y;
    let angle = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
    let axis = DVec2::new(angle.cos(), angle.sin());
    let l1 = 0.5 * (cxx + cyy) + (0.25 * (cxx - cyy).powi(2) + cxy * cxy).sqrt();
    let mut centres = [mean - axis * l1.sqrt(), mean + axis * l1.sqrt()];
    let mut stats = [(0.0, DVec2::ZERO, [0.0; 3]); 2];
    for _ in 0..10 {
        stats = [(0.0, DVec2::ZERO, [0.0; 3]); 2];
        for &p in &cells {
            let k = usize::from(p.distance_squared(centres[1]) < p.distance_squared(centres[0]));
            let s = &mut stats[k];
            s.0 += 1.0;
            s.1 += p;
            s.2[0] += p.x * p.x;
            s.2[1] += p.y * p.y;
            s.2[2] += p.x * p.y;
        }
        if stats.iter().any(|s| s.0 < 4.0) {
            return None;
        }
        let next = [stats[0].1 / stats[0].0, stats[1].1 / stats[1].0];
        let moved = next[0]
            .distance(centres[0])
            .max(next[1].distance(centres[1]));
        centres = next;
        if moved < 0.01 {
            break;
        }
    }
    let s = scale as f64;
    let blob = |k: usize| {
        let (m, sum, [sxx, syy, sxy]) = stats[k];
        let (long, short, _) = moment_shape(m, sum.x, sum.y, sxx + m / 12.0, syy + m / 12.0, sxy);
        TireBlob {
            centroid_px: centres[k] * s,
            area_px: m * s * s,
            size_px: DVec2::new(long, short) * s,
            bbox_px: [
                (c.x0 * scale) as u32,
                (c.y0 * scale) as u32,
                ((c.x1 + 1) * scale) as u32,
                ((c.y1 + 1) * scale) as u32,
            ],
            fill: 1.0,
            split: true,
        }
    };
    Some([blob(0), blob(1)])
}

/// Three blobs: the front pair seen as one (one tire behind the other, at a slant). The
/// blob that, as A, makes the triangle most like the gear's is the pair; it must fit
/// (misfit below 0.25) and beat the other choices clearly (theirs at least three times
/// its, and 0.1 more). A merged blob's size says little
/// about its depth, so A's depth along its ray is the one that best fits |AB| and |AC|.
fn label_merged_front(
    blobs: &[TireBlob],
    points: &[DVec3; 8],
    gear: &GearGeometry,
) -> Result<([usize; 4], [DVec2; 3], bool)> {
    let [bc, ac, ab] = gear.side_lengths();
    let rel = |d: f64, want: f64| ((d - want) / want).powi(2);
    let mut ranked: Vec<(f64, usize)> = (0..3)
        .map(|m| {
            let (r1, r2) = ((m + 1) % 3, (m + 2) % 3);
            let ray = points[m].normalize_or_zero();
            let fit = |t: f64| {
                rel((ray * t).distance(points[r1]), ab) + rel((ray * t).distance(points[r2]), ac)
            };
            // Coarse scan of depth, then golden-section refinement.
            let far = 4.0 * points[r1].length().max(points[r2].length());
            let mut best_t = far / 64.0;
            for k in 1..=64 {
                let t = far * k as f64 / 64.0;
                if fit(t) < fit(best_t) {
                    best_t = t;
                }
            }
            let (mut lo, mut hi) = ((best_t - far / 64.0).max(0.0), best_t + far / 64.0);
            for _ in 0..40 {
                let (m1, m2) = (lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo));
                if fit(m1) < fit(m2) { hi = m2 } else { lo = m1 }
            }
            let pa = ray * (0.5 * (lo + hi));
            let (d1, d2) = (pa.distance(points[r1]), pa.distance(points[r2]));
            let score = rel(points[r1].distance(points[r2]), bc)
                + rel(d1, ab).min(rel(d1, ac))
                + rel(d2, ab).min(rel(d2, ac));
            (score, m)
        })
        .collect();
    ranked.sort_by(|x, y| x.0.total_cmp(&y.0));
    let (best, m) = ranked[0];
    if best > 0.25 || ranked[1].0 < (3.0 * best).max(best + 0.1) {
        return Err(Error::TooFewTires { found: 3 });
    }
    let (r1, r2) = ((m + 1) % 3, (m + 2) % 3);
    let (order, keypoints) = orient(blobs, [m, m, r1, r2])
        .ok_or_else(|| Error::DegenerateTriangle("A, B and C lie on one image line".into()))?;
    Ok((order, keypoints, true))
}

#[cfg(test)]
mod tests;
