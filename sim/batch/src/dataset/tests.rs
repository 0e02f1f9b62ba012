use image::RgbaImage;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::coco::coco_rle_every_pixel;
use super::{coco_rle, tire_ids};
use crate::render::testbed::tire_id_of;

#[test]
fn tire_ids_are_tire_id_of_every_pixel() {
    // Every red level with green, blue and alpha at values around the label colours.
    let levels = [0u8, 1, 49, 50, 100, 150, 200, 250, 255];
    let mut px = Vec::new();
    for r in 0..=255u8 {
        for &g in &levels {
            for &b in &levels {
                for a in [0u8, 128, 255] {
                    px.extend_from_slice(&[r, g, b, a]);
                }
            }
        }
    }
    let n = (px.len() / 4) as u32;
    let img = RgbaImage::from_raw(n, 1, px).expect("image");
    let expected: Vec<Option<u8>> = img
        .pixels()
        .map(|p| tire_id_of(p).map(|k| k as u8))
        .collect();
    assert_eq!(tire_ids(&img), expected);
}

#[test]
fn rle_within_the_box_equals_the_rle_of_every_pixel() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (w, h) = (37u32, 23u32);
    let n = (w * h) as usize;
    let mut masks: Vec<Vec<bool>> = vec![vec![false; n], vec![true; n]];
    // Boxes at the corners and edges, full-height and full-width bands, single pixels,
    // random blobs.
    for (x0, y0, x1, y1) in [
        (0, 0, 0, 0),
        (36, 22, 36, 22),
        (0, 0, 36, 0),
        (5, 0, 9, 22),
        (0, 4, 36, 6),
        (30, 10, 36, 22),
        (3, 3, 20, 15),
    ] {
        masks.push(
            (0..n)
                .map(|i| {
                    let (x, y) = (i % w as usize, i / w as usize);
                    (x0..=x1).contains(&x) && (y0..=y1).contains(&y)
                })
                .collect(),
        );
    }
    for p in [0.02, 0.3, 0.9] {
        for _ in 0..20 {
            masks.push((0..n).map(|_| rng.random_range(0.0..1.0) < p).collect());
        }
    }
    for m in &masks {
        assert_eq!(
            coco_rle(|i| m[i], w, h),
            coco_rle_every_pixel(|i| m[i], w, h)
        );
    }
}
