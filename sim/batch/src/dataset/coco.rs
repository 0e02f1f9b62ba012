//! COCO: a mask's RLE (pycocotools' uncompressed form) and the gear's keypoint category
//! (OKS sigmas, flip pairs).

use controller::vision::PixelRect;
use serde_json::{Value, json};

use super::KEYPOINT_NAMES;

/// pycocotools' uncompressed RLE of a mask (row-major `w × h`): run lengths in
/// column-major (Fortran) order, starting with a run of zeros (0 when the first pixel is
/// set); `{"counts": [...], "size": [h, w]}`.
pub fn coco_rle(mask: impl Fn(usize) -> bool, w: u32, h: u32) -> Value {
    coco_rle_within(mask, w, h, None)
}

/// [`coco_rle`] of a mask whose set pixels all lie inside `within` (`None`: anywhere),
/// reading only that rectangle's pixels.
pub fn coco_rle_within(
    mask: impl Fn(usize) -> bool,
    w: u32,
    h: u32,
    within: Option<PixelRect>,
) -> Value {
    let r = within.map_or((0, 0, w, h), |r| (r.x0, r.y0, r.x1.min(w), r.y1.min(h)));
    let (sx0, sy0, sx1, sy1) = (r.0 as usize, r.1 as usize, r.2 as usize, r.3 as usize);
    let (w, h) = (w as usize, h as usize);
    // The mask's box: the columns and rows outside it are zeros, counted without being
    // read (a frame's mask is a few per cent of it).
    let mut rows = None::<(usize, usize)>;
    let mut cols = None::<(usize, usize)>;
    for y in sy0..sy1 {
        let row = y * w;
        if let Some(x0) = (sx0..sx1).find(|&x| mask(row + x)) {
            let x1 = (x0..sx1).rev().find(|&x| mask(row + x)).unwrap_or(x0);
            rows = Some(rows.map_or((y, y), |(a, _)| (a, y)));
            cols = Some(cols.map_or((x0, x1), |(a, b)| (a.min(x0), b.max(x1))));
        }
    }
    let (Some((y0, y1)), Some((x0, x1))) = (rows, cols) else {
        return json!({ "counts": [w * h], "size": [h, w] });
    };
    let mut rle = Rle::default();
    // The zeros before the box's first column and above its top row; the box column by
    // column, with the zeros below it and above it in the next column; the zeros after.
    rle.add(false, x0 * h + y0);
    for x in x0..=x1 {
        for y in y0..=y1 {
            rle.add(mask(y * w + x), 1);
        }
        if x < x1 {
            rle.add(false, h - 1 - y1 + y0);
        }
    }
    rle.add(false, (h - 1 - y1) + (w - 1 - x1) * h);
    rle.counts.push(rle.run);
    json!({ "counts": rle.counts, "size": [h, w] })
}

/// Run lengths being built, starting with a run of zeros.
#[derive(Default)]
struct Rle {
    counts: Vec<u64>,
    current: bool,
    run: u64,
}

impl Rle {
    /// `n` more pixels of value `m`.
    fn add(&mut self, m: bool, n: usize) {
        if n == 0 {
            return;
        }
        if m != self.current {
            self.counts.push(self.run);
            self.run = 0;
            self.current = m;
        }
        self.run += n as u64;
    }
}

/// [`coco_rle`] as it reads every pixel (the reference the tests compare it with).
#[cfg(test)]
pub(super) fn coco_rle_every_pixel(mask: impl Fn(usize) -> bool, w: u32, h: u32) -> Value {
    let (w, h) = (w as usize, h as usize);
    let mut counts: Vec<u64> = Vec::new();
    let mut current = false;
    let mut run = 0u64;
    for x in 0..w {
        for y in 0..h {
            let m = mask(y * w + x);
            if m != current {
                counts.push(run);
                run = 0;
                current = m;
            }
            run += 1;
        }
    }
    counts.push(run);
    json!({ "counts": counts, "size": [h, w] })
}

/// Suggested COCO OKS sigmas, one per keypoint (see the dataset README).
pub const KPT_OKS_SIGMAS: [f64; 7] = [0.025; 7];

/// COCO/mmpose flip pairs (0-based keypoint indices) swapped by a left-right mirror: B and
/// C, the two front tires, the two rear tires.
pub const FLIP_PAIRS: [[usize; 2]; 3] = [[1, 2], [3, 4], [5, 6]];

/// The COCO category of the gear.
pub(super) fn coco_category() -> Value {
    json!({
        "id": 1,
        "name": "landing_gear",
        "supercategory": "aircraft",
        "keypoints": KEYPOINT_NAMES,
        "skeleton": [[1, 2], [2, 3], [3, 1], [4, 5]],
        "kpt_oks_sigmas": KPT_OKS_SIGMAS,
        "flip_pairs": FLIP_PAIRS,
    })
}
